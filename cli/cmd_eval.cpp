// `ttvla eval`: runs a suite through DDS. It starts the sim and the policy as separate
// participants (child processes), sends one EpisodeCommand per (task, trial), waits for each
// EpisodeStatus, appends per-episode records to DIR/episodes.jsonl as they finish, and writes
// DIR/results.json. Every arm uses the same seeds (seed, seed + 1, ...), so arms are paired.
// `ttvla up` is an eval with the shipped defaults.
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <tuple>
#include <stdexcept>
#include <thread>

#include "commands.h"
#include "eval_report.h"
#include "process.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/domain_lease.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/shm.h"
#include "ttvla/learner/test_time_learner.h"
#include "ttvla/policy/actor.h"

namespace ttvla::cli {
namespace {

using Clock = std::chrono::steady_clock;

// A float as an argument, every digit kept (std::to_string would turn --lr 1e-7 into 0.000000).
std::string exact(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.9g", v);
  return text;
}

struct EvalOptions {
  CellFiles files;
  std::string policy = "expert";
  std::string suite = "training";
  int trials = 10;
  uint64_t seed = 0;
  std::string arms = "baseline";
  std::string out;
  std::string mode = "lockstep";
  int horizon_steps = 160;
  double episode_timeout_s = 300;
  int domain = -1;
  std::string services = "local";  // external: the services run elsewhere (other hosts, containers)
  // --policy vla
  std::string weights = policy::default_model_path();
  float temperature = 1.0f;
  bool greedy = false;
  // --arms ttvla
  std::string estimator = "learned";
  std::string progress_weights = policy::default_model_path("progress.safetensors");
  int update_interval = 8;
  float lr = 1e-4f;
  int epochs = 1;  // gradient steps per update
  bool continual = false;  // the adapter is kept from one episode of a task to the next
  std::string advantage = "progress";
  // --arms deploy: the deployment-time learner's settings (ttvla-learner --mode deploy)
  struct Deploy {
    learner::DeployConfig config;  // its defaults are the learner's
    int epochs = 1;
    std::string credit = learner::credit_name(config.credit);
    // As ttvla-learner arguments; also what the workers of --workers pass on.
    std::vector<std::string> learner_args() const {
      const auto& c = config;
      return {"--lr", exact(c.lr), "--epochs", std::to_string(epochs), "--credit", credit,
              "--replay-episodes", std::to_string(c.replay_episodes), "--minibatch", std::to_string(c.minibatch),
              "--warmup-episodes", std::to_string(c.warmup_episodes), "--guard-window", std::to_string(c.guard_window),
              "--kl-coef", exact(c.kl_coef), "--kl-max", exact(c.kl_max), "--guard-margin", exact(c.guard_margin),
              "--guard-z", exact(c.guard_z)};
    }
  } deploy;
  bool resume = false;
  int restarts = 3;  // per local service
  int retries = 2;   // per episode disrupted by a service that died
  int workers = 1;   // worker groups (sim, policy, reward, learner each), one DDS domain each
  int shard_index = 0, shard_count = 1;  // this process runs episodes index % count == index
};

// An episode of a run: (task, arm, seed). --resume and the merge of workers match records by it.
using EpisodeKey = std::tuple<std::string, std::string, uint64_t>;
EpisodeKey key_of(const EpisodeRecord& r) { return {r.task, r.arm, r.seed}; }

// OUT/episodes.jsonl, which must not hold episodes yet unless the run resumes.
std::string episodes_path(const EvalOptions& o) {
  const std::string path = o.out + "/episodes.jsonl";
  if (!o.resume && std::filesystem::exists(path) && std::filesystem::file_size(path) > 0)
    throw std::invalid_argument(o.out + " already has episodes: pass --resume to continue that run, or another --out");
  return path;
}

// Whether an arm of the run keeps its adapter from one episode of a task to the next (deploy;
// ttvla with --continual): then a task's episodes must all run in one shard, in seed order, or
// each shard's learner would see a fraction of the task.
bool carries_adapter(const EvalOptions& o) {
  const std::string arms = "," + o.arms + ",";
  return arms.find(",deploy,") != std::string::npos || (o.continual && arms.find(",ttvla,") != std::string::npos);
}

// The shard that runs (task, trial), all arms of it: the (task, trial) index modulo the shard
// count, or the task's index when an arm carries its adapter across the task's episodes.
int shard_of(const EvalOptions& o, size_t task_index, uint64_t trial, int shards) {
  const size_t index = carries_adapter(o) ? task_index : task_index * static_cast<size_t>(o.trials) + trial;
  return static_cast<int>(index % static_cast<size_t>(shards));
}

// The options as `ttvla eval` arguments, for the worker processes of --workers (all but --out,
// --domain, --workers and the shard, which the caller sets per worker).
std::vector<std::string> to_args(const EvalOptions& o) {
  std::vector<std::string> a = {"eval", "--catalog", o.files.catalog, "--tasks", o.files.tasks, "--policy", o.policy,
                                "--suite", o.suite, "--trials", std::to_string(o.trials), "--seed", std::to_string(o.seed),
                                "--arms", o.arms, "--mode", o.mode, "--horizon", std::to_string(o.horizon_steps),
                                "--episode-timeout", exact(o.episode_timeout_s), "--weights", o.weights,
                                "--temperature", exact(o.temperature), "--estimator", o.estimator,
                                "--progress-weights", o.progress_weights,
                                "--update-interval", std::to_string(o.update_interval), "--lr", exact(o.lr),
                                "--epochs", std::to_string(o.epochs), "--advantage", o.advantage,
                                "--restarts", std::to_string(o.restarts), "--retries", std::to_string(o.retries),
                                "--services", o.services};
  // The deploy settings as this command's --deploy-* options.
  const auto deploy = o.deploy.learner_args();
  for (size_t i = 0; i + 1 < deploy.size(); i += 2) a.insert(a.end(), {"--deploy-" + deploy[i].substr(2), deploy[i + 1]});
  if (o.greedy) a.push_back("--greedy");
  if (o.continual) a.push_back("--continual");
  if (o.resume) a.push_back("--resume");
  return a;
}

nlohmann::json report_header(const EvalOptions& o) {
  nlohmann::json j = {{"suite", o.suite},   {"policy", o.policy}, {"trials", o.trials},
                      {"seed", o.seed},     {"mode", o.mode},     {"horizon_steps", o.horizon_steps},
                      {"arms", o.arms}};
  if (o.policy == "vla") {
    j["weights"] = o.weights;
    j["temperature"] = o.temperature;
    j["greedy"] = o.greedy;
    j["estimator"] = o.estimator;
    if (o.estimator == "learned") j["progress_weights"] = o.progress_weights;
    j["update_interval"] = o.update_interval;
    j["lr"] = o.lr;
    j["epochs"] = o.epochs;
    j["continual"] = o.continual;
    j["advantage"] = o.advantage;
    if (o.arms.find("deploy") != std::string::npos) {
      const auto args = o.deploy.learner_args();
      for (size_t i = 0; i + 1 < args.size(); i += 2) j["deploy"][args[i].substr(2)] = args[i + 1];
    }
  }
  return j;
}

void print_table(const std::vector<std::string>& tasks, const std::vector<std::string>& arms,
                 const std::vector<EpisodeRecord>& records) {
  std::printf("\n%-14s", "task");
  for (const auto& arm : arms) std::printf(" %14s", arm.c_str());
  std::printf("\n");
  for (const auto& task : tasks) {
    std::printf("%-14s", task.c_str());
    for (const auto& arm : arms) {
      int n = 0, s = 0;
      for (const auto& r : records)
        if (r.task == task && r.arm == arm) n++, s += r.success;
      std::printf("   %5.1f%% %2d/%-2d", n ? 100.0 * s / n : 0.0, s, n);
    }
    std::printf("\n");
  }
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= s.size()) {
    const size_t end = s.find(sep, start);
    out.push_back(s.substr(start, end == std::string::npos ? std::string::npos : end - start));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return out;
}

// results.json, .csv, .md and plots of `records` in o.out, and the table on stdout.
void finish_report(const EvalOptions& o, const sim::TaskSuite& suite, const std::vector<std::string>& tasks,
                   const std::vector<std::string>& arms, const std::vector<EpisodeRecord>& records) {
  TaskGroups groups;
  for (const char* group : {"execution", "vision", "semantics", "training", "control"})
    groups.emplace_back(group, suite.resolve_suite(group));
  write_eval_report(o.out, report_header(o), tasks, arms, records, groups, o.update_interval);
  print_table(tasks, arms, records);
  std::printf("\nwrote %s/results.json (%zu episodes), results.csv, results.md (Table 1 layout) and plots\n",
              o.out.c_str(), records.size());
}

// Why a TT-VLA warm-up episode shows the loop incomplete, and the service that points at: the
// policy when the sim gave up waiting for it, the reward service when observations went
// unscored, the learner when no action carried an adapter. `why` is empty when the loop is complete.
enum class WarmupSuspect { none, policy, reward, learner };
struct WarmupShortfall {
  std::string why;
  WarmupSuspect suspect = WarmupSuspect::none;
};
// What this run's own reader saw of an episode's actions.
struct ActionsSeen {
  uint32_t count = 0;
  uint32_t newest_adapter = 0;  // the newest adapter version they carried
  int64_t last_step = -1;       // the latest step they were for
};
WarmupShortfall warmup_shortfall(const EpisodeRecord& warmup, int horizon, const ActionsSeen& actions) {
  if (!warmup.finished)
    return {"it did not finish (" + warmup.reason + ")",
            warmup.reason.find("a policy did not join") != std::string::npos ? WarmupSuspect::policy : WarmupSuspect::none};
  const auto scored = std::count_if(warmup.progress.begin(), warmup.progress.end(), [](float p) { return p >= 0; });
  if (scored < horizon + 1)
    return {"progress came for " + std::to_string(scored) + " of its " + std::to_string(horizon + 1) + " observations",
            WarmupSuspect::reward};
  // Actions reach this run over a pair of its own: none at all says that pair has not matched
  // yet, not that the learner's update went astray.
  if (actions.count == 0) return {"this run heard none of its actions yet", WarmupSuspect::none};
  if (actions.newest_adapter < 1)
    return {"no action carried an adapter (the learner's update did not reach the inference service)",
            WarmupSuspect::learner};
  return {};
}

// The run's first DDS domain: --domain, else $TTVLA_DOMAIN, else leased for as long as `lease`
// lives, so that concurrent runs never share one.
int run_domain(const EvalOptions& o, uint32_t count, dds::DomainLease& lease) {
  return o.domain >= 0 ? o.domain : static_cast<int>(dds::domain_from_env_or_lease(lease, count));
}

// The arms with a reward service and a learner: ttvla (the paper's per-episode learner) and
// deploy (the deployment-time learner, its adapter kept across a task's episodes).
bool learns(const std::string& arm) { return arm == "ttvla" || arm == "deploy"; }

// The learner's --diagnostics file, read as it grows: each episode's update lines.
class UpdateLog {
 public:
  explicit UpdateLog(std::string path) : path_(std::move(path)) {}
  const std::string& path() const { return path_; }
  // The lines of `episode_id` written since the last call, waiting (bounded) until `expected`
  // of them have come: the last update of an episode follows its final step.
  nlohmann::json take(uint64_t episode_id, size_t expected, std::chrono::milliseconds wait) {
    nlohmann::json out = nlohmann::json::array();
    const auto deadline = Clock::now() + wait;
    for (;;) {
      std::ifstream in(path_);
      in.seekg(static_cast<std::streamoff>(offset_));
      std::string line;
      while (in && std::getline(in, line)) {
        if (in.eof()) break;  // a line still being written: read again next time
        offset_ += line.size() + 1;
        try {
          nlohmann::json j = nlohmann::json::parse(line);
          if (j.value("episode_id", uint64_t{0}) == episode_id) out.push_back(std::move(j));
        } catch (const nlohmann::json::exception&) {
          std::fprintf(stderr, "%s: skipping a line that is not JSON\n", path_.c_str());
        }
      }
      if (out.size() >= expected || Clock::now() >= deadline) return out;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }

 private:
  std::string path_;
  size_t offset_ = 0;
};

void run_eval(const EvalOptions& o) {
  if (o.trials <= 0) throw std::invalid_argument("--trials must be > 0");
  if (o.out.empty()) throw std::invalid_argument("--out is required");
  const std::vector<std::string> arms = split(o.arms, ',');
  for (const auto& arm : arms) {
    if (arm != "baseline" && !learns(arm))
      throw std::invalid_argument("--arms: unknown arm '" + arm + "' (known: baseline, ttvla, deploy)");
    if (learns(arm) && o.policy != "vla")
      throw std::invalid_argument("--arms " + arm + " needs --policy vla (the expert does not adapt)");
  }
  const bool external = o.services == "external";
  if (external && arms.size() != 1)
    throw std::invalid_argument("--services external runs one arm (the services on the graph decide which): got --arms " + o.arms);
  const sim::TaskSuite suite = sim::TaskSuite::load(o.files.tasks);
  const std::vector<std::string> tasks = suite.resolve_suite(o.suite);
  std::filesystem::create_directories(o.out + "/logs");
  const std::string log_path = episodes_path(o);
  // Data-sharing pools of killed processes stay in /dev/shm; remove those (live ones are kept).
  dds::clean_shared_memory();

  // Each run gets its own DDS domain unless told otherwise, so concurrent runs never cross-talk.
  dds::DomainLease lease;
  const int domain = run_domain(o, 1, lease);
  setenv("TTVLA_DOMAIN", std::to_string(domain).c_str(), 1);
  const std::string bin = executable_dir();
  std::vector<std::unique_ptr<ChildProcess>> services;
  // --services external starts nothing: the sim and the policy (and for --arms ttvla the reward
  // and the learner) join the domain from wherever they run.
  if (!external) {
    services.push_back(std::make_unique<ChildProcess>(
        bin + "/ttvla-sim", std::vector<std::string>{"--catalog", o.files.catalog, "--tasks", o.files.tasks},
        o.out + "/logs/ttvla-sim.log"));
    if (o.policy == "expert") {
      services.push_back(std::make_unique<ChildProcess>(bin + "/ttvla-expert",
                                                        std::vector<std::string>{"--catalog", o.files.catalog},
                                                        o.out + "/logs/ttvla-expert.log"));
    } else {
      std::vector<std::string> args = {"--weights", o.weights, "--temperature", exact(o.temperature)};
      if (o.greedy) args.push_back("--greedy");
      args.insert(args.end(), {"--update-interval", std::to_string(o.update_interval)});
      services.push_back(std::make_unique<ChildProcess>(bin + "/ttvla-inference", args,
                                                        o.out + "/logs/ttvla-inference.log"));
    }
  }

  dds::Participant participant({.name = "ttvla-eval", .domain_id = static_cast<uint32_t>(domain)});
  dds::Writer<msg::EpisodeCommand> commands(participant);
  dds::Reader<msg::EpisodeStatus> statuses(participant);
  dds::Reader<msg::Progress> progress(participant);  // shows that a reward service is on the graph
  dds::Reader<msg::Action> actions(participant);     // their adapter versions show the learner's updates arrive
  std::vector<std::unique_ptr<ChildProcess>>* arm_services_now = nullptr;
  // A service that dies is restarted (up to --restarts times each) and the episode it disrupted
  // is run again; returns the names of the services restarted now. Before the first episode
  // (services that cannot start at all) a death is an error.
  bool episodes_started = false;
  auto restart_dead_services = [&] {
    std::vector<ChildProcess*> dead;
    for (auto* group : {&services, arm_services_now})
      if (group)
        for (auto& s : *group)
          if (!s->running()) {
            const std::string what = s->name() + " " + s->exit_description() + " (log: " + s->log_path() + ")";
            if (!episodes_started || s->restarts() >= o.restarts) throw std::runtime_error(what);
            std::fprintf(stderr, "\n%s; restarting it (%d of %d restarts)\n", what.c_str(), s->restarts() + 1, o.restarts);
            dead.push_back(s.get());
          }
    if (dead.empty()) return std::string();
    // The restarted process talks UDP only: its peers still hold the dead one's shared-memory
    // port mapped until its lease ends, and a newcomer that took over that port would never
    // receive what they send there.
    std::string restarted;
    for (ChildProcess* s : dead) {
      s->restart({"TTVLA_PARTICIPANT_PROFILE=" + std::string(dds::profile::kParticipantUdp)});
      restarted += (restarted.empty() ? "" : ", ") + s->name();
    }
    return restarted;
  };
  // How long services may take to join before the run gives up. Local ones need seconds, but
  // under DDS Security on a loaded 2-core machine (the test suite) their handshakes took over
  // 30 s; the sim's own --join-timeout is 60 s.
  constexpr int kLocalJoinS = 60, kExternalJoinS = 120;
  // The TT-VLA arm starts once the learner reads commands (sim + inference + learner) and the
  // reward service publishes progress.
  auto wait_for_arm_services = [&](std::vector<std::unique_ptr<ChildProcess>>& group) {
    arm_services_now = &group;
    const int wait_s = o.estimator == "external" || external ? kExternalJoinS : kLocalJoinS;
    const auto deadline = Clock::now() + std::chrono::seconds(wait_s);
    // External services: the learner's readiness is not visible from here; the warm-up episode
    // below absorbs a learner that is still matching.
    auto ready = [&] { return external || group.back()->log_contains("ready on domain"); };
    // This run's reader of actions too: the warm-up checks the adapter versions they carry.
    while (!(commands.matched() >= 3 && progress.matched() >= 1 && actions.matched() >= 1 && ready())) {
      restart_dead_services();
      if (shutdown_requested()) throw std::runtime_error("interrupted while waiting for the learner and the reward service");
      if (Clock::now() > deadline)
        throw std::runtime_error("the learner and a progress publisher did not join domain " + std::to_string(domain) +
                                 " within " + std::to_string(wait_s) + " s" +
                                 (progress.matched() ? "" : " (no publisher of ttvla/progress)") +
                                 (actions.matched() ? "" : " (no publisher of ttvla/action)"));
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  };
  // The sim (a reader of commands, a writer of statuses); external: also the inference service,
  // which reads commands too.
  const size_t command_readers = external && o.policy == "vla" ? 2 : 1;
  auto wait_for_sim_and_policy = [&] {
    const int join_s = external ? kExternalJoinS : kLocalJoinS;
    const auto discovery_deadline = Clock::now() + std::chrono::seconds(join_s);
    // Every local service has said it is ready (a restarted one anew: its old reader of commands
    // may still count until its lease ends). The sim gives a policy a bounded time to match once
    // an episode starts; a policy still loading (under load, or with DDS Security's handshakes)
    // would miss it.
    auto services_ready = [&] {
      for (const auto& s : services)
        if (!s->log_contains("ready on domain")) return false;
      return true;
    };
    while (!(commands.matched() >= command_readers && statuses.matched() >= 1 && services_ready())) {
      restart_dead_services();
      if (shutdown_requested()) throw std::runtime_error("interrupted while waiting for the services to join");
      if (Clock::now() > discovery_deadline)
        throw std::runtime_error("the sim" + std::string(command_readers > 1 ? " and the inference service" : "") +
                                 " did not join domain " + std::to_string(domain) + " within " + std::to_string(join_s) + " s");
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  };

  // --resume: finished episodes on record are not run again (matched by task, arm and seed);
  // those that did not finish (a service kept dying, no final status) are dropped from the
  // record and run again.
  std::vector<EpisodeRecord> records;
  if (o.resume) {
    size_t unfinished = 0;
    for (auto& r : read_episode_records(log_path)) {
      if (r.finished)
        records.push_back(std::move(r));
      else
        ++unfinished;
    }
    if (unfinished > 0) {
      std::ofstream rewritten(log_path + ".tmp", std::ios::trunc);
      for (const auto& r : records) rewritten << r.to_json().dump() << "\n";
      rewritten.close();
      std::filesystem::rename(log_path + ".tmp", log_path);
      std::fprintf(stderr, "resuming: %zu episodes on record did not finish; they run again\n", unfinished);
    }
  }
  std::set<EpisodeKey> on_record;
  for (const auto& r : records) on_record.insert(key_of(r));
  if (o.resume) std::fprintf(stderr, "resuming: %zu episodes on record in %s\n", records.size(), log_path.c_str());
  std::ofstream episodes_log(log_path, std::ios::app);
  int shard_episodes = 0;  // per arm
  for (size_t task_index = 0; task_index < tasks.size(); ++task_index)
    for (int trial = 0; trial < o.trials; ++trial)
      shard_episodes += shard_of(o, task_index, static_cast<uint64_t>(trial), o.shard_count) == o.shard_index;
  const int total = static_cast<int>(arms.size()) * shard_episodes;
  ProgressBar bar("episodes", total);
  // Episode ids are unique per run (time-based prefix), so a sim never mistakes a new run's
  // episode for one it already ran.
  const uint64_t id_base = static_cast<uint64_t>(std::time(nullptr)) << 20;
  uint64_t next_id = id_base + 1;
  int successes = 0;
  for (const auto& r : records) successes += r.success;
  // Runs one episode through DDS and returns its record.
  // Set by run_episode: why its episode does not count (a service died during it), else empty;
  // and what this run saw of its actions.
  std::string disruption;
  ActionsSeen actions_seen;
  auto run_episode = [&](const std::string& task, const std::string& arm, uint64_t seed, int horizon,
                         bool continual = false) {
    disruption.clear();
    actions_seen = {};
    EpisodeRecord rec{task, arm, o.policy, "", seed, next_id++};
    msg::EpisodeCommand c = dds::make_sample<msg::EpisodeCommand>();
    c.episode_id(rec.episode_id);
    c.suite(o.suite.substr(0, 31));
    c.task(task);
    c.seed(rec.seed);
    c.mode(o.mode == "realtime" ? msg::REALTIME : msg::LOCKSTEP);
    c.horizon_steps(horizon);
    c.continual(continual);
    c.kind(msg::START);
    const auto started = Clock::now();
    msg::Progress drained;
    msg::Action action;
    while (progress.try_take(drained) || actions.try_take(action)) {  // leftovers of earlier episodes
    }
    auto keep_progress = [&rec](const msg::Progress& p) {
      if (p.episode_id() != rec.episode_id) return;
      if (rec.progress.size() <= p.step()) rec.progress.resize(p.step() + 1, -1.0f);
      rec.progress[p.step()] = p.progress();
    };
    auto take_actions = [&] {
      while (actions.try_take(action)) {
        if (action.episode_id() != rec.episode_id) continue;
        ++actions_seen.count;
        actions_seen.newest_adapter = std::max(actions_seen.newest_adapter, action.adapter_version());
        actions_seen.last_step = std::max<int64_t>(actions_seen.last_step, action.step());
      }
    };
    if (!commands.write(c)) throw std::runtime_error("could not publish the episode command");
    msg::EpisodeStatus s;
    bool done = false;
    while (!done) {
      if (const std::string restarted = restart_dead_services(); !restarted.empty()) {
        disruption = restarted + " died during the episode";
        c.kind(msg::STOP);  // the sim ends it between two steps
        if (!commands.write(c)) std::fprintf(stderr, "could not publish the STOP of the disrupted episode\n");
        rec.reason = disruption;
        break;
      }
      if (shutdown_requested())
        throw std::runtime_error("interrupted; finished episodes are in " + o.out + "/episodes.jsonl");
      if (Clock::now() - started > std::chrono::duration<double>(o.episode_timeout_s)) {
        rec.reason = "no final status within " + std::to_string(o.episode_timeout_s) + " s";
        break;
      }
      while (progress.try_take(drained)) keep_progress(drained);
      take_actions();
      if (!statuses.take(s, std::chrono::milliseconds(20))) continue;
      if (s.episode_id() != rec.episode_id) continue;
      if (s.state() == msg::FINISHED || s.state() == msg::FAILED) {
        rec.finished = s.state() == msg::FINISHED;
        rec.success = rec.finished && s.success();
        rec.reason = s.reason().to_string();
        done = true;
        // External services: a policy that died (and was restarted by whoever runs it) shows as
        // the sim's timeout waiting for an action.
        if (rec.reason.rfind("no action for step", 0) == 0) disruption = rec.reason;
      }
    }
    rec.wall_s = std::chrono::duration<double>(Clock::now() - started).count();
    // The final status can overtake the last progress (of the final observation) and the last
    // action, which come from other writers: wait for them, bounded, when a reward service is
    // scoring this episode and, in lockstep (where every step had its action), when this run
    // hears its actions at all.
    const auto late_deadline = Clock::now() + std::chrono::seconds(2);
    auto progress_due = [&] { return !rec.progress.empty() && static_cast<int>(rec.progress.size()) <= horizon; };
    auto action_due = [&] {
      return done && o.mode == "lockstep" && actions_seen.count > 0 && actions_seen.last_step + 1 < static_cast<int64_t>(s.step());
    };
    while ((progress_due() || action_due()) && Clock::now() < late_deadline) {
      if (progress.take(drained, std::chrono::milliseconds(5))) keep_progress(drained);
      take_actions();
    }
    take_actions();
    return rec;
  };
  for (const auto& arm : arms) {
    // The TT-VLA arm adds the reward and learner participants for its episodes only: while no
    // learner is on the graph, the inference service never waits for or receives adapters.
    std::vector<std::unique_ptr<ChildProcess>> arm_services;
    std::optional<UpdateLog> update_log;
    if (learns(arm)) {
      if (!external && o.estimator != "external")  // external: the user's own publisher of ttvla/progress joins
        arm_services.push_back(std::make_unique<ChildProcess>(
            bin + "/ttvla-reward", std::vector<std::string>{"--estimator", o.estimator, "--weights", o.progress_weights},
            o.out + "/logs/ttvla-reward.log"));
      if (!external) {
        update_log.emplace(o.out + "/logs/" + arm + "-updates.jsonl");
        std::vector<std::string> args = {"--weights", o.weights, "--update-interval", std::to_string(o.update_interval),
                                         "--diagnostics", update_log->path(), "--mode", arm};
        if (arm == "deploy") {
          const auto deploy = o.deploy.learner_args();
          args.insert(args.end(), deploy.begin(), deploy.end());
        } else {
          args.insert(args.end(), {"--lr", exact(o.lr), "--epochs", std::to_string(o.epochs), "--advantage", o.advantage});
        }
        arm_services.push_back(std::make_unique<ChildProcess>(bin + "/ttvla-learner", args,
                                                              o.out + "/logs/" + arm + "-learner.log"));
      }
    }
    // The process of a suspect, when this run started it.
    auto local_service = [&](WarmupSuspect suspect) -> ChildProcess* {
      if (external) return nullptr;
      switch (suspect) {
        case WarmupSuspect::policy: return services[1].get();
        case WarmupSuspect::reward: return o.estimator == "external" ? nullptr : arm_services.front().get();
        case WarmupSuspect::learner: return arm_services.back().get();
        case WarmupSuspect::none: break;
      }
      return nullptr;
    };
    // The graph is complete again (at the start, and after a service was restarted): the arm's
    // services have joined and, for TT-VLA, a warm-up episode that is not recorded has run: a
    // writer may match a reader a little after the reader matched it, and a sample written in
    // between never arrives; the first recorded episode then lost its first progress and stalled
    // on the adapter it never got.
    //
    // The warm-up also shows that the whole loop works: every observation got its progress, and
    // the action due after the first update carried the adapter. Matching is per side and per
    // pair of participants, so a service that said it was ready may still miss a peer for a
    // while (seen with DDS Security on a loaded machine); a warm-up that falls short runs again.
    auto ready_for_episodes = [&] {
      constexpr int kWarmups = 6;
      for (int attempt = 1;; ++attempt) {
        // At once when nothing changed since the last attempt; after a restart, until it joined.
        wait_for_sim_and_policy();
        if (!learns(arm)) return;
        wait_for_arm_services(arm_services);
        const EpisodeRecord warmup = run_episode(tasks.front(), arm, o.seed, o.update_interval + 1);
        const WarmupShortfall shortfall = warmup_shortfall(warmup, o.update_interval + 1, actions_seen);
        if (shortfall.why.empty()) {
          std::fprintf(stderr, "\nwarm-up episode %d of %d: the whole loop answered; the episodes start\n", attempt, kWarmups);
          return;
        }
        if (attempt == kWarmups)
          throw std::runtime_error("the TT-VLA loop on domain " + std::to_string(domain) + " is incomplete after " +
                                   std::to_string(kWarmups) + " warm-up episodes: in the last, " + shortfall.why);
        // Waiting helps a match that came late. A suspect that has had a long time to match (the
        // sim waited its whole join timeout for a policy; the reward service or learner has run
        // for kSuspectGrace) is replaced by a fresh participant: with DDS Security on a loaded
        // machine, one pair's handshake was seen to fail for minutes. A service restarted a
        // moment ago is given time instead: a participant that talks UDP only, as a restarted one
        // does, can take seconds to match. The replacement talks UDP only too.
        constexpr auto kSuspectGrace = std::chrono::seconds(30);
        ChildProcess* stuck = local_service(shortfall.suspect);
        if (stuck && shortfall.suspect != WarmupSuspect::policy && stuck->uptime() < kSuspectGrace) stuck = nullptr;
        std::string restarting;
        if (stuck) {
          stuck->restart({"TTVLA_PARTICIPANT_PROFILE=" + std::string(dds::profile::kParticipantUdp)});
          restarting = "restarting " + stuck->name() + " and ";
        }
        std::fprintf(stderr, "\nwarm-up episode %d of %d: %s; %srunning it again\n", attempt, kWarmups,
                     shortfall.why.c_str(), restarting.c_str());
        // A warm-up takes a fraction of a second: without a pause, six of them would give a late
        // match no time at all.
        std::this_thread::sleep_for(std::chrono::seconds(attempt));
      }
    };
    ready_for_episodes();
    episodes_started = true;
    for (size_t task_index = 0; task_index < tasks.size(); ++task_index)
      for (int trial = 0, run_of_task = 0; trial < o.trials; ++trial) {
        const std::string& task = tasks[task_index];
        if (shutdown_requested()) throw std::runtime_error("interrupted; finished episodes are in " + o.out + "/episodes.jsonl");
        // --workers: this worker's share; every arm of a (task, trial) runs in the same worker.
        if (shard_of(o, task_index, static_cast<uint64_t>(trial), o.shard_count) != o.shard_index) continue;
        const uint64_t seed = o.seed + static_cast<uint64_t>(trial);
        if (on_record.count({task, arm, seed})) continue;
        // --continual: every episode of the task after the first this run starts keeps the adapter.
        // deploy: always so.
        const bool continual = ((o.continual && arm == "ttvla") || arm == "deploy") && run_of_task++ > 0;
        EpisodeRecord rec = run_episode(task, arm, seed, o.horizon_steps, continual);
        for (int retry = 1; !disruption.empty() && retry <= o.retries; ++retry) {
          std::fprintf(stderr, "\nepisode %s seed %llu: %s; running it again (retry %d of %d)\n", task.c_str(),
                       static_cast<unsigned long long>(seed), disruption.c_str(), retry, o.retries);
          ready_for_episodes();
          rec = run_episode(task, arm, seed, o.horizon_steps, continual);
        }
        if (update_log)  // one update per K steps, the last after the final step
          rec.updates = update_log->take(rec.episode_id, static_cast<size_t>(o.horizon_steps / o.update_interval),
                                         std::chrono::seconds(5));
        if (!disruption.empty()) rec.finished = false;  // kept, with its reason, as not finished
        successes += rec.success;
        records.push_back(rec);
        episodes_log << rec.to_json().dump() << std::endl;
        bar.update(static_cast<int>(records.size()),
                   arm + " " + task + "  success " + std::to_string(100 * successes / static_cast<int>(records.size())) + "%");
      }
    arm_services_now = nullptr;
  }
  finish_report(o, suite, tasks, arms, records);
}

// --workers N: N `ttvla eval` processes, each with its own services on a DDS domain of its own
// and an N-th of the episodes (OUT/workers/<i>), merged into OUT when all are done.
void run_eval_workers(const EvalOptions& o) {
  if (o.services != "local") throw std::invalid_argument("--workers starts its own services: it needs --services local");
  const std::vector<std::string> arms = split(o.arms, ',');
  const sim::TaskSuite suite = sim::TaskSuite::load(o.files.tasks);
  const std::vector<std::string> tasks = suite.resolve_suite(o.suite);
  dds::DomainLease lease;
  const int base = run_domain(o, static_cast<uint32_t>(o.workers), lease);
  const std::string merged_path = episodes_path(o);
  std::filesystem::create_directories(o.out + "/workers");
  auto worker_log = [&](int i) { return o.out + "/workers/" + std::to_string(i) + "/episodes.jsonl"; };
  if (o.resume) {
    // Records already merged (or placed there by hand, such as a baseline arm run elsewhere on the
    // same seeds) go to the worker whose share they are, so that no worker runs them again.
    std::vector<std::set<EpisodeKey>> have(o.workers);
    for (int i = 0; i < o.workers; ++i)
      for (const auto& r : read_episode_records(worker_log(i))) have[i].insert(key_of(r));
    for (const auto& r : read_episode_records(merged_path)) {
      const auto task = std::find(tasks.begin(), tasks.end(), r.task);
      if (task == tasks.end() || r.seed < o.seed || r.seed >= o.seed + static_cast<uint64_t>(o.trials)) continue;
      const int i = shard_of(o, static_cast<size_t>(task - tasks.begin()), r.seed - o.seed, o.workers);
      if (!have[i].insert(key_of(r)).second) continue;
      std::filesystem::create_directories(o.out + "/workers/" + std::to_string(i));
      std::ofstream(worker_log(i), std::ios::app) << r.to_json().dump() << "\n";
    }
  }
  std::vector<std::unique_ptr<ChildProcess>> workers;
  for (int i = 0; i < o.workers; ++i) {
    std::vector<std::string> args = to_args(o);
    const std::string dir = o.out + "/workers/" + std::to_string(i);
    args.insert(args.end(), {"--out", dir, "--domain", std::to_string((base + i) % 233), "--shard",
                             std::to_string(i) + "/" + std::to_string(o.workers)});
    workers.push_back(std::make_unique<ChildProcess>(executable_dir() + "/ttvla", args, dir + ".log"));
  }
  const int total = static_cast<int>(tasks.size() * arms.size()) * o.trials;
  ProgressBar bar("episodes", total);
  auto finished_episodes = [&] {
    int n = 0;
    for (int i = 0; i < o.workers; ++i) {
      std::ifstream in(worker_log(i));
      for (std::string line; std::getline(in, line);) ++n;
    }
    return n;
  };
  for (bool running = true; running;) {
    running = false;
    for (auto& w : workers) running |= w->running();
    if (shutdown_requested()) throw std::runtime_error("interrupted; finished episodes are in " + o.out + "/workers/*/episodes.jsonl");
    bar.update(finished_episodes(), std::to_string(o.workers) + " workers");
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  for (auto& w : workers)
    if (w->exit_description() != "exited with status 0")
      throw std::runtime_error("a worker " + w->exit_description() + " (log: " + w->log_path() +
                               "); its finished episodes are kept: run again with --resume");
  // One record per (task, arm, seed): a resumed run with another worker count may have run an
  // episode in two workers' folders; the first on record wins.
  std::vector<EpisodeRecord> records;
  std::set<EpisodeKey> seen;
  std::ofstream merged(merged_path, std::ios::trunc);
  for (int i = 0; i < o.workers; ++i)
    for (auto& r : read_episode_records(worker_log(i))) {
      if (!seen.insert(key_of(r)).second) continue;
      merged << r.to_json().dump() << "\n";
      records.push_back(std::move(r));
    }
  finish_report(o, suite, tasks, arms, records);
}

void add_eval_options(CLI::App* cmd, EvalOptions& o) {
  o.files.add_options(cmd);
  cmd->add_option("--policy", o.policy, "policy participant: the scripted expert or the compact VLA")
      ->check(CLI::IsMember({"expert", "vla"}))->capture_default_str();
  cmd->add_option("--weights", o.weights, "--policy vla: base weights")->capture_default_str();
  cmd->add_option("--temperature", o.temperature, "--policy vla: sampling temperature")->capture_default_str();
  cmd->add_flag("--greedy", o.greedy, "--policy vla: argmax actions instead of sampling");
  cmd->add_flag("--continual", o.continual,
                "--arms ttvla: keep the adapter (and the learner's optimiser) from one episode of a task to the next, "
                "in the order of the seeds; each task, and each worker's share of it, starts from the shipped policy");
  cmd->add_option("--estimator", o.estimator, "--arms ttvla: progress estimator of the reward service (learned: pixels and instruction; oracle: sim state); external: start none and wait for your own (docs/PROGRESS.md)")
      ->check(CLI::IsMember({"learned", "oracle", "external"}))->capture_default_str();
  cmd->add_option("--progress-weights", o.progress_weights, "--estimator learned: the estimator's weights")
      ->capture_default_str();
  cmd->add_option("--lr", o.lr, "--arms ttvla: the learner's AdamW learning rate")
      ->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--epochs", o.epochs, "--arms ttvla: the learner's gradient steps per update")
      ->check(CLI::Range(1, 64))->capture_default_str();
  cmd->add_option("--advantage", o.advantage,
                  "--arms ttvla: the learner's advantage, progress (r_t), centered (r_t minus the update's mean), "
                  "gae, or random-sign (+-r_t, a control); ttrl: the TTRL baseline instead of TT-VLA (majority-vote "
                  "pseudo-labels; use --update-interval 1); entropy: the Tent-style baseline (minimise the action "
                  "entropy at each batch's observations)")
      ->check(CLI::IsMember(learner::advantage_option_names()))->capture_default_str();
  auto& D = o.deploy.config;
  cmd->add_option("--deploy-lr", D.lr, "--arms deploy: the learner's AdamW learning rate")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--deploy-epochs", o.deploy.epochs, "--arms deploy: minibatch steps per update")->check(CLI::Range(1, 64))->capture_default_str();
  cmd->add_option("--deploy-credit", o.deploy.credit, "--arms deploy: to-go (progress still to come from each step), episode (its return) or step (r_t), against the replay's mean at that step")
      ->check(CLI::IsMember(learner::credit_names()))->capture_default_str();
  cmd->add_option("--deploy-replay-episodes", D.replay_episodes, "--arms deploy: finished episodes in the replay")->check(CLI::Range(1, 1000))->capture_default_str();
  cmd->add_option("--deploy-minibatch", D.minibatch, "--arms deploy: transitions per step")->check(CLI::Range(1, 4096))->capture_default_str();
  cmd->add_option("--deploy-warmup-episodes", D.warmup_episodes, "--arms deploy: episodes with the base policy first")->check(CLI::Range(0, 1000))->capture_default_str();
  cmd->add_option("--deploy-guard-window", D.guard_window, "--arms deploy: the guard's rolling window (episodes)")->check(CLI::Range(1, 1000))->capture_default_str();
  cmd->add_option("--deploy-kl-coef", D.kl_coef, "--arms deploy: beta of the KL-to-base penalty")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--deploy-kl-max", D.kl_max, "--arms deploy: bound on KL to the base per step (nats)")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--deploy-guard-z", D.guard_z, "--arms deploy: the rollback margin in standard errors of the difference, where larger than --deploy-guard-margin")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--deploy-guard-margin", D.guard_margin, "--arms deploy: roll back below the base's mean progress return by this much")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--update-interval", o.update_interval, "--arms ttvla, deploy: K, steps per update")
      ->check(CLI::Range(1, 1024))->capture_default_str();
  cmd->add_option("--suite", o.suite, "suite (training, execution, vision, semantics, unseen) or task id")->capture_default_str();
  cmd->add_option("--trials", o.trials, "episodes per task and arm")->capture_default_str();
  cmd->add_option("--seed", o.seed, "seed of the first trial (trial i uses seed + i)")->capture_default_str();
  cmd->add_option("--arms", o.arms, "comma-separated arms")->capture_default_str();
  cmd->add_option("--mode", o.mode, "timing mode")->check(CLI::IsMember({"lockstep", "realtime"}))->capture_default_str();
  cmd->add_option("--horizon", o.horizon_steps, "steps per episode")->capture_default_str()->check(CLI::Range(1, 1000));
  cmd->add_option("--episode-timeout", o.episode_timeout_s, "seconds before an episode is given up")->capture_default_str();
  cmd->add_flag("--resume", o.resume, "continue the run in --out: skip the episodes already in episodes.jsonl");
  cmd->add_option("--domain", o.domain, "DDS domain id (default: $TTVLA_DOMAIN, else one per run)");
  cmd->add_option("--restarts", o.restarts, "times each local service is restarted after it died")
      ->capture_default_str()->check(CLI::Range(0, 100));
  cmd->add_option("--retries", o.retries, "times an episode that a dead service disrupted is run again")
      ->capture_default_str()->check(CLI::Range(0, 100));
  cmd->add_option("--workers", o.workers, "worker groups (sim, policy, reward, learner each, a DDS domain each) "
                                         "that share the episodes: by (task, trial), or whole tasks when an arm carries its adapter "
                                         "across a task's episodes (deploy, --continual)")
      ->capture_default_str()->check(CLI::Range(1, 32));
  static std::string shard;
  cmd->add_option("--shard", shard, "I/N: run only the episodes whose (task, trial) index, or task index with deploy or --continual, is I modulo N (what --workers gives each worker)")
      ->each([&o](const std::string& text) {
        const size_t slash = text.find('/');
        if (slash == std::string::npos || text.find('/', slash + 1) != std::string::npos)
          throw CLI::ValidationError("--shard", "expected I/N, got '" + text + "'");
        try {
          size_t used_i = 0, used_n = 0;
          o.shard_index = std::stoi(text.substr(0, slash), &used_i);
          o.shard_count = std::stoi(text.substr(slash + 1), &used_n);
          if (used_i != slash || used_n != text.size() - slash - 1) throw std::invalid_argument("trailing characters");
        } catch (const std::exception&) {
          throw CLI::ValidationError("--shard", "expected two integers I/N, got '" + text + "'");
        }
        if (o.shard_count < 1 || o.shard_index < 0 || o.shard_index >= o.shard_count)
          throw CLI::ValidationError("--shard", "expected 0 <= I < N, got '" + text + "'");
      });
  cmd->add_option("--services", o.services,
                  "local: start the services as child processes; external: they run elsewhere (other hosts, "
                  "containers) and join the domain; one arm, the one they make up")
      ->check(CLI::IsMember({"local", "external"}))->capture_default_str();
}

}  // namespace

// The eval and up commands: one worker group here, or --workers N of them as child processes.
void run_eval_command(const EvalOptions& o) {
  install_shutdown_handlers();
  if (o.workers > 1)
    run_eval_workers(o);
  else
    run_eval(o);
}

void add_eval_command(CLI::App& app) {
  auto opts = std::make_shared<EvalOptions>();
  CLI::App* cmd = app.add_subcommand("eval", "run a suite through DDS and write DIR/results.json");
  add_eval_options(cmd, *opts);
  cmd->add_option("--out", opts->out, "output folder")->required();
  cmd->callback([opts] { run_eval_command(*opts); });
}

void add_up_command(CLI::App& app) {
  auto opts = std::make_shared<EvalOptions>();
  opts->suite = "unseen";
  opts->trials = 4;
  opts->policy = "vla";
  opts->arms = "baseline,ttvla";
  opts->out = "out/up";
  CLI::App* cmd = app.add_subcommand("up", "the main job: the four services on this host, baseline and TT-VLA on the unseen suite");
  add_eval_options(cmd, *opts);
  cmd->add_option("--out", opts->out, "output folder")->capture_default_str();
  cmd->callback([opts] { run_eval_command(*opts); });
}

}  // namespace ttvla::cli
