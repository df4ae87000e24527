// ttvla-policy-bridge against a stand-in openpi policy server (tests/policy_server/openpi_server.py,
// openpi's wire format): episodes run through it; a server that dies, answers garbage or answers
// too slowly ends the episode with a reason in its status, and the bridge goes on serving.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <thread>
#include <nlohmann/json.hpp>

#include "ttvla/dds/endpoint.h"
#include "../support/service.h"

using namespace std::chrono_literals;

namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class PolicyBridge : public ::testing::Test {
 protected:
  void SetUp() override {
    ttvla::testing::isolate_dds("policy-bridge");
    dir_ = std::filesystem::temp_directory_path() /
           ("ttvla_bridge_" + std::to_string(getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  // Starts the stand-in server; its ws:// address.
  std::string start_server(std::vector<std::string> args) {
    args.insert(args.begin(), {std::string(TTVLA_SOURCE_DIR) + "/tests/policy_server/openpi_server.py", "--port", "0"});
    server_ = ttvla::testing::Service::program("/usr/bin/python3", args, (dir_ / "server.log").string());
    EXPECT_TRUE(server_->wait_for_log("listening on ", 20s)) << server_->log();
    std::smatch m;
    const std::string log = server_->log();
    if (!std::regex_search(log, m, std::regex("listening on ([0-9]+)"))) return "ws://127.0.0.1:1";
    return "ws://127.0.0.1:" + m[1].str();
  }

  // Runs `ttvla eval --suite training EPISODES ARGS --out DIR/eval`; its exit code.
  int eval(const std::string& args, const std::string& episodes = "--trials 2 --horizon 12") {
    return std::system((std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --suite training " + episodes + " " + args +
                        " --out " + out() + " > " + (dir_ / "eval.log").string() + " 2>&1")
                           .c_str());
  }
  std::string out() const { return (dir_ / "eval").string(); }
  std::vector<nlohmann::json> records() const {
    std::vector<nlohmann::json> r;
    std::ifstream in(out() + "/episodes.jsonl");
    for (std::string line; std::getline(in, line);) r.push_back(nlohmann::json::parse(line));
    return r;
  }
  std::string logs() const { return read_file((dir_ / "eval.log").string()) + read_file(out() + "/logs/ttvla-policy-bridge.log"); }

  std::filesystem::path dir_;
  std::unique_ptr<ttvla::testing::Service> server_;
};

}  // namespace

TEST_F(PolicyBridge, AnOpenpiServerActsInTheCellThroughTheBridge) {
  const std::string uri = start_server({"--action-horizon", "10"});
  ASSERT_EQ(eval("--policy openpi --server " + uri), 0) << logs();
  const auto r = records();
  ASSERT_EQ(r.size(), 2u) << logs();
  for (const auto& e : r) {
    EXPECT_TRUE(e["finished"].get<bool>()) << e;
    EXPECT_EQ(e["policy"], "openpi") << e;
  }
  // Replanning every 5 steps: steps 0, 5 and 10 of each episode ask the server (after the
  // warm-up call, which is not counted).
  EXPECT_NE(logs().find("24 actions (0 failures), 6 server calls"), std::string::npos) << logs();
}

TEST_F(PolicyBridge, ADeadServerEndsTheEpisodeWithAReasonAndTheBridgeServesOn) {
  // Three good answers (the warm-up, steps 0 and 5), then the server process exits.
  const std::string uri = start_server({"--mode", "die-after", "--after", "3"});
  ASSERT_EQ(eval("--policy openpi --server " + uri), 0) << logs();
  const auto r = records();
  ASSERT_EQ(r.size(), 2u) << logs();
  for (const auto& e : r) {
    EXPECT_FALSE(e["finished"].get<bool>()) << e;
    EXPECT_NE(e["reason"].get<std::string>().find("policy: policy server " + uri + ": connection lost"), std::string::npos)
        << e;
  }
  // The bridge answered both episodes (the second with the failure at once) and shut down when told.
  EXPECT_NE(logs().find("(2 failures)"), std::string::npos) << logs();
}

TEST_F(PolicyBridge, AGarbageReplyEndsThatEpisodeAndTheNextRunsOnAFreshConnection) {
  const std::string uri = start_server({"--mode", "garbage", "--after", "3"});
  ASSERT_EQ(eval("--policy openpi --server " + uri), 0) << logs();
  const auto r = records();
  ASSERT_EQ(r.size(), 2u) << logs();
  EXPECT_FALSE(r[0]["finished"].get<bool>()) << r[0];
  EXPECT_NE(r[0]["reason"].get<std::string>().find("answered a malformed reply: the reply is not msgpack"), std::string::npos)
      << r[0];
  EXPECT_TRUE(r[1]["finished"].get<bool>()) << r[1];
}

TEST_F(PolicyBridge, ASlowServerEndsTheEpisodeAfterTheCallTimeout) {
  // The bridge run by hand as an external policy, with a short call timeout.
  const std::string uri = start_server({"--mode", "slow", "--after", "3", "--slow-s", "3"});
  ttvla::testing::Service bridge("ttvla-policy-bridge", {"--server", uri, "--timeout-ms", "500"},
                                 (dir_ / "bridge.log").string());
  ASSERT_TRUE(bridge.wait_for_log("ready on domain", 20s)) << bridge.log();
  ASSERT_EQ(eval("--policy external --join-timeout 30"), 0) << logs() << bridge.log();
  const auto r = records();
  ASSERT_EQ(r.size(), 2u) << logs();
  EXPECT_FALSE(r[0]["finished"].get<bool>()) << r[0];
  EXPECT_NE(r[0]["reason"].get<std::string>().find("no reply within 500 ms"), std::string::npos) << r[0];
  EXPECT_EQ(bridge.wait_exit(0ms), -1) << "the bridge still runs";
}

// In a learning arm the bridge forwards the progress and rewards (the ttvla/* request fields) and
// puts the server's reported adapter version into each Action: a server-side learner adapts.
TEST_F(PolicyBridge, ForwardedRewardsLetAServerSideLearnerReportItsAdapterVersion) {
  const std::string uri = start_server({});
  ttvla::dds::Participant participant({.name = "test-actions"});
  ttvla::dds::Reader<ttvla::msg::Action> actions(participant);
  std::atomic<bool> stop{false};
  std::atomic<uint32_t> newest_version{0};
  std::thread listener([&] {
    ttvla::msg::Action a;
    while (!stop)
      if (actions.take(a, 100ms)) newest_version = std::max(newest_version.load(), a.adapter_version());
  });
  const int rc = eval("--policy openpi --server " + uri + " --arms ttvla --estimator oracle", "--trials 1 --horizon 30");
  stop = true;
  listener.join();
  ASSERT_EQ(rc, 0) << logs();
  const auto r = records();
  ASSERT_EQ(r.size(), 1u) << logs();
  EXPECT_TRUE(r[0]["finished"].get<bool>()) << r[0];
  EXPECT_EQ(r[0]["progress"].size(), 31u) << "the reward service scored every observation: " << r[0];
  EXPECT_FALSE(r[0].contains("updates")) << "no ttvla-learner in this arm: " << r[0];
  // About one reward per step reaches the server; it reports one update per 8.
  EXPECT_GE(newest_version.load(), 2u) << logs();
  EXPECT_NE(logs().find("forwarding progress"), std::string::npos) << logs();
}
