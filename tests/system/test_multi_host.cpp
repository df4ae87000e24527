// Several hosts on one machine (network namespaces, tests/system/netns/hosts.sh): a Discovery
// Server, the sim, the inference service, the reward service, the learner and the evaluator each
// on a host of its own, UDP only, joined by a bridge that forwards no multicast, so the services
// can only find each other through the server (ROS_DISCOVERY_SERVER), as on routed networks.
// A TT-VLA episode completes across them. Needs root (namespaces); skipped otherwise.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "../support/service.h"

using namespace std::chrono_literals;

namespace {

const std::string kBin = std::string(TTVLA_BINARY_DIR) + "/bin/";
const std::string kHosts = std::string(TTVLA_SOURCE_DIR) + "/tests/system/netns/hosts.sh";
constexpr int kHostCount = 6;  // 1 discovery server, 2 sim, 3 inference, 4 reward, 5 learner, 6 eval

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
    unsetenv("TTVLA_PARTITION");
  }
  void TearDown() override {
    processes_.clear();  // SIGTERM and reap, before their hosts go
    if (up_) down();
    unsetenv("ROS_DISCOVERY_SERVER");
    unsetenv("TTVLA_PARTICIPANT_PROFILE");
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }
  void down() { run(kHosts + " down " + prefix_ + " " + std::to_string(kHostCount)); }

  // Starts `program args` on host `host` (1-based), output to DIR/<log>.log.
  ttvla::testing::Service& start(int host, const std::string& program, std::vector<std::string> args, const std::string& log) {
    std::vector<std::string> argv = {"netns", "exec", prefix_ + "-" + std::to_string(host), program};
    argv.insert(argv.end(), args.begin(), args.end());
    processes_.push_back(ttvla::testing::Service::program("/usr/sbin/ip", argv, (dir_ / (log + ".log")).string()));
    return *processes_.back();
  }
  std::string log_of(const std::string& log) const {
    std::ifstream in(dir_ / (log + ".log"));
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  std::string prefix_;
  std::filesystem::path dir_;
  bool up_ = false;
  std::vector<std::unique_ptr<ttvla::testing::Service>> processes_;
};

TEST_F(MultiHost, TtvlaEpisodeCompletesWithEveryServiceOnItsOwnHost) {
  start(1, "/usr/bin/fast-discovery-server", {"-i", "0", "-l", "10.66.0.1", "-p", "11811"}, "discovery");
  start(2, kBin + "ttvla-sim", {}, "sim");
  start(3, kBin + "ttvla-inference", {}, "inference");
  start(4, kBin + "ttvla-reward", {}, "reward");
  start(5, kBin + "ttvla-learner", {}, "learner");
  const std::string out = (dir_ / "eval").string();
  auto& eval = start(6, kBin + "ttvla",
                     {"eval", "--services", "external", "--policy", "vla", "--arms", "ttvla", "--suite", "training",
                      "--trials", "1", "--horizon", "16", "--seed", "0", "--out", out},
                     "eval");
  const int code = eval.wait_exit(180s);
  const std::string logs = "eval:\n" + log_of("eval") + "\nsim:\n" + log_of("sim") + "\ninference:\n" + log_of("inference") +
                           "\nlearner:\n" + log_of("learner") + "\ndiscovery:\n" + log_of("discovery");
  ASSERT_EQ(code, 0) << logs;

  std::ifstream records(out + "/episodes.jsonl");
  std::string line;
  ASSERT_TRUE(std::getline(records, line)) << logs;
  const nlohmann::json episode = nlohmann::json::parse(line);
  EXPECT_TRUE(episode["finished"].get<bool>()) << line;
  EXPECT_EQ(episode["arm"], "ttvla");
  // A progress value for every step the episode ran, from the reward host.
  const auto& progress = episode["progress"];
  ASSERT_GE(progress.size(), 2u) << line;
  for (const auto& p : progress) EXPECT_GE(p.get<double>(), 0.0) << line;
  // The learner on its host updated the adapter from the other hosts' observations, actions and
  // progress (its per-episode summary of the warm-up episode).
  EXPECT_NE(log_of("learner").find("updates"), std::string::npos) << logs;
}

// The same hosts without a Discovery Server: nothing crosses, so the bridge really carries no
// multicast and the test above found its peers through the server alone.
TEST_F(MultiHost, WithoutTheDiscoveryServerTheServicesNeverMeet) {
  unsetenv("ROS_DISCOVERY_SERVER");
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
