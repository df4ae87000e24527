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
//
// --hosts (root): the loop across network-namespace hosts (deploy/netns-hosts.sh), one each for
// the sim, the inference service, the reward service, the learner and the evaluator
// (`--services external`), secured as docs/DEPLOY.md says (TTVLA_SECURITY_DIR, TTVLA_PEERS). The
// chaos then takes a host's link down for --down-min-s to --down-max-s instead of killing;
// the soak restarts a service that exits all the same (`restarts`, goal 0), and reports
// `link_downs` in place of `kills`. --open runs the same without DDS Security. --kills adds the
// SIGKILLs back: each fault, drawn, is a link down or a kill (the soak restarts what it killed:
// `restarts_after_kills`; `restarts` stays those it did not cause).
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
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
  bool hosts = false, open = false, kills_too = false;
  double down_min_s = 2, down_max_s = 5;
};

Clock::time_point after(Clock::time_point t, double seconds) {
  return t + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

// A process's resident memory, sampled once a second over its life.
struct RssTrace {
  std::string name;
  std::vector<long> kib;
};

std::string deploy_file(const std::string& leaf) {
  const char* dir = std::getenv("TTVLA_DEPLOY");
  return std::string(dir ? dir : TTVLA_SOURCE_DEPLOY_DIR) + "/" + leaf;
}

void run_or_throw(const std::string& command) {
  if (std::system((command + " >/dev/null 2>&1").c_str()) != 0) throw std::runtime_error("soak --hosts: `" + command + "` failed");
}

// The namespace hosts of --hosts and the services on them; gone with the object.
class NamespaceHosts {
 public:
  static constexpr int kSim = 1, kInference = 2, kReward = 3, kLearner = 4, kEval = 5, kCount = 5;

  explicit NamespaceHosts(const SoakOptions& o) : prefix_("soak" + std::to_string(::getpid() % 100000)), out_(o.out) {
    if (::geteuid() != 0) throw std::runtime_error("soak --hosts makes network namespaces: run it as root");
    script_ = deploy_file("netns-hosts.sh");
    down();  // whatever an earlier soak of this pid left
    run_or_throw(script_ + " up " + prefix_ + " " + std::to_string(kCount));
    up_ = true;
    std::string peers;
    for (int i = 1; i <= kCount; ++i) peers += (i > 1 ? "," : "") + address(i);
    // Every process below inherits these: one loop across its hosts, UDP only, secured unless
    // --open (the control: the same loop without DDS Security).
    if (o.open) {
      unsetenv("TTVLA_SECURITY_DIR");
      setenv("TTVLA_INSECURE", "1", 1);
    } else {
      const std::string security = o.out + "/security";
      if (!std::filesystem::exists(security + "/ca.pem")) run_or_throw(deploy_file("security/make-security.sh") + " " + security);
      setenv("TTVLA_SECURITY_DIR", std::filesystem::absolute(security).c_str(), 1);
      unsetenv("TTVLA_INSECURE");
    }
    setenv("TTVLA_PEERS", peers.c_str(), 1);
    setenv("TTVLA_PARTICIPANT_PROFILE", "ttvla_participant_udp", 1);
    unsetenv("ROS_DISCOVERY_SERVER");
    if (!std::getenv("TTVLA_DOMAIN")) setenv("TTVLA_DOMAIN", "7", 1);  // the hosts are the run's own
  }
  ~NamespaceHosts() {
    for (auto& [host, service] : services_) service.process.reset();  // SIGTERM and reap first
    if (up_) down();
  }

  static std::string address(int host) { return "10.66.0." + std::to_string(host); }
  std::string host_name(int host) const { return prefix_ + "-" + std::to_string(host); }

  // `program args` on `host`, its log OUT/logs/<name>.log.
  std::unique_ptr<ChildProcess> start(int host, const std::string& program, std::vector<std::string> args,
                                      const std::string& name) {
    std::filesystem::create_directories(out_ + "/logs");
    std::vector<std::string> argv = {"netns", "exec", host_name(host), program};
    argv.insert(argv.end(), args.begin(), args.end());
    return start_service("/usr/sbin/ip", argv, out_ + "/logs/" + name + ".log");
  }
  void start_service_on(int host, const std::string& name, std::vector<std::string> args) {
    services_[host] = {name, std::move(args), nullptr};
    restart(host);
  }
  // Restarts every service that exited; returns the pids that had exited.
  std::vector<pid_t> restart_exited() {
    std::vector<pid_t> exited;
    for (auto& [host, service] : services_)
      if (!service.process->running()) {
        std::fprintf(stderr, "soak: %s %s; restarting it\n", service.name.c_str(), service.process->exit_description().c_str());
        exited.push_back(service.process->pid());
        restart(host);
      }
    return exited;
  }
  void set_link(int host, bool up) { run_or_throw("ip -n " + host_name(host) + " link set eth0 " + (up ? "up" : "down")); }

 private:
  struct Service {
    std::string name;
    std::vector<std::string> args;
    std::unique_ptr<ChildProcess> process;
  };
  void down() { std::system((script_ + " down " + prefix_ + " " + std::to_string(kCount) + " >/dev/null 2>&1").c_str()); }
  void restart(int host) {
    Service& s = services_[host];
    s.process = start(host, executable_dir() + "/" + s.name, s.args, s.name);
  }

  std::string prefix_, out_, script_;
  bool up_ = false;
  std::map<int, Service> services_;
};

void run_soak(const SoakOptions& o) {
  if (o.episodes <= 0) throw std::invalid_argument("--episodes must be > 0");
  if (!(o.kill_min_s > 0 && o.kill_max_s >= o.kill_min_s))
    throw std::invalid_argument("--kill-min-s and --kill-max-s: need 0 < min <= max");
  if (o.open && !o.hosts) throw std::invalid_argument("--open goes with --hosts");
  if (o.kills_too && !o.hosts) throw std::invalid_argument("--kills goes with --hosts (without it the soak only kills)");
  if (o.hosts && !(o.down_min_s > 0 && o.down_max_s >= o.down_min_s))
    throw std::invalid_argument("--down-min-s and --down-max-s: need 0 < min <= max");
  std::filesystem::create_directories(o.out);
  std::vector<std::string> args = {"eval", "--policy", "vla", "--arms", "ttvla", "--suite", "training", "--trials",
                                   std::to_string(o.episodes), "--seed", std::to_string(o.seed), "--retries", "5",
                                   "--out", o.out};
  if (o.hosts) {
    args.insert(args.begin() + 1, {"--services", "external"});  // the soak runs them, on their hosts
  } else {
    args.insert(args.end(), {"--weights", o.weights, "--estimator", o.estimator, "--restarts", "100"});
  }
  if (o.resume) args.push_back("--resume");
  // --hosts: the eval's log sits with the services' (it starts none of its own there).
  const std::string eval_log = o.out + (o.hosts ? "/logs/eval.log" : "/eval.log");
  std::unique_ptr<NamespaceHosts> hosts;
  std::unique_ptr<ChildProcess> eval;
  if (o.hosts) {
    hosts = std::make_unique<NamespaceHosts>(o);
    hosts->start_service_on(NamespaceHosts::kSim, "ttvla-sim", {});
    hosts->start_service_on(NamespaceHosts::kInference, "ttvla-inference", {"--weights", o.weights});
    hosts->start_service_on(NamespaceHosts::kReward, "ttvla-reward", {"--estimator", o.estimator});
    hosts->start_service_on(NamespaceHosts::kLearner, "ttvla-learner", {});
    eval = hosts->start(NamespaceHosts::kEval, executable_dir() + "/ttvla", args, "eval");
    std::fprintf(stderr, "soak: %d episodes across %d namespace hosts, a host's link down%s every %g to %g s for %g to %g s; "
                 "the eval's log: %s\n", o.episodes, NamespaceHosts::kCount, o.kills_too ? " or a service killed" : "",
                 o.kill_min_s, o.kill_max_s, o.down_min_s, o.down_max_s, eval_log.c_str());
  } else {
    eval = start_service(executable_dir() + "/ttvla", args, eval_log);
    std::fprintf(stderr, "soak: %d episodes, a service killed every %g to %g s; the eval's log: %s\n", o.episodes,
                 o.kill_min_s, o.kill_max_s, eval_log.c_str());
  }

  Rng chaos(o.chaos_seed);
  const auto start = Clock::now();
  auto next_kill = after(start, chaos.uniform(o.kill_min_s, o.kill_max_s));
  auto next_sample = start;
  std::map<pid_t, RssTrace> rss;
  nlohmann::json kills = nlohmann::json::array(), link_downs = nlohmann::json::array();
  int down_host = 0;  // --hosts: the host whose link is down now (0: none)
  std::set<pid_t> killed;
  int restarts = 0, restarts_after_kills = 0;  // --hosts: of services the soak did not kill, and did
  Clock::time_point up_at;
  // The services are the eval's children, or (--hosts) this process's.
  const pid_t parent = o.hosts ? ::getpid() : eval->pid();
  while (eval->running() && !shutdown_requested()) {
    const auto now = Clock::now();
    if (hosts) {
      for (const pid_t pid : hosts->restart_exited()) ++(killed.count(pid) ? restarts_after_kills : restarts);
      if (down_host && now >= up_at) {
        hosts->set_link(down_host, true);
        down_host = 0;
      }
    }
    if (now >= next_sample) {
      for (const ServiceProcess& p : services_of(parent)) {
        RssTrace& t = rss[p.pid];
        t.name = p.name;
        t.kib.push_back(p.rss_kib);
      }
      next_sample += std::chrono::seconds(1);
    }
    if (now >= next_kill) {
      const double at_s = std::chrono::duration<double>(now - start).count();
      // --hosts --kills draws the kind of fault; without --kills the draws are those of before.
      const bool link_down = hosts && !down_host && !(o.kills_too && chaos.next_u32() % 2 == 1);
      if (link_down) {
        down_host = 1 + static_cast<int>(chaos.next_u32() % NamespaceHosts::kCount);
        const double down_s = chaos.uniform(o.down_min_s, o.down_max_s);
        hosts->set_link(down_host, false);
        up_at = after(now, down_s);
        link_downs.push_back({{"at_s", at_s}, {"host", hosts->host_name(down_host)}, {"down_s", down_s}});
        std::fprintf(stderr, "soak: %.0f s: %s's link down for %.1f s\n", at_s, hosts->host_name(down_host).c_str(), down_s);
      } else if (!hosts || o.kills_too) {
        const std::vector<ServiceProcess> services = services_of(parent);
        if (!services.empty()) {
          const ServiceProcess& victim = services[chaos.next_u32() % services.size()];
          if (::kill(victim.pid, SIGKILL) == 0) {
            killed.insert(victim.pid);
            kills.push_back({{"at_s", at_s}, {"service", victim.name}, {"pid", victim.pid}});
            std::fprintf(stderr, "soak: %.0f s: killed %s (pid %d)\n", at_s, victim.name.c_str(), victim.pid);
          }
        }
      }
      next_kill = after(now, chaos.uniform(o.kill_min_s, o.kill_max_s));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (eval->running()) eval->stop();
  if (down_host) hosts->set_link(down_host, true);
  hosts.reset();  // the services' and hosts' end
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
  if (!o.hosts || o.kills_too) j["kills"] = kills;
  if (o.hosts) j["link_downs"] = link_downs, j["restarts"] = restarts;
  if (o.kills_too) j["restarts_after_kills"] = restarts_after_kills;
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
  if (o.hosts) j["targets"]["restarts"] = 0;
  std::printf("%s\n", j.dump(2).c_str());
  if (!o.json_path.empty()) std::ofstream(o.json_path) << j.dump(2) << "\n";
}

}  // namespace

void add_soak_command(CLI::App& app) {
  auto o = std::make_shared<SoakOptions>();
  CLI::App* cmd = app.add_subcommand(
      "soak", "TT-VLA episodes while a chaos loop SIGKILLs a random service (or, --hosts, cuts a host's link) every 10-30 s");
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
  cmd->add_flag("--hosts", o->hosts,
                "the loop across network-namespace hosts, secured; the chaos takes a host's link down (root)");
  cmd->add_flag("--open", o->open, "--hosts without DDS Security (TTVLA_INSECURE=1): the control");
  cmd->add_flag("--kills", o->kills_too, "--hosts: each fault is, drawn, a link down or a service SIGKILLed");
  cmd->add_option("--down-min-s", o->down_min_s, "--hosts: shortest link down")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--down-max-s", o->down_max_s, "--hosts: longest link down")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->callback([o] {
    install_shutdown_handlers();
    run_soak(*o);
  });
}

}  // namespace ttvla::cli
