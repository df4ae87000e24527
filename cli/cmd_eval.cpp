// `ttvla eval`: runs a suite through DDS. It starts the sim and the policy as separate
// participants (child processes), sends one EpisodeCommand per (task, trial), waits for each
// EpisodeStatus, appends per-episode records to DIR/episodes.jsonl as they finish, and writes
// DIR/results.json. Every arm uses the same seeds (seed, seed + 1, ...), so arms are paired.
// `ttvla up` is an eval with the shipped defaults. The parts (ledger, supervisor, episode
// client, warm-up check, update log) are the orchestrator library; this file is the options and
// their wiring.
#include <nlohmann/json.hpp>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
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
#include "ttvla/orchestrator/episode_client.h"
#include "ttvla/orchestrator/ledger.h"
#include "ttvla/orchestrator/supervisor.h"
#include "ttvla/orchestrator/update_log.h"
#include "ttvla/orchestrator/warmup.h"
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
  double join_timeout_s = 120;  // for participants this run did not start (--policy/--estimator/--services external)
  std::string services = "local";  // external: the services run elsewhere (other hosts, containers)
  // --policy openpi: the bridge's server and mapping file
  std::string server, mapping;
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
    // As ttvla-learner arguments.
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

// Whether `arm` keeps its adapter from one episode of a task to the next: deploy always, ttvla
// with --continual.
bool carries_adapter(const EvalOptions& o, const std::string& arm) {
  return arm == "deploy" || (o.continual && arm == "ttvla");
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

// Each shard runs whole tasks when an arm carries its adapter across a task's episodes.
orchestrator::ShardPlan shard_plan(const EvalOptions& o, int shards) {
  const auto arms = split(o.arms, ',');
  const bool by_task = std::any_of(arms.begin(), arms.end(), [&](const auto& arm) { return carries_adapter(o, arm); });
  return {.trials = o.trials, .count = shards, .by_task = by_task};
}

// The command's options as `ttvla eval` arguments for the workers of --workers, from the parse
// itself (parsed_options, so an option is defined once, in add_eval_options): each option given
// on the command line with its values, every other one with its default (`ttvla up`'s own
// defaults reach its workers too), flags only when on; not those the caller sets per worker.
std::vector<std::string> worker_args(const CLI::App& command) {
  static const std::set<std::string> per_worker = {"out", "domain", "workers", "shard"};
  std::vector<std::string> args = {"eval"};
  for (const ParsedOption& option : parsed_options(command)) {
    if (per_worker.count(option.name) > 0) continue;
    if (option.flag) {
      if (option.values.front() == "true") args.push_back("--" + option.name);
      continue;
    }
    for (const auto& value : option.values)
      if (!value.empty()) args.insert(args.end(), {"--" + option.name, value});
  }
  return args;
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

// results.json (under `header`), .csv, .md and plots of `records` in o.out, and the table on stdout.
void finish_report(const EvalOptions& o, const nlohmann::json& header, const sim::TaskSuite& suite,
                   const std::vector<std::string>& tasks, const std::vector<std::string>& arms,
                   const std::vector<EpisodeRecord>& records) {
  TaskGroups groups;
  for (const char* group : {"execution", "vision", "semantics", "training", "control"})
    groups.emplace_back(group, suite.resolve_suite(group));
  write_eval_report(o.out, header, tasks, arms, records, groups, o.update_interval);
  print_table(tasks, arms, records);
  std::printf("\nwrote %s/results.json (%zu episodes), results.csv, results.md (Table 1 layout) and plots\n",
              o.out.c_str(), records.size());
}

// The run's first DDS domain: --domain, else $TTVLA_DOMAIN, else leased for as long as `lease`
// lives, so that concurrent runs never share one.
int run_domain(const EvalOptions& o, uint32_t count, dds::DomainLease& lease) {
  return o.domain >= 0 ? o.domain : static_cast<int>(dds::domain_from_env_or_lease(lease, count));
}

// The arms with a reward service and a learner: ttvla (the paper's per-episode learner) and
// deploy (the deployment-time learner, its adapter kept across a task's episodes).
bool learns(const std::string& arm) { return arm == "ttvla" || arm == "deploy"; }

// One worker group: the run's services, its ledger, and every (arm, task, trial) of its shard.
void run_eval(const EvalOptions& o, const nlohmann::json& header) {
  using orchestrator::Supervisor;
  if (o.trials <= 0) throw std::invalid_argument("--trials must be > 0");
  if (o.out.empty()) throw std::invalid_argument("--out is required");
  const std::vector<std::string> arms = split(o.arms, ',');
  for (const auto& arm : arms) {
    if (arm != "baseline" && !learns(arm))
      throw std::invalid_argument("--arms: unknown arm '" + arm + "' (known: baseline, ttvla, deploy)");
    if (learns(arm) && o.policy == "expert")
      throw std::invalid_argument("--arms " + arm + " needs --policy vla, openpi or external (the expert does not adapt)");
  }
  const bool external = o.services == "external";
  const bool openpi = o.policy == "openpi";
  if (openpi && o.server.empty() && o.services != "external")
    throw std::invalid_argument("--policy openpi needs --server ws://HOST:PORT");
  if (external && arms.size() != 1)
    throw std::invalid_argument("--services external runs one arm (the services on the graph decide which): got --arms " + o.arms);
  const sim::TaskSuite suite = sim::TaskSuite::load(o.files.tasks);
  const std::vector<std::string> tasks = suite.resolve_suite(o.suite);
  std::filesystem::create_directories(o.out + "/logs");
  // --resume: finished episodes on record are not run again (matched by task, arm and seed).
  orchestrator::RunLedger ledger(o.out + "/episodes.jsonl", o.resume);
  if (ledger.dropped_unfinished() > 0)
    std::fprintf(stderr, "resuming: %zu episodes on record did not finish; they run again\n", ledger.dropped_unfinished());
  if (o.resume) std::fprintf(stderr, "resuming: %zu episodes on record in %s\n", ledger.records().size(), ledger.path().c_str());
  // Data-sharing pools of killed processes stay in /dev/shm; remove those (live ones are kept).
  dds::clean_shared_memory();

  // Each run gets its own DDS domain unless told otherwise, so concurrent runs never cross-talk.
  dds::DomainLease lease;
  const int domain = run_domain(o, 1, lease);
  setenv("TTVLA_DOMAIN", std::to_string(domain).c_str(), 1);
  // --services external starts nothing: the sim and the policy (and for a learning arm the
  // reward and the learner) join the domain from wherever they run.
  Supervisor services(executable_dir(), o.restarts);
  auto log_of = [&](const std::string& name) { return o.out + "/logs/" + name + ".log"; };
  const std::string policy_service = o.policy == "expert" ? "ttvla-expert" : openpi ? "ttvla-policy-bridge" : "ttvla-inference";
  // The learning arms' learner adapts the compact model: the shipped one here or (external) one
  // run elsewhere. An openpi server adapts itself from the progress the bridge forwards.
  const bool our_learner = !openpi;
  // --policy external: the user's own participant acts (docs/POLICY.md); none is started here.
  const bool external_policy = o.policy == "external";
  if (!external) {
    services.start(Supervisor::Scope::run, "ttvla-sim", {"--catalog", o.files.catalog, "--tasks", o.files.tasks},
                   log_of("ttvla-sim"));
    if (o.policy == "expert") {
      services.start(Supervisor::Scope::run, policy_service, {"--catalog", o.files.catalog}, log_of(policy_service));
    } else if (openpi) {
      std::vector<std::string> args = {"--server", o.server};
      if (!o.mapping.empty()) args.insert(args.end(), {"--mapping", o.mapping});
      if (std::any_of(arms.begin(), arms.end(), learns)) args.push_back("--forward-progress");
      services.start(Supervisor::Scope::run, policy_service, args, log_of(policy_service));
    } else if (!external_policy) {
      std::vector<std::string> args = {"--weights", o.weights, "--temperature", exact(o.temperature)};
      if (o.greedy) args.push_back("--greedy");
      args.insert(args.end(), {"--update-interval", std::to_string(o.update_interval)});
      services.start(Supervisor::Scope::run, policy_service, args, log_of(policy_service));
    }
  }
  orchestrator::EpisodeClient client(static_cast<uint32_t>(domain));
  auto check_services = [&] { return services.restart_dead(); };

  // How long services may take to join before the run gives up. Local ones need seconds, but
  // under DDS Security on a loaded 2-core machine (the test suite) their handshakes took over
  // 30 s; the sim's own --join-timeout is 60 s. Participants started elsewhere: --join-timeout.
  constexpr double kLocalJoinS = 60;
  // Waits until `joined` holds, restarting services that die; `what` names who did not join.
  auto wait_until = [&](double wait_s, const std::function<bool()>& joined, const std::function<std::string()>& what) {
    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(wait_s));
    while (!joined()) {
      check_services();
      if (shutdown_requested()) throw std::runtime_error("interrupted while waiting for the services to join");
      if (Clock::now() > deadline)
        throw std::runtime_error(what() + " did not join domain " + std::to_string(domain) + " within " +
                                 exact(wait_s) + " s");
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  };
  // The sim (a reader of commands, a writer of statuses); external: also the inference service,
  // which reads commands too; --policy external: a writer of actions (a policy need not read
  // commands). Every local service has said it is ready (a restarted one anew:
  // its old reader of commands may still count until its lease ends): the sim gives a policy a
  // bounded time to match once an episode starts, and a policy still loading would miss it.
  const size_t command_readers = external && o.policy == "vla" ? 2 : 1;
  // A learning arm's readers of commands: the sim, a policy of ours that reads them (inference,
  // bridge), the learner.
  const size_t arm_command_readers = 1 + (o.policy == "vla" || openpi ? 1 : 0) + (our_learner ? 1 : 0);
  auto wait_for_sim_and_policy = [&] {
    wait_until(
        external ? o.join_timeout_s : kLocalJoinS,
        [&] {
          return client.command_readers() >= command_readers && client.status_writers() >= 1 &&
                 services.ready(Supervisor::Scope::run);
        },
        [&] { return "the sim" + std::string(command_readers > 1 ? " and the inference service" : ""); });
    if (external_policy)
      wait_until(o.join_timeout_s, [&] { return client.action_writers() >= 1; },
                 [&] { return std::string("no policy (a publisher of ttvla/action, docs/POLICY.md)"); });
  };
  // A learning arm starts once the learner reads commands (sim + inference + learner), the
  // reward service publishes progress, and this run's reader of actions has matched (the
  // warm-up checks the adapter versions they carry). External services: the learner's
  // readiness is not visible from here; the warm-up episode absorbs a learner still matching.
  auto wait_for_arm_services = [&] {
    wait_until(
        o.estimator == "external" || external || external_policy ? o.join_timeout_s : kLocalJoinS,
        [&] {
          return client.command_readers() >= arm_command_readers && client.progress_writers() >= 1 &&
                 client.action_writers() >= 1 &&
                 (external || services.ready(Supervisor::Scope::arm));
        },
        [&] {
          return std::string(our_learner ? "the learner and a progress publisher" : "a progress publisher") +
                 (client.progress_writers() ? "" : " (no publisher of ttvla/progress)") +
                 (client.action_writers() ? "" : " (no publisher of ttvla/action)");
        });
  };

  const orchestrator::ShardPlan plan = shard_plan(o, o.shard_count);
  ProgressBar bar("episodes", static_cast<int>(arms.size()) * plan.episodes_of(o.shard_index, tasks.size()));
  for (const auto& arm : arms) {
    // A learning arm adds the reward and learner participants for its episodes only: while no
    // learner is on the graph, the inference service never waits for or receives adapters.
    std::optional<orchestrator::UpdateLog> update_log;
    if (learns(arm) && !external) {
      if (o.estimator != "external")  // external: the user's own publisher of ttvla/progress joins
        services.start(Supervisor::Scope::arm, "ttvla-reward", {"--estimator", o.estimator, "--weights", o.progress_weights},
                       log_of("ttvla-reward"));
      if (our_learner) update_log.emplace(o.out + "/logs/" + arm + "-updates.jsonl");
    }
    if (learns(arm) && !external && our_learner) {
      std::vector<std::string> args = {"--weights", o.weights, "--update-interval", std::to_string(o.update_interval),
                                       "--diagnostics", update_log->path(), "--mode", arm};
      if (arm == "deploy") {
        const auto deploy = o.deploy.learner_args();
        args.insert(args.end(), deploy.begin(), deploy.end());
      } else {
        args.insert(args.end(), {"--lr", exact(o.lr), "--epochs", std::to_string(o.epochs), "--advantage", o.advantage});
      }
      services.start(Supervisor::Scope::arm, "ttvla-learner", args, log_of(arm + "-learner"));
    }
    // The process of a warm-up's suspect, when this run started it.
    auto local_service = [&](orchestrator::WarmupSuspect suspect) -> ChildProcess* {
      switch (suspect) {
        case orchestrator::WarmupSuspect::policy: return services.find(policy_service);
        case orchestrator::WarmupSuspect::reward: return services.find("ttvla-reward");
        case orchestrator::WarmupSuspect::learner: return services.find("ttvla-learner");
        case orchestrator::WarmupSuspect::none: break;
      }
      return nullptr;
    };
    // The graph is complete again (at the start, and after a service was restarted): the arm's
    // services have joined and, for a learning arm, a warm-up episode that is not recorded has
    // run: a writer may match a reader a little after the reader matched it, and a sample
    // written in between never arrives; the first recorded episode then lost its first progress
    // and stalled on the adapter it never got.
    //
    // The warm-up also shows that the whole loop works: every observation got its progress, and
    // the action due after the first update carried the adapter. Matching is per side and per
    // pair of participants, so a service that said it was ready may still miss a peer for a
    // while (seen with DDS Security on a loaded machine); a warm-up that falls short runs again.
    auto ready_for_episodes = [&] {
      constexpr int kWarmups = 6;
      const orchestrator::EpisodeSpec warmup_spec{.suite = o.suite, .task = tasks.front(), .arm = arm, .policy = o.policy,
                                                  .seed = o.seed, .horizon_steps = o.update_interval + 1,
                                                  .realtime = o.mode == "realtime", .timeout_s = o.episode_timeout_s};
      for (int attempt = 1;; ++attempt) {
        // At once when nothing changed since the last attempt; after a restart, until it joined.
        wait_for_sim_and_policy();
        if (!learns(arm)) return;
        wait_for_arm_services();
        const auto warmup = client.run(warmup_spec, check_services);
        const auto shortfall =
            orchestrator::warmup_shortfall(warmup.record, warmup_spec.horizon_steps, warmup.actions, our_learner);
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
        if (stuck && shortfall.suspect != orchestrator::WarmupSuspect::policy && stuck->uptime() < kSuspectGrace)
          stuck = nullptr;
        std::string restarting;
        if (stuck) {
          services.replace(*stuck);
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
    services.episodes_started();
    for (size_t task_index = 0; task_index < tasks.size(); ++task_index)
      for (int trial = 0, run_of_task = 0; trial < o.trials; ++trial) {
        const std::string& task = tasks[task_index];
        if (shutdown_requested()) throw std::runtime_error("interrupted; finished episodes are in " + ledger.path());
        // --workers: this worker's share; every arm of a (task, trial) runs in the same worker.
        if (plan.shard_of(task_index, static_cast<uint64_t>(trial)) != o.shard_index) continue;
        const uint64_t seed = o.seed + static_cast<uint64_t>(trial);
        if (ledger.has({task, arm, seed})) continue;
        // Every episode of the task after the first this run starts keeps the adapter.
        const bool continual = carries_adapter(o, arm) && run_of_task++ > 0;
        const orchestrator::EpisodeSpec spec{.suite = o.suite, .task = task, .arm = arm, .policy = o.policy, .seed = seed,
                                             .horizon_steps = o.horizon_steps, .continual = continual,
                                             .realtime = o.mode == "realtime", .timeout_s = o.episode_timeout_s};
        orchestrator::EpisodeOutcome episode = client.run(spec, check_services);
        for (int retry = 1; !episode.disruption.empty() && retry <= o.retries; ++retry) {
          std::fprintf(stderr, "\nepisode %s seed %llu: %s; running it again (retry %d of %d)\n", task.c_str(),
                       static_cast<unsigned long long>(seed), episode.disruption.c_str(), retry, o.retries);
          ready_for_episodes();
          episode = client.run(spec, check_services);
        }
        EpisodeRecord& rec = episode.record;
        if (update_log)  // one update per K steps, the last after the final step
          rec.updates = update_log->take(rec.episode_id, static_cast<size_t>(o.horizon_steps / o.update_interval),
                                         std::chrono::seconds(5));
        if (!episode.disruption.empty()) rec.finished = false;  // kept, with its reason, as not finished
        ledger.append(rec);
        const int done = static_cast<int>(ledger.records().size());
        bar.update(done, arm + " " + task + "  success " + std::to_string(100 * ledger.successes() / done) + "%");
      }
    services.end_arm();
  }
  finish_report(o, header, suite, tasks, arms, ledger.records());
}

// --workers N: N `ttvla eval` processes, each with its own services on a DDS domain of its own
// and an N-th of the episodes (OUT/workers/<i>), merged into OUT when all are done.
void run_eval_workers(const EvalOptions& o, const CLI::App& command, const nlohmann::json& header) {
  if (o.services != "local") throw std::invalid_argument("--workers starts its own services: it needs --services local");
  const std::vector<std::string> arms = split(o.arms, ',');
  const sim::TaskSuite suite = sim::TaskSuite::load(o.files.tasks);
  const std::vector<std::string> tasks = suite.resolve_suite(o.suite);
  dds::DomainLease lease;
  const int base = run_domain(o, static_cast<uint32_t>(o.workers), lease);
  const std::string merged_path = o.out + "/episodes.jsonl";
  orchestrator::refuse_unless_resuming(merged_path, o.resume);
  std::vector<std::string> worker_logs;
  for (int i = 0; i < o.workers; ++i) worker_logs.push_back(o.out + "/workers/" + std::to_string(i) + "/episodes.jsonl");
  std::filesystem::create_directories(o.out + "/workers");
  if (o.resume) orchestrator::distribute_to_workers(merged_path, worker_logs, tasks, o.seed, shard_plan(o, o.workers));
  std::vector<std::unique_ptr<ChildProcess>> workers;
  for (int i = 0; i < o.workers; ++i) {
    std::vector<std::string> args = worker_args(command);
    const std::string dir = o.out + "/workers/" + std::to_string(i);
    args.insert(args.end(), {"--out", dir, "--domain", std::to_string((base + i) % 233), "--shard",
                             std::to_string(i) + "/" + std::to_string(o.workers)});
    workers.push_back(start_service(executable_dir() + "/ttvla", args, dir + ".log"));
  }
  const int total = static_cast<int>(tasks.size() * arms.size()) * o.trials;
  ProgressBar bar("episodes", total);
  auto finished_episodes = [&] {
    int n = 0;
    for (const auto& path : worker_logs) {
      std::ifstream in(path);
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
    if (w->exit_code() != 0)
      throw std::runtime_error("a worker failed: " + orchestrator::describe_exit(*w) +
                               "; its finished episodes are kept: run again with --resume");
  finish_report(o, header, suite, tasks, arms, orchestrator::merge_worker_records(worker_logs, merged_path));
}

void add_eval_options(CLI::App* cmd, EvalOptions& o) {
  o.files.add_options(cmd);
  cmd->add_option("--policy", o.policy,
                  "policy participant: the scripted expert, the compact VLA, openpi: an openpi-protocol policy "
                  "server through ttvla-policy-bridge (--server), or external: start none and wait "
                  "(--join-timeout) for your own (docs/POLICY.md)")
      ->check(CLI::IsMember({"expert", "vla", "openpi", "external"}))->capture_default_str();
  cmd->add_option("--server", o.server, "--policy openpi: the policy server, ws://HOST:PORT");
  cmd->add_option("--mapping", o.mapping, "--policy openpi: the bridge's mapping file (default: openpi's LIBERO example)");
  cmd->add_option("--join-timeout", o.join_timeout_s,
                  "seconds to wait for participants this run does not start (--policy, --estimator or --services external)")
      ->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--weights", o.weights, "--policy vla: base weights")->capture_default_str();
  cmd->add_option("--temperature", o.temperature, "--policy vla: sampling temperature")->capture_default_str();
  cmd->add_flag("--greedy", o.greedy, "--policy vla: argmax actions instead of sampling");
  cmd->add_flag("--continual", o.continual,
                "--arms ttvla: keep the adapter (and the learner's optimiser) from one episode of a task to the next, "
                "in the order of the seeds; each task starts from the shipped policy (--workers gives each worker whole tasks)");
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
  cmd->add_option("--domain", o.domain, "DDS domain id (-1: $TTVLA_DOMAIN, else one per run)")->capture_default_str();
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
void run_eval_command(const EvalOptions& o, const CLI::App& command) {
  install_shutdown_handlers();
  // results.json's header before anything runs: an option it cannot record fails the command now,
  // not after the episodes.
  const nlohmann::json header = report_header(command);
  if (o.workers > 1)
    run_eval_workers(o, command, header);
  else
    run_eval(o, header);
}

void add_eval_command(CLI::App& app) {
  auto opts = std::make_shared<EvalOptions>();
  CLI::App* cmd = app.add_subcommand("eval", "run a suite through DDS and write DIR/results.json");
  add_eval_options(cmd, *opts);
  cmd->add_option("--out", opts->out, "output folder")->required();
  cmd->callback([opts, cmd] { run_eval_command(*opts, *cmd); });
}

void add_up_command(CLI::App& app) {
  auto opts = std::make_shared<EvalOptions>();
  // The mode that measurably adapts (docs/RESULTS.md, the unseen tasks): the deployment-time
  // learner against the shipped policy, with the oracle's progress. 24 paired seeds per task
  // leave the learner 16 episodes per task after its 8 warm-up episodes; two worker groups.
  opts->suite = "unseen";
  opts->trials = 24;
  opts->policy = "vla";
  opts->arms = "baseline,deploy";
  opts->estimator = "oracle";
  opts->workers = 2;
  opts->out = "out/up";
  CLI::App* cmd = app.add_subcommand(
      "up", "the main job: the services on this host, the shipped policy against the deployment-time learner "
            "(oracle progress) on the 15 unseen tasks, 24 paired seeds each");
  add_eval_options(cmd, *opts);
  cmd->add_option("--out", opts->out, "output folder")->capture_default_str();
  cmd->callback([opts, cmd] { run_eval_command(*opts, *cmd); });
}

}  // namespace ttvla::cli
