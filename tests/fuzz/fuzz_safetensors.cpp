// The safetensors loader (weights files, adapters): parsed from bytes, then as a CompactVla's
// weights and as an adapter of a small one. Refusals are SafetensorsError or invalid_argument.
#include "ttvla/policy/model.h"
#include "ttvla/policy/safetensors.h"
#include "fuzz_model.h"

using namespace ttvla;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static policy::CompactVla model = fuzz::small_adapted_vla();
  try {
    const policy::Safetensors st = policy::from_safetensors_bytes(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    try {
      (void)policy::CompactVla::from_safetensors(st, "fuzz");
    } catch (const std::invalid_argument&) {
    } catch (const policy::SafetensorsError&) {
    }
    model.import_adapter(st, "fuzz");
  } catch (const policy::SafetensorsError&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
