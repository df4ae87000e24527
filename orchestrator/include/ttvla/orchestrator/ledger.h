// The run ledger of `ttvla eval`: one JSON line per finished episode in OUT/episodes.jsonl,
// appended as episodes finish, read back by --resume; which shard (worker) runs which episode;
// and the workers' folders merged into one record.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <fstream>
#include <set>
#include <string>
#include <tuple>
#include <vector>

namespace ttvla::orchestrator {

struct EpisodeRecord {
  std::string task, arm, policy, reason;
  uint64_t seed = 0, episode_id = 0;
  bool success = false, finished = false;
  double wall_s = 0;
  std::vector<float> progress;  // p_t per step from the reward service (-1 where none came)
  // The learner's updates during the episode, as its --diagnostics lines (statistics and how far
  // each moved the policy); empty for the baseline or a learner this run did not start.
  nlohmann::json updates = nlohmann::json::array();

  nlohmann::json to_json() const;
  static EpisodeRecord from_json(const nlohmann::json& j);
};

// Reads an episodes.jsonl (missing file: none); a malformed line throws naming its number.
std::vector<EpisodeRecord> read_episode_records(const std::string& path);

// An episode of a run: (task, arm, seed). --resume and the merge of workers match records by it.
using EpisodeKey = std::tuple<std::string, std::string, uint64_t>;
inline EpisodeKey key_of(const EpisodeRecord& r) { return {r.task, r.arm, r.seed}; }

// Which shard runs (task, trial), all arms of it: the (task, trial) index modulo the shard
// count, or the task's index when an arm carries its adapter across a task's episodes (then a
// task's episodes must all run in one shard, in seed order, or each shard's learner would see a
// fraction of the task).
struct ShardPlan {
  int trials = 1;         // per task
  int count = 1;          // shards
  bool by_task = false;   // whole tasks per shard
  int shard_of(size_t task_index, uint64_t trial) const;
  // The (task, trial) pairs of `shard` among `tasks` tasks.
  int episodes_of(int shard, size_t tasks) const;
};

// Throws std::invalid_argument when `episodes_path` holds episodes and the run does not resume.
void refuse_unless_resuming(const std::string& episodes_path, bool resume);

// OUT/episodes.jsonl of one run. Opening it without `resume` refuses a file that holds episodes
// (a finished run is never appended to by mistake); with `resume`, the finished episodes on
// record are kept and those that did not finish (a service kept dying, no final status) are
// dropped from the file, to run again.
class RunLedger {
 public:
  RunLedger(std::string path, bool resume);
  const std::string& path() const { return path_; }
  const std::vector<EpisodeRecord>& records() const { return records_; }
  size_t dropped_unfinished() const { return dropped_; }
  bool has(const EpisodeKey& key) const { return on_record_.count(key) > 0; }
  int successes() const { return successes_; }
  // Appends `record` (flushed: a run stopped at any moment keeps every episode it finished).
  void append(const EpisodeRecord& record);

 private:
  std::string path_;
  std::vector<EpisodeRecord> records_;
  std::set<EpisodeKey> on_record_;
  int successes_ = 0;
  size_t dropped_ = 0;
  std::ofstream out_;
};

// --workers with --resume: the records of `merged_path` (an earlier merge, or a baseline arm
// placed there by hand) that belong to this run (`tasks`, seeds seed .. seed + trials - 1) go to
// the episodes.jsonl of the worker whose share they are (`worker_paths[shard]`), unless that
// worker has them already, so that no worker runs them again.
void distribute_to_workers(const std::string& merged_path, const std::vector<std::string>& worker_paths,
                           const std::vector<std::string>& tasks, uint64_t seed, const ShardPlan& plan);

// The workers' records merged into `merged_path` (rewritten), one per (task, arm, seed): a
// resumed run with another worker count may have run an episode in two workers' folders; the
// first on record wins.
std::vector<EpisodeRecord> merge_worker_records(const std::vector<std::string>& worker_paths,
                                                const std::string& merged_path);

}  // namespace ttvla::orchestrator
