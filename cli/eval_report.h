// What `ttvla eval` writes about a run: per-episode records (DIR/episodes.jsonl, appended as
// episodes finish and read back by --resume), and the reports made from them:
//   results.json  per task and arm: episodes, successes, success_rate, ci95 (Wilson), seeds; with
//                 two arms, per task and pooled: delta, relative_gain, delta_ci95, mcnemar_p, and
//                 the same on each task's later half of the seeds (comparisons_second_half);
//                 learning_curves: success per block of 20 episodes in seed order, and for
//                 learning arms success by the episode's final kl_to_base
//   results.csv   one row per task and arm
//   results.md    the paper's Table 1 layout: groups of tasks with averages, delta, relative gain;
//                 the learning curves and the second-half comparison
//   success.png   success per task and arm with 95% intervals; progress.png progress curves;
//                 kl.png the learning arms' mean kl_to_base against the step
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace ttvla::cli {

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

// Reads DIR/episodes.jsonl (missing file: none); a malformed line throws naming its number.
std::vector<EpisodeRecord> read_episode_records(const std::string& path);

using TaskGroups = std::vector<std::pair<std::string, std::vector<std::string>>>;  // (group, tasks)

// Writes results.json (with `header` merged in), results.csv, results.md and the plots into `dir`.
void write_eval_report(const std::string& dir, const nlohmann::json& header, const std::vector<std::string>& tasks,
                       const std::vector<std::string>& arms, const std::vector<EpisodeRecord>& records,
                       const TaskGroups& groups, int update_interval);

}  // namespace ttvla::cli
