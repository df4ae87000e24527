// Every topic type's raw CDR bytes, as a service receives them from the wire: decoded as that
// type (the first input byte picks which), then validated. Decoding may refuse (false); nothing
// may crash, read out of bounds or allocate without bound.
#include "ttvla/dds/validate.h"
#include "ttvla/record/record.h"

using namespace ttvla;

namespace {

template <typename T>
void decode_and_validate(const uint8_t* data, size_t size) {
  thread_local T sample;
  if (!record::decode(data, size, sample, nullptr)) return;
  (void)dds::validate(sample);
  if constexpr (std::is_same_v<T, msg::LoraDelta>) (void)dds::lora_checksum(sample);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const uint8_t* cdr = data + 1;
  const size_t n = size - 1;
  switch (data[0] % 7) {
    case 0: decode_and_validate<msg::Observation>(cdr, n); break;
    case 1: decode_and_validate<msg::Action>(cdr, n); break;
    case 2: decode_and_validate<msg::Progress>(cdr, n); break;
    case 3: decode_and_validate<msg::LoraDelta>(cdr, n); break;
    case 4: decode_and_validate<msg::EpisodeCommand>(cdr, n); break;
    case 5: decode_and_validate<msg::EpisodeStatus>(cdr, n); break;
    case 6: decode_and_validate<msg::SimState>(cdr, n); break;
  }
  return 0;
}
