// What `ttvla eval` writes about a run from its per-episode records (DIR/episodes.jsonl, the
// orchestrator's run ledger): the reports
//   results.json  the run's options (report_header); per task and arm: episodes, successes,
//                 success_rate, ci95 (Wilson), seeds; with two arms, per task and pooled: delta,
//                 relative_gain, delta_ci95, mcnemar_p, and the same on each task's later half of
//                 the seeds (comparisons_second_half);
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

#include "ttvla/orchestrator/ledger.h"

namespace CLI {
class App;
}

namespace ttvla::cli {

using orchestrator::EpisodeRecord;

// results.json's header, {"options": {...}}: every long option of `command` but --help, keyed by
// its name without the dashes ("horizon", "deploy-lr"), at the value it had in this run (given,
// else its default: parsed_options, commands.h), as JSON of the option's type: a flag a boolean,
// an integer or floating-point option a number, any other a string. Under "options" because an
// option may share its name with a key of the report (--tasks, the task suite file, and "tasks",
// the results per task). Throws std::logic_error for a number option neither given nor with a
// default on record (it must capture its default, so that the header can say what ran).
nlohmann::json report_header(const CLI::App& command);

using TaskGroups = std::vector<std::pair<std::string, std::vector<std::string>>>;  // (group, tasks)

// Writes results.json (with `header`, report_header's, merged in), results.csv, results.md and the
// plots into `dir`.
void write_eval_report(const std::string& dir, const nlohmann::json& header, const std::vector<std::string>& tasks,
                       const std::vector<std::string>& arms, const std::vector<EpisodeRecord>& records,
                       const TaskGroups& groups, int update_interval);

}  // namespace ttvla::cli
