// ttvla_dds between separate processes (this test and a spawned `ttvla-dds-latency --echo`):
// a full camera frame crosses byte-exactly in both directions, a peer killed with SIGKILL is
// noticed within the 3 s participant lease and its /dev/shm leftovers can be removed, and the
// latency probe returns every frame intact; the discovery listing sees the echo's endpoints,
// also through a Discovery Server.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "ttvla/common/rng.h"
#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/latency.h"
#include "ttvla/dds/raw.h"
#include "ttvla/dds/shm.h"
#include "../support/domain.h"

extern char** environ;

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

std::string latency_tool() {
  for (const char* dir : {"/bin/", "/tools/"}) {
    const std::string path = std::string(TTVLA_BINARY_DIR) + dir + "ttvla-dds-latency";
    if (::access(path.c_str(), X_OK) == 0) return path;
  }
  return {};
}

// A child process; SIGKILLed and reaped on destruction if still running.
class Process {
 public:
  Process(const std::string& path, std::vector<std::string> args) {
    std::vector<char*> argv{const_cast<char*>(path.c_str())};
    for (auto& a : args_ = std::move(args)) argv.push_back(a.data());
    argv.push_back(nullptr);
    EXPECT_EQ(::posix_spawn(&pid_, path.c_str(), nullptr, nullptr, argv.data(), environ), 0) << path;
  }
  ~Process() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  pid_t pid() const { return pid_; }
  // Exit status once it exits within `timeout`; -1 otherwise.
  int wait(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    int status = 0;
    while (std::chrono::steady_clock::now() < deadline) {
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(10ms);
    }
    return -1;
  }
  void kill9() {
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }

 private:
  pid_t pid_ = -1;
  std::vector<std::string> args_;
};

class DdsProcesses : public ::testing::Test {
 protected:
  void SetUp() override {
    dds::clean_shared_memory();
    tool_ = latency_tool();
    ASSERT_FALSE(tool_.empty()) << "ttvla-dds-latency is not built under " << TTVLA_BINARY_DIR
                                << " (build the 'all' target before the system tests)";
    options_.domain_id = static_cast<uint32_t>(ttvla::testing::test_domain());
    options_.partition = std::string("sys-") + std::to_string(::getpid()) + "-" +
                         ::testing::UnitTest::GetInstance()->current_test_info()->name();
  }
  dds::ParticipantOptions participant_options() const {
    dds::ParticipantOptions p;
    p.name = "test-ping";
    p.domain_id = options_.domain_id;
    p.partition = options_.partition;
    return p;
  }
  static dds::EndpointOptions on(const char* topic) {
    dds::EndpointOptions e;
    e.topic = topic;
    return e;
  }
  std::vector<std::string> echo_args() const {
    auto args = dds::latency_echo_arguments(options_);
    args.insert(args.end(), {"--idle-timeout-ms", "15000"});
    return args;
  }

  std::string tool_;
  dds::LatencyOptions options_;
};

void fill(msg::Observation& o, uint32_t step) {
  Rng rng(1000 + step);
  o.episode_id(5);
  o.step(step);
  o.instruction("pick up the spoon and put it in the bowl");
  o.width(msg::MAX_IMAGE_WIDTH);
  o.height(msg::MAX_IMAGE_HEIGHT);
  o.pixels().resize(msg::MAX_PIXEL_BYTES);
  for (auto& byte : o.pixels()) byte = static_cast<uint8_t>(rng.next_u32());
  for (size_t i = 0; i < o.proprio().size(); ++i) o.proprio()[i] = 0.125f * static_cast<float>(i + step);
}

}  // namespace

