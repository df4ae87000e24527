// `ttvla soak`: TT-VLA episodes under repeated faults. It runs `ttvla eval --arms ttvla` (the
// shipped policy, oracle progress by default, the training task, seeds --seed..) while a chaos
// loop SIGKILLs one of the run's services, drawn at random, every --kill-min-s to --kill-max-s
// seconds (both draws from --chaos-seed). The eval restarts what dies and runs a disrupted
// episode again; the soak then reads the run's records and reports:
//   episodes_finished / planned   distinct (task, arm, seed) recorded as finished
//   lost                          planned episodes with no finished record (goal 0)
//   duplicate_records             records of a (task, arm, seed) beyond its first (goal 0)
//   retried                       episodes the eval ran again after a service died
//   kills                         each kill: seconds into the run, the service, its pid
//   rss_kib                       per service, the longest-lived process's resident memory 10 s
//                                 into its life and at its end (one sample a second): flat
//                                 means no leak
// --resume continues a soak in the same --out (the eval's own resume).
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>
#include <tuple>

#include "commands.h"
#include "process.h"
#include "ttvla/common/rng.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/policy/actor.h"

namespace ttvla::cli {
namespace {

using Clock = std::chrono::steady_clock;

struct SoakOptions {
  int episodes = 300;
  uint64_t seed = 100000000;  // development seeds
  uint64_t chaos_seed = 1;
  double kill_min_s = 10, kill_max_s = 30;
  std::string estimator = "oracle";
  std::string weights = policy::default_model_path();
  std::string out = "out/soak";
  std::string json_path;
  bool resume = false;
};

// A process's resident memory, sampled once a second over its life.
struct RssTrace {
  std::string name;
  std::vector<long> kib;
};

void run_soak(const SoakOptions& o) {
  if (o.episodes <= 0) throw std::invalid_argument("--episodes must be > 0");
  if (!(o.kill_min_s > 0 && o.kill_max_s >= o.kill_min_s))
    throw std::invalid_argument("--kill-min-s and --kill-max-s: need 0 < min <= max");
  std::filesystem::create_directories(o.out);
  std::vector<std::string> args = {"eval", "--policy", "vla", "--weights", o.weights, "--arms", "ttvla", "--estimator",
                                   o.estimator, "--suite", "training", "--trials", std::to_string(o.episodes), "--seed",
                                   std::to_string(o.seed), "--restarts", "100", "--retries", "5", "--out", o.out};
  if (o.resume) args.push_back("--resume");
  const std::string eval_log = o.out + "/eval.log";
  const auto eval = start_service(executable_dir() + "/ttvla", args, eval_log);
  std::fprintf(stderr, "soak: %d episodes, a service killed every %g to %g s; the eval's log: %s\n", o.episodes,
               o.kill_min_s, o.kill_max_s, eval_log.c_str());

  Rng chaos(o.chaos_seed);
  const auto start = Clock::now();
  auto next_kill = start + std::chrono::duration_cast<Clock::duration>(
                               std::chrono::duration<double>(chaos.uniform(o.kill_min_s, o.kill_max_s)));
  auto next_sample = start;
  std::map<pid_t, RssTrace> rss;
  nlohmann::json kills = nlohmann::json::array();
  while (eval->running() && !shutdown_requested()) {
    const auto now = Clock::now();
    if (now >= next_sample) {
      for (const ServiceProcess& p : services_of(eval->pid())) {
        RssTrace& t = rss[p.pid];
        t.name = p.name;
        t.kib.push_back(p.rss_kib);
      }
      next_sample += std::chrono::seconds(1);
    }
    if (now >= next_kill) {
      const std::vector<ServiceProcess> services = services_of(eval->pid());
      if (!services.empty()) {
        const ServiceProcess& victim = services[chaos.next_u32() % services.size()];
        if (::kill(victim.pid, SIGKILL) == 0) {
          const double at_s = std::chrono::duration<double>(now - start).count();
          kills.push_back({{"at_s", at_s}, {"service", victim.name}, {"pid", victim.pid}});
          std::fprintf(stderr, "soak: %.0f s: killed %s (pid %d)\n", at_s, victim.name.c_str(), victim.pid);
        }
      }
      next_kill = now + std::chrono::duration_cast<Clock::duration>(
                            std::chrono::duration<double>(chaos.uniform(o.kill_min_s, o.kill_max_s)));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (eval->running()) eval->stop();
  const double wall_s = std::chrono::duration<double>(Clock::now() - start).count();

  // The records: finished, lost and duplicated episodes.
  std::map<std::tuple<std::string, std::string, uint64_t>, int> finished, recorded;
  std::ifstream records(o.out + "/episodes.jsonl");
  for (std::string line; std::getline(records, line);) {
    if (line.empty()) continue;
    const nlohmann::json r = nlohmann::json::parse(line);
    const auto key = std::make_tuple(r.at("task").get<std::string>(), r.at("arm").get<std::string>(),
                                     r.at("seed").get<uint64_t>());
    ++recorded[key];
    if (r.at("finished").get<bool>()) ++finished[key];
  }
  int duplicates = 0;
  for (const auto& [key, n] : recorded) duplicates += n - 1;
  std::ifstream log(eval_log);
  int retried = 0;
  for (std::string line; std::getline(log, line);)
    if (line.find("running it again (retry") != std::string::npos) ++retried;

  nlohmann::json j;
  j["command"] = args;
  j["seeds"] = std::to_string(o.seed) + ".." + std::to_string(o.seed + o.episodes - 1) + ", task training";
  j["eval_exit"] = eval->exit_description();
  j["wall_s"] = wall_s;
  j["planned"] = o.episodes;
  j["episodes_finished"] = finished.size();
  j["lost"] = o.episodes - static_cast<int>(finished.size());
  j["duplicate_records"] = duplicates;
  j["retried"] = retried;
  j["kills"] = kills;
  // Per service, the process that lived longest (the others were killed young).
  std::map<std::string, const RssTrace*> longest;
  for (const auto& [pid, t] : rss)
    if (!longest.count(t.name) || t.kib.size() > longest[t.name]->kib.size()) longest[t.name] = &t;
  // From 10 s into its life (past loading and warming up) to its last sample.
  constexpr size_t kWarmS = 10;
  for (const auto& [name, t] : longest)
    j["rss_kib"][name] = {{"after_10_s", t->kib[std::min(kWarmS, t->kib.size() - 1)]}, {"last", t->kib.back()},
                          {"seconds", t->kib.size()}};
  j["processes"] = rss.size();
  j["targets"] = {{"lost", 0}, {"duplicate_records", 0}};
  std::printf("%s\n", j.dump(2).c_str());
  if (!o.json_path.empty()) std::ofstream(o.json_path) << j.dump(2) << "\n";
}

}  // namespace

void add_soak_command(CLI::App& app) {
  auto o = std::make_shared<SoakOptions>();
  CLI::App* cmd = app.add_subcommand("soak", "TT-VLA episodes while a chaos loop SIGKILLs a random service every 10-30 s");
  cmd->add_option("--episodes", o->episodes, "episodes of the training task")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--seed", o->seed, "the first episode's seed")->capture_default_str();
  cmd->add_option("--chaos-seed", o->chaos_seed, "seed of the kills' times and victims")->capture_default_str();
  cmd->add_option("--kill-min-s", o->kill_min_s, "shortest time between two kills")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--kill-max-s", o->kill_max_s, "longest time between two kills")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--estimator", o->estimator, "progress estimator of the arm")->capture_default_str()->check(CLI::IsMember({"oracle", "learned"}));
  cmd->add_option("--weights", o->weights, "the policy's weights")->capture_default_str();
  cmd->add_option("--out", o->out, "the run's folder (records, logs)")->capture_default_str();
  cmd->add_option("--json", o->json_path, "also write the figures to this JSON file");
  cmd->add_flag("--resume", o->resume, "continue the soak on record in --out");
  cmd->callback([o] {
    install_shutdown_handlers();
    run_soak(*o);
  });
}

}  // namespace ttvla::cli
