// A LoraDelta as ttvla-inference applies it: decoded, sealed (so that mutations reach the stages
// after the checksum), validated, turned into an adapter and imported into a small CompactVla.
#include "ttvla/bridge/conversions.h"
#include "ttvla/dds/validate.h"
#include "ttvla/record/record.h"
#include "fuzz_model.h"

using namespace ttvla;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static policy::CompactVla model = fuzz::small_adapted_vla();
  thread_local msg::LoraDelta delta;
  if (!record::decode(data, size, delta, nullptr)) return 0;
  dds::seal(delta);
  if (dds::validate(delta)) return 0;
  try {
    model.import_adapter(bridge::adapter_from_lora_delta(delta), "fuzz");
  } catch (const std::invalid_argument&) {
  } catch (const policy::SafetensorsError&) {
  }
  return 0;
}