TEST_F(DdsProcesses, ObservationCrossesProcessesByteExactly) {
  Process echo(tool_, echo_args());
  dds::Participant participant(participant_options());
  dds::Writer<msg::Observation> ping(participant, on(dds::kLatencyPingTopic));
  dds::Reader<msg::Observation> pong(participant, on(dds::kLatencyPongTopic));
  ASSERT_TRUE(ping.wait_for_matched(1, 15s));
  ASSERT_TRUE(pong.wait_for_matched(1, 15s));
  // The echo's reader may match our writer a moment after we see it: retry the first frame.
  msg::Observation& frame = ping.sample();
  msg::Observation back;
  for (uint32_t step = 0; step < 4; ++step) {
    fill(frame, step);
    bool got = false;
    for (int attempt = 0; attempt < 20 && !got; ++attempt) {
      ASSERT_TRUE(ping.write(frame));
      while (pong.take(back, 250ms))
        if (back.step() == step) {
          got = true;
          break;
        }
    }
    ASSERT_TRUE(got) << "no echo of step " << step;
    SCOPED_TRACE(step);
    EXPECT_EQ(back.episode_id(), frame.episode_id());
    EXPECT_STREQ(back.instruction().c_str(), frame.instruction().c_str());
    EXPECT_EQ(back.width(), frame.width());
    EXPECT_EQ(back.height(), frame.height());
    EXPECT_EQ(back.proprio(), frame.proprio());
    ASSERT_EQ(back.pixels().size(), frame.pixels().size());
    EXPECT_TRUE(back.pixels() == frame.pixels()) << "pixels differ after the round trip";
  }
  EXPECT_EQ(pong.reject_count(), 0u);
  frame.step(0xffffffffu);  // the echo's stop marker
  ASSERT_TRUE(ping.write(frame));
  EXPECT_EQ(echo.wait(10s), 0);
}

TEST_F(DdsProcesses, KilledPeerIsNoticedWithinTheLeaseAndItsShmIsCleaned) {
  Process echo(tool_, echo_args());
  const pid_t echo_pid = echo.pid();
  dds::Participant participant(participant_options());
  dds::Writer<msg::Observation> ping(participant, on(dds::kLatencyPingTopic));
  ASSERT_TRUE(ping.wait_for_matched(1, 15s));
  std::this_thread::sleep_for(2500ms);  // past the cleaner's 2 s grace for fresh files

  echo.kill9();
  const auto killed = std::chrono::steady_clock::now();
  while (ping.matched() > 0 && std::chrono::steady_clock::now() - killed < 10s) std::this_thread::sleep_for(20ms);
  const double noticed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  EXPECT_EQ(ping.matched(), 0u);
  EXPECT_LT(noticed_s, 5.0) << "lease 3 s (plus one check period)";

  // The dead echo's data-sharing pool (GUID prefix bytes 4-5 = its pid) is removed; ours stays.
  char pid_bytes[8];
  std::snprintf(pid_bytes, sizeof pid_bytes, "%02x.%02x", echo_pid & 0xff, (echo_pid >> 8) & 0xff);
  auto pools_of_echo = [&] {
    int n = 0;
    for (const auto& e : std::filesystem::directory_iterator("/dev/shm")) {
      const std::string name = e.path().filename().string();
      if (name.rfind("fast_datasharing_", 0) == 0 && name.find(pid_bytes) == 29) ++n;
    }
    return n;
  };
  // (Tests running in parallel clean at their start too, so the leftovers may already be gone.)
  RecordProperty("echo_pools_left_by_kill", pools_of_echo());
  dds::clean_shared_memory();
  EXPECT_EQ(pools_of_echo(), 0);
  EXPECT_EQ(ping.matched(), 0u);
  // Our own participant still works after the cleaning.
  dds::Reader<msg::Observation> self(participant, on(dds::kLatencyPingTopic));
  ASSERT_TRUE(ping.wait_for_matched(1, 5s));
}

// The latency probe of `ttvla bench sim` works across processes: every frame comes back intact.
// Its speed target is checked by the benchmark, not here (shared machines are noisy).
TEST_F(DdsProcesses, LatencyProbeReturnsEveryFrameIntact) {
  const std::string json_path = (std::filesystem::temp_directory_path() /
                                 ("ttvla_latency_" + std::to_string(::getpid()) + ".json")).string();
  Process bench(tool_, {"--samples", "300", "--warmup", "30", "--domain", std::to_string(*options_.domain_id),
                        "--partition", options_.partition, "--json", json_path, "--target-p50-us", "1000000000"});
  const int status = bench.wait(60s);
  std::ifstream in(json_path);
  std::stringstream json;
  json << in.rdbuf();
  std::filesystem::remove(json_path);
  ASSERT_FALSE(json.str().empty()) << "no JSON written (exit " << status << ")";
  EXPECT_NE(json.str().find("\"samples\": 300"), std::string::npos) << json.str();
  EXPECT_NE(json.str().find("\"lost\": 0,"), std::string::npos) << json.str();
  EXPECT_NE(json.str().find("\"mismatched\": 0,"), std::string::npos) << json.str();
  EXPECT_EQ(status, 0) << json.str();
}

