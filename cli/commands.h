// The `ttvla` subcommands. Each registers its options on the CLI11 app and runs when chosen.
#pragma once

#include <CLI/CLI.hpp>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "ttvla/common/stats.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/task_suite.h"

namespace ttvla::cli {

// Where the cell's data comes from; every command that builds a cell takes these options.
struct CellFiles {
  std::string catalog = sim::default_catalog_path();
  std::string tasks = sim::TaskSuite::default_path();
  void add_options(CLI::App* cmd) {
    cmd->add_option("--catalog", catalog, "asset catalog (YAML)")->capture_default_str();
    cmd->add_option("--tasks", tasks, "task suite (YAML)")->capture_default_str();
  }
};

// An option of a parsed command as the parse left it: what a command passes on or records of
// its own options (`ttvla eval`'s workers' arguments, results.json's header) comes from here, so
// that an option is defined once, where it is added. `values` are those given on the command
// line, else its default (its variable's value when it was added, where the option captured it:
// capture_default_str), else none. A flag's one value is "true" when it was given on, else
// "false": CLI11 keeps no default of a flag, so a command's flags must default to off.
struct ParsedOption {
  const CLI::Option* option;
  std::string name;  // the long name without its dashes: "horizon", "deploy-lr"
  bool flag;         // takes no value
  std::vector<std::string> values;
};

// Every long option of `command` but --help, in the order they were added.
inline std::vector<ParsedOption> parsed_options(const CLI::App& command) {
  std::vector<ParsedOption> options;
  for (const CLI::Option* option : command.get_options()) {
    const std::string name = option->get_name();
    if (name.rfind("--", 0) != 0 || name == "--help") continue;
    ParsedOption parsed{option, name.substr(2), option->get_expected_min() == 0, {}};
    if (parsed.flag)
      parsed.values = {option->count() > 0 && option->as<bool>() ? "true" : "false"};
    else if (option->count() > 0)
      parsed.values = option->results();
    else if (!option->get_default_str().empty())
      parsed.values = {option->get_default_str()};
    options.push_back(std::move(parsed));
  }
  return options;
}

void add_render_command(CLI::App& app);
void add_collect_command(CLI::App& app);
void add_eval_command(CLI::App& app);
void add_bench_command(CLI::App& app);
void add_up_command(CLI::App& app);
void add_verify_reference_command(CLI::App& app);
void add_soak_command(CLI::App& app);
// record, replay, topic, mcap
void add_record_commands(CLI::App& app);
void add_train_command(CLI::App& app, int argc, char** argv);
// `ttvla train progress` (cli/cmd_train_progress.cpp), under `train`.
void add_train_progress_command(CLI::App& train, const std::string& command_line);
void run_bench_policy(const std::string& json_path, int iterations);
void run_bench_loop(const CellFiles& files, const std::string& json_path, int episodes, const std::string& weights,
                    const std::string& progress_weights, bool secure);
void run_bench_record(const CellFiles& files, const std::string& json_path, int episodes, int rounds,
                      const std::string& weights);
void run_bench_bridge(const CellFiles& files, const std::string& json_path, int iterations);
void run_bench_flood(const std::string& json_path, int episodes, int rate, const std::string& weights);

using stats::percentile;  // the project's one rule (common/stats.h)

// A one-line progress bar with rate and ETA on stderr: redrawn in place on a terminal; into a
// log file (not a terminal), one line every 10 s and the last one.
class ProgressBar {
 public:
  ProgressBar(std::string unit, int total)
      : unit_(std::move(unit)), total_(total), start_(Clock::now()), terminal_(isatty(STDERR_FILENO) == 1) {}
  void update(int done, const std::string& suffix = "") {
    const auto now = Clock::now();
    if (!terminal_ && done < total_ && now - last_line_ < std::chrono::seconds(10)) return;
    last_line_ = now;
    const double elapsed_s = std::chrono::duration<double>(now - start_).count();
    const double rate = done > 0 ? done / elapsed_s : 0.0;
    const int eta_s = rate > 0 ? static_cast<int>((total_ - done) / rate) : 0;
    const int width = 24;
    const int filled = total_ > 0 ? width * done / total_ : width;
    std::string bar(filled, '#');
    bar.resize(width, '.');
    std::fprintf(stderr, "%s[%s] %d/%d %s  %.2f/s  ETA %02d:%02d  %s   ", terminal_ ? "\r" : "", bar.c_str(), done,
                 total_, unit_.c_str(), rate, eta_s / 60, eta_s % 60, suffix.c_str());
    if (done >= total_ || !terminal_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::string unit_;
  int total_;
  Clock::time_point start_, last_line_{};
  bool terminal_;
};

}  // namespace ttvla::cli
