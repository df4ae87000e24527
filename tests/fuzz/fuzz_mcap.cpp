// An MCAP file as `ttvla mcap info|verify|cat|recover` and `ttvla replay` read it: opened,
// verified, every message read, and recovered. Refusals are McapError.
#include "ttvla/mcap/mcap.h"
#include "fuzz_support.h"

using namespace ttvla;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = fuzz::as_file(data, size, "in.mcap");
  static const std::string out = path + ".recovered";
  try {
    mcap::Reader reader(path);
    (void)reader.statistics();
    mcap::MessageView m;
    for (int i = 0; i < 100000 && reader.next(m); ++i) {
    }
    reader.verify();
  } catch (const mcap::McapError&) {
  }
  try {
    (void)mcap::recover(path, out);
  } catch (const mcap::McapError&) {
  }
  return 0;
}
