// What a policy server sends ttvla-policy-bridge: the metadata frame and infer replies, decoded
// and queued as the bridge does. Refusals are ProtocolError.
#include "ttvla/openpi/codec.h"
#include "ttvla/openpi/mapping.h"

using namespace ttvla;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    (void)openpi::decode_metadata(data, size);
  } catch (const openpi::ProtocolError&) {
  }
  try {
    const openpi::Reply reply = openpi::decode_reply(data, size);
    openpi::ActionQueue queue(5);
    queue.push_chunk(reply);
    const openpi::Mapping mapping;
    while (!queue.empty()) (void)openpi::control_of(mapping, queue.pop().data());
  } catch (const openpi::ProtocolError&) {
  }
  return 0;
}