// A peer that exited leaves its port behind, still mapped by us who sent to it. The cleaning must
// leave that port alone: the next participant with the exited one's id listens on it, and a port
// removed in between would cut us off from it (shm.h).
TEST_F(DdsProcesses, CleaningAfterAPeerExitedLeavesItsSuccessorReachable) {
  dds::Participant participant(participant_options());
  dds::Writer<msg::Observation> ping(participant, on(dds::kLatencyPingTopic));
  auto stop_marker = [&]() -> const msg::Observation& {
    msg::Observation& frame = ping.sample();
    fill(frame, 0);
    frame.step(0xffffffffu);  // the echo exits on it
    return frame;
  };
  {
    Process first(tool_, echo_args());
    ASSERT_TRUE(ping.wait_for_matched(1, 15s));
    ASSERT_TRUE(ping.write(stop_marker()));
    ASSERT_EQ(first.wait(10s), 0);
  }
  const auto left = std::chrono::steady_clock::now();
  while (ping.matched() > 0 && std::chrono::steady_clock::now() - left < 10s) std::this_thread::sleep_for(20ms);
  ASSERT_EQ(ping.matched(), 0u);
  std::this_thread::sleep_for(2500ms);  // past the cleaner's 2 s grace for fresh files
  dds::clean_shared_memory();
  Process second(tool_, echo_args());  // takes the first one's participant id, and so its ports
  EXPECT_TRUE(ping.wait_for_matched(1, 15s)) << "the successor of an exited peer never heard us";
  ASSERT_TRUE(ping.write(stop_marker()));
  EXPECT_EQ(second.wait(10s), 0);
}

// `ttvla topic list` through a Discovery Server: a plain client hears only of the endpoints its
// own endpoints match, and the listing has none; it must still show the echo's two.
TEST_F(DdsProcesses, EndpointsAreListedAlsoThroughADiscoveryServer) {
  const std::string server_tool = "/usr/bin/fast-discovery-server";
  ASSERT_EQ(::access(server_tool.c_str(), X_OK), 0) << server_tool << " is missing (Debian's fastdds-tools)";
  // In this test's own domain's block of DDS ports (7400 + 250 x domain), past those its few
  // participants take: no other test's participants use it.
  const std::string port = std::to_string(7400 + 250 * *options_.domain_id + 200);
  Process server(server_tool, {"-i", "0", "-l", "127.0.0.1", "-p", port});
  ::setenv("ROS_DISCOVERY_SERVER", ("127.0.0.1:" + port).c_str(), 1);  // the echo inherits it
  struct Unset {
    ~Unset() { ::unsetenv("ROS_DISCOVERY_SERVER"); }
  } unset;
  Process echo(tool_, echo_args());
  std::vector<dds::DiscoveredEndpoint> endpoints;
  for (int attempt = 0; attempt < 5 && endpoints.size() < 2; ++attempt)
    endpoints = dds::discover_endpoints(*options_.domain_id, 2s);
  std::vector<std::string> seen;
  for (const auto& e : endpoints) seen.push_back(e.topic + (e.is_writer ? " writer" : " reader"));
  EXPECT_NE(std::find(seen.begin(), seen.end(), std::string(dds::kLatencyPingTopic) + " reader"), seen.end())
      << ::testing::PrintToString(seen);
  EXPECT_NE(std::find(seen.begin(), seen.end(), std::string(dds::kLatencyPongTopic) + " writer"), seen.end())
      << ::testing::PrintToString(seen);
}
