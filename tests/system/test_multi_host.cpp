// Several hosts on one machine (network namespaces, deploy/netns-hosts.sh): a Discovery
// Server, the sim, the inference service, the reward service, the learner and the evaluator each
// on a host of its own, UDP only, joined by a bridge that forwards no multicast, so the services
// can only find each other through the server (ROS_DISCOVERY_SERVER), as on routed networks.
// A TT-VLA episode completes across them, open (TTVLA_INSECURE=1), and an unsecured host reaches
// the policy; secured (TTVLA_SECURITY_DIR, discovery by TTVLA_PEERS), it reaches nothing. Needs root (namespaces); skipped otherwise.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "../support/service.h"

using namespace std::chrono_literals;

namespace {

const std::string kBin = std::string(TTVLA_BINARY_DIR) + "/bin/";
const std::string kHosts = std::string(TTVLA_SOURCE_DIR) + "/deploy/netns-hosts.sh";
const std::string kGolden = std::string(TTVLA_SOURCE_DIR) + "/tests/data/golden/loop.mcap";
// 1 discovery server, 2 sim, 3 inference, 4 reward, 5 learner, 6 eval, 7 a host without security
constexpr int kHostCount = 7;
const std::string kServiceHosts = "10.66.0.2,10.66.0.3,10.66.0.4,10.66.0.5,10.66.0.6";

int run(const std::string& command) { return std::system((command + " >/dev/null 2>&1").c_str()); }

class MultiHost : public ::testing::Test {
 protected:
  void SetUp() override {
    if (geteuid() != 0) GTEST_SKIP() << "network namespaces need root";
    if (run("ip netns list") != 0) GTEST_SKIP() << "no `ip netns` here";
    prefix_ = "t" + std::to_string(getpid() % 100000);
    dir_ = std::filesystem::temp_directory_path() / ("ttvla_multihost_" + std::to_string(getpid()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    down();  // whatever an earlier run with this pid left
    ASSERT_EQ(run(kHosts + " up " + prefix_ + " " + std::to_string(kHostCount)), 0) << "could not make the hosts";
    up_ = true;
    setenv("TTVLA_DOMAIN", std::to_string(ttvla::testing::test_domain()).c_str(), 1);
    setenv("TTVLA_PARTICIPANT_PROFILE", "ttvla_participant_udp", 1);
    setenv("ROS_DISCOVERY_SERVER", "10.66.0.1:11811", 1);
    setenv("TTVLA_INSECURE", "1", 1);  // the secured test unsets it for its services
    unsetenv("TTVLA_PARTITION");
  }
  void TearDown() override {
    processes_.clear();  // SIGTERM and reap, before their hosts go
    if (up_) down();
    for (const char* name : {"ROS_DISCOVERY_SERVER", "TTVLA_PARTICIPANT_PROFILE", "TTVLA_INSECURE", "TTVLA_NETWORK",
                             "TTVLA_PEERS", "TTVLA_SECURITY_DIR"})
      unsetenv(name);
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }
  void down() { run(kHosts + " down " + prefix_ + " " + std::to_string(kHostCount)); }

  // Starts `program args` on host `host` (1-based), output to DIR/<log>.log; `env` (NAME=VALUE,
  // or -u NAME to unset) for this process only.
  ttvla::testing::Service& start(int host, const std::string& program, std::vector<std::string> args, const std::string& log,
                                 std::vector<std::string> env = {}) {
    std::vector<std::string> argv = {"netns", "exec", prefix_ + "-" + std::to_string(host), "/usr/bin/env"};
    argv.insert(argv.end(), env.begin(), env.end());
    argv.push_back(program);
    argv.insert(argv.end(), args.begin(), args.end());
    processes_.push_back(ttvla::testing::Service::program("/usr/sbin/ip", argv, (dir_ / (log + ".log")).string()));
    return *processes_.back();
  }
  std::string log_of(const std::string& log) const {
    std::ifstream in(dir_ / (log + ".log"));
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  // The sim, inference, reward and learner services on hosts 2..5; the inference service.
  ttvla::testing::Service& start_services() {
    start(2, kBin + "ttvla-sim", {}, "sim");
    auto& inference = start(3, kBin + "ttvla-inference", {}, "inference");
    start(4, kBin + "ttvla-reward", {}, "reward");
    start(5, kBin + "ttvla-learner", {}, "learner");
    return inference;
  }
  // One TT-VLA episode of 16 steps (seed 0, after the warm-up) from the evaluator on host 6: its
  // record, or null after a failure that shows every log.
  nlohmann::json run_episode() {
    const std::string out = (dir_ / "eval").string();
    auto& eval = start(6, kBin + "ttvla",
                       {"eval", "--services", "external", "--policy", "vla", "--arms", "ttvla", "--suite", "training",
                        "--trials", "1", "--horizon", "16", "--seed", "0", "--out", out},
                       "eval");
    const int code = eval.wait_exit(180s);
    std::string logs;
    for (const char* name : {"eval", "sim", "inference", "learner", "discovery"}) logs += std::string(name) + ":\n" + log_of(name) + "\n";
    std::ifstream records(out + "/episodes.jsonl");
    std::string line;
    if (code != 0 || !std::getline(records, line)) {
      ADD_FAILURE() << "the eval exited with " << code << " and no record:\n" << logs;
      return nullptr;
    }
    return nlohmann::json::parse(line);
  }

  // What an unsecured host (7) gets to the services: a replay of a recorded loop's adapters,
  // and actions (log "host7-replay"), waiting up to 10 s for a reader of each.
  void replay_from_unsecured_host() {
    ASSERT_EQ(start(7, kBin + "ttvla", {"replay", kGolden, "--topics", "lora_delta,action", "--fast",
                                        "--wait-for-readers", "1"},
                    "host7-replay", {"-u", "TTVLA_SECURITY_DIR", "TTVLA_INSECURE=1"})
                  .wait_exit(60s),
              0)
        << log_of("host7-replay");
  }

  std::string prefix_;
  std::filesystem::path dir_;
  bool up_ = false;
  std::vector<std::unique_ptr<ttvla::testing::Service>> processes_;
};

TEST_F(MultiHost, TtvlaEpisodeCompletesWithEveryServiceOnItsOwnHost) {
  start(1, "/usr/bin/fast-discovery-server", {"-i", "0", "-l", "10.66.0.1", "-p", "11811"}, "discovery");
  auto& inference = start_services();
  const nlohmann::json episode = run_episode();
  ASSERT_FALSE(episode.is_null());
  const std::string line = episode.dump();
  EXPECT_TRUE(episode["finished"].get<bool>()) << line;
  EXPECT_EQ(episode["arm"], "ttvla");
  // A progress value for every step the episode ran, from the reward host.
  const auto& progress = episode["progress"];
  ASSERT_GE(progress.size(), 2u) << line;
  for (const auto& p : progress) EXPECT_GE(p.get<double>(), 0.0) << line;
  // The learner on its host updated the adapter from the other hosts' observations, actions and
  // progress (its per-episode summary of the warm-up episode).
  EXPECT_NE(log_of("learner").find("updates"), std::string::npos) << log_of("learner");
  // Open across hosts only because it was told so, and every service says so.
  for (const char* service : {"sim", "inference", "reward", "learner", "eval"})
    EXPECT_NE(log_of(service).find("WITHOUT DDS Security"), std::string::npos) << service << ": " << log_of(service);

  // The control of the secured test below: without security a host with no part in the loop
  // reaches the policy (the replayed adapters are of other episodes, so it rejects them).
  replay_from_unsecured_host();
  EXPECT_EQ(log_of("host7-replay").find("0 of 1 readers"), std::string::npos) << log_of("host7-replay");
  inference.stop();
  EXPECT_NE(log_of("inference").find("adapter: rejected a sample (other_episode)"), std::string::npos)
      << log_of("inference");
}

// DDS Security across hosts, discovery by TTVLA_PEERS (unicast to the listed hosts; no server):
// the episode runs, and the unsecured host 7 gets no reader for its adapters or actions: the
// policy rejects nothing because nothing of it arrives.
TEST_F(MultiHost, SecuredServicesGiveAnUnsecuredHostNothing) {
  const std::string security = (dir_ / "security").string();
  ASSERT_EQ(run(std::string(TTVLA_SOURCE_DIR) + "/deploy/security/make-security.sh " + security), 0);
  unsetenv("ROS_DISCOVERY_SERVER");
  unsetenv("TTVLA_INSECURE");
  setenv("TTVLA_PEERS", kServiceHosts.c_str(), 1);
  setenv("TTVLA_SECURITY_DIR", security.c_str(), 1);
  auto& inference = start_services();
  const nlohmann::json episode = run_episode();
  ASSERT_FALSE(episode.is_null());
  EXPECT_TRUE(episode["finished"].get<bool>()) << episode.dump();
  EXPECT_EQ(log_of("inference").find("WITHOUT DDS Security"), std::string::npos) << log_of("inference");

  replay_from_unsecured_host();
  for (const char* topic : {"ttvla/lora_delta has 0 of 1 readers", "ttvla/action has 0 of 1 readers"})
    EXPECT_NE(log_of("host7-replay").find(topic), std::string::npos) << topic << ": " << log_of("host7-replay");
  inference.stop();
  const std::string summary = log_of("inference");
  EXPECT_NE(summary.find("rejected: none (+0 at the transport); adapter waits"), std::string::npos) << summary;
}

// The same hosts without a Discovery Server: nothing crosses, so the bridge really carries no
// multicast and the test above found its peers through the server alone.
TEST_F(MultiHost, WithoutTheDiscoveryServerTheServicesNeverMeet) {
  unsetenv("ROS_DISCOVERY_SERVER");
  setenv("TTVLA_NETWORK", "hosts", 1);  // every interface, multicast discovery: what the bridge stops
  start(2, kBin + "ttvla-sim", {}, "sim");
  auto& eval = start(6, kBin + "ttvla",
                     {"eval", "--services", "external", "--policy", "expert", "--suite", "training", "--trials", "1",
                      "--horizon", "4", "--out", (dir_ / "eval").string()},
                     "eval");
  // The evaluator gives up after its join timeout (120 s for external services); 8 s of no
  // discovery (the test above meets within ~2 s) is the evidence, then the test stops it.
  EXPECT_EQ(eval.wait_exit(8s), -1) << log_of("eval");
  EXPECT_EQ(log_of("eval").find("episodes"), std::string::npos) << log_of("eval");
}

}  // namespace
