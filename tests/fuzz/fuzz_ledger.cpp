// The eval's run ledger as `ttvla eval --resume` reads it (episodes.jsonl, one JSON record per
// line): read, then resumed from. Refusals are std::exception naming the line.
#include "ttvla/orchestrator/ledger.h"
#include "fuzz_support.h"

using namespace ttvla;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = fuzz::as_file(data, size, "episodes.jsonl");
  try {
    const auto records = orchestrator::read_episode_records(path);
    orchestrator::RunLedger ledger(path, true);
    for (const auto& r : records) (void)ledger.has({r.task, r.arm, r.seed});
  } catch (const std::exception&) {
  }
  return 0;
}
