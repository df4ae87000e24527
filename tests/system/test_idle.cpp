// Idle services cost nothing measurable: the four services of a TT-VLA arm, started, ready and
// matched with no episode, each use under 1% of a core (their own CPU time from /proc, so the
// figure hardly depends on how busy the machine is). Blocked in their waiters they measured
// about 0.1% each, DDS's own heartbeats and announcements; the learner's former loop, which took
// from its readers with 1 ms timeouts, measured 1.6% (docs/ARCHITECTURE.md, "Waiting").
#include <gtest/gtest.h>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "../support/service.h"

using namespace std::chrono_literals;

namespace {

// Time a process's threads have run, in seconds: the sum of each thread's schedstat (ns on a
// CPU), finer than /proc/PID/stat's 10 ms ticks.
double cpu_seconds(pid_t pid) {
  const std::filesystem::path tasks = "/proc/" + std::to_string(pid) + "/task";
  unsigned long long ns = 0;
  std::error_code ec;
  for (const auto& task : std::filesystem::directory_iterator(tasks, ec)) {
    std::ifstream in(task.path() / "schedstat");
    unsigned long long on_cpu_ns = 0;
    if (in >> on_cpu_ns) ns += on_cpu_ns;
  }
  return static_cast<double>(ns) * 1e-9;
}

TEST(Idle, ReadyServicesWithNoEpisodeUseUnderOnePercentOfACoreEach) {
  ttvla::testing::isolate_dds("idle");
  const std::string dir = ::testing::TempDir();
  ttvla::testing::Service sim("ttvla-sim", {}, dir + "/idle-sim.log");
  ttvla::testing::Service inference("ttvla-inference", {}, dir + "/idle-inference.log");
  ttvla::testing::Service reward("ttvla-reward", {"--estimator", "oracle"}, dir + "/idle-reward.log");
  ttvla::testing::Service learner("ttvla-learner", {}, dir + "/idle-learner.log");
  // The learner says ready once the whole loop is on its graph.
  for (auto* s : {&sim, &inference, &reward, &learner}) ASSERT_TRUE(s->wait_for_log("ready", 90s)) << s->log();
  ASSERT_EQ(learner.log().find("not matched after"), std::string::npos) << learner.log();
  std::this_thread::sleep_for(1s);  // past the start-up's last discovery traffic

  const std::pair<const char*, ttvla::testing::Service*> services[] = {
      {"ttvla-sim", &sim}, {"ttvla-inference", &inference}, {"ttvla-reward", &reward}, {"ttvla-learner", &learner}};
  double before[4];
  for (int i = 0; i < 4; ++i) before[i] = cpu_seconds(services[i].second->pid());
  const auto start = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(5s);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (int i = 0; i < 4; ++i) {
    const double share = (cpu_seconds(services[i].second->pid()) - before[i]) / wall_s;
    std::printf("%-16s %.2f%% of a core while idle\n", services[i].first, 100 * share);
    EXPECT_LT(share, 0.01) << services[i].first << " used " << 100 * share << "% of a core with no episode";
  }
}

}  // namespace
