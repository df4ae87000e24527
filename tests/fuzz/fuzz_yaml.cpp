// The YAML inputs: the task file, the asset catalog and the policy bridge's mapping file (the
// first byte picks which). Refusals name the file: std::exception (yaml-cpp's and ours).
#include "ttvla/openpi/mapping.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/task_suite.h"
#include "fuzz_support.h"

using namespace ttvla;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const std::string& path = fuzz::as_file(data + 1, size - 1, "in.yaml");
  try {
    switch (data[0] % 3) {
      case 0: {
        const sim::TaskSuite suite = sim::TaskSuite::load(path);
        for (const auto& id : suite.resolve_suite("unseen")) (void)id;
        break;
      }
      case 1: (void)sim::load_catalog(path); break;
      case 2: (void)openpi::Mapping::load(path); break;
    }
  } catch (const std::exception&) {
  }
  return 0;
}
