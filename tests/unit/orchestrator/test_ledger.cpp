// The run ledger: a finished run is never appended to by mistake, resume keeps the finished
// episodes and drops the rest, shards split tasks or (task, trial) pairs, and the workers'
// records are placed and merged once each.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "ttvla/orchestrator/ledger.h"

using namespace ttvla::orchestrator;

namespace {

std::filesystem::path fresh_dir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / (name + "-" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

EpisodeRecord record(const std::string& task, const std::string& arm, uint64_t seed, bool success, bool finished = true) {
  EpisodeRecord r;
  r.task = task;
  r.arm = arm;
  r.policy = "vla";
  r.seed = seed;
  r.episode_id = 1000 + seed;
  r.success = success;
  r.finished = finished;
  r.reason = finished ? (success ? "success" : "horizon") : "no final status within 300 s";
  return r;
}

}  // namespace

TEST(RunLedger, RefusesAFolderWithEpisodesUnlessTheRunResumes) {
  const auto dir = fresh_dir("ttvla-ledger-refuse");
  const std::string path = (dir / "episodes.jsonl").string();
  { RunLedger(path, false).append(record("obj_pos", "baseline", 0, true)); }
  EXPECT_THROW(RunLedger(path, false), std::invalid_argument);
  RunLedger resumed(path, true);
  EXPECT_EQ(resumed.records().size(), 1u);
  EXPECT_TRUE(resumed.has({"obj_pos", "baseline", 0}));
  std::filesystem::remove_all(dir);
}

TEST(RunLedger, ResumingDropsTheEpisodesThatDidNotFinishFromTheFile) {
  const auto dir = fresh_dir("ttvla-ledger-resume");
  const std::string path = (dir / "episodes.jsonl").string();
  {
    RunLedger ledger(path, false);
    ledger.append(record("table", "ttvla", 0, true));
    ledger.append(record("table", "ttvla", 1, false, /*finished=*/false));
    ledger.append(record("table", "ttvla", 2, false));
  }
  RunLedger resumed(path, true);
  EXPECT_EQ(resumed.dropped_unfinished(), 1u);
  EXPECT_EQ(resumed.successes(), 1);
  EXPECT_FALSE(resumed.has({"table", "ttvla", 1}));  // runs again
  EXPECT_EQ(read_episode_records(path).size(), 2u);   // and is gone from the file
  resumed.append(record("table", "ttvla", 1, true));
  EXPECT_EQ(read_episode_records(path).size(), 3u);
  std::filesystem::remove_all(dir);
}

TEST(RunLedger, AMalformedLineNamesItsNumber) {
  const auto dir = fresh_dir("ttvla-ledger-bad");
  const std::string path = (dir / "episodes.jsonl").string();
  std::ofstream(path) << record("object", "baseline", 0, true).to_json().dump() << "\n{\"task\": 3}\n";
  try {
    RunLedger(path, true);
    FAIL() << "a malformed record was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("episodes.jsonl:2"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

// Numbers that do not fit their field are refused, not converted (a seed of 1e76 as a uint64 is
// undefined behaviour; found by fuzzing).
TEST(EpisodeRecord, NumbersThatDoNotFitTheirFieldAreRefused) {
  nlohmann::json j = record("object", "baseline", 3, true).to_json();
  EXPECT_EQ(EpisodeRecord::from_json(j).seed, 3u);
  j["seed"] = 1e76;
  EXPECT_THROW(EpisodeRecord::from_json(j), std::invalid_argument);
  j["seed"] = -1;
  EXPECT_THROW(EpisodeRecord::from_json(j), std::invalid_argument);
  j["seed"] = 3;
  j["progress"] = {0.0, 1e300};
  EXPECT_THROW(EpisodeRecord::from_json(j), std::invalid_argument);
  j["progress"] = {-1.0, 0.5, 1.0};
  EXPECT_EQ(EpisodeRecord::from_json(j).progress, (std::vector<float>{-1.0f, 0.5f, 1.0f}));
}

TEST(ShardPlan, SplitsTrialsOrWholeTasks) {
  const ShardPlan pairs{.trials = 4, .count = 2, .by_task = false};
  EXPECT_EQ(pairs.shard_of(0, 0), 0);
  EXPECT_EQ(pairs.shard_of(0, 1), 1);
  EXPECT_EQ(pairs.shard_of(1, 0), 0);  // task 1 starts at index 4
  EXPECT_EQ(pairs.episodes_of(0, 3), 6);
  EXPECT_EQ(pairs.episodes_of(1, 3), 6);
  const ShardPlan tasks{.trials = 4, .count = 2, .by_task = true};
  for (uint64_t trial = 0; trial < 4; ++trial) {
    EXPECT_EQ(tasks.shard_of(0, trial), 0);
    EXPECT_EQ(tasks.shard_of(1, trial), 1);
    EXPECT_EQ(tasks.shard_of(2, trial), 0);
  }
  EXPECT_EQ(tasks.episodes_of(0, 3), 8);
  EXPECT_EQ(tasks.episodes_of(1, 3), 4);
}

TEST(WorkerRecords, AreDistributedToTheirShardAndMergedOnceEach) {
  const auto dir = fresh_dir("ttvla-ledger-workers");
  const std::string merged = (dir / "episodes.jsonl").string();
  const std::vector<std::string> workers = {(dir / "workers/0/episodes.jsonl").string(),
                                            (dir / "workers/1/episodes.jsonl").string()};
  {
    std::ofstream out(merged);
    for (uint64_t seed = 0; seed < 4; ++seed) out << record("obj_pos", "baseline", seed, seed % 2 == 0).to_json().dump() << "\n";
    out << record("obj_pos", "baseline", 9, true).to_json().dump() << "\n";  // not this run's seed
    out << record("texture_s", "baseline", 0, true).to_json().dump() << "\n";  // not this run's task
  }
  const ShardPlan plan{.trials = 4, .count = 2, .by_task = false};
  distribute_to_workers(merged, workers, {"obj_pos"}, 0, plan);
  distribute_to_workers(merged, workers, {"obj_pos"}, 0, plan);  // twice: nothing placed again
  EXPECT_EQ(read_episode_records(workers[0]).size(), 2u);         // seeds 0 and 2
  EXPECT_EQ(read_episode_records(workers[1]).size(), 2u);         // seeds 1 and 3
  // A record in both workers' folders (a resumed run with another worker count) merges once.
  std::ofstream(workers[1], std::ios::app) << record("obj_pos", "baseline", 0, false).to_json().dump() << "\n";
  const auto records = merge_worker_records(workers, merged);
  EXPECT_EQ(records.size(), 4u);
  EXPECT_EQ(read_episode_records(merged).size(), 4u);
  for (const auto& r : records)
    if (r.seed == 0) {
      EXPECT_TRUE(r.success);  // the first on record wins
    }
  std::filesystem::remove_all(dir);
}
