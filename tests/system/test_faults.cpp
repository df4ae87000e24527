// Faults during a run: `ttvla eval` restarts a local service that died and runs the episode it
// disrupted again; the inference service keeps its last adapter when the learner dies, and says
// so; with services that others run, a sim restarted mid-episode makes the eval run the episode
// again; no finished episode is lost.
#include <gtest/gtest.h>

#include <signal.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <regex>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "../support/service.h"

using namespace std::chrono_literals;

namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The child of `parent` whose command line contains `name`, or -1.
pid_t child_named(pid_t parent, const std::string& name) {
  std::istringstream children(read_file("/proc/" + std::to_string(parent) + "/task/" + std::to_string(parent) + "/children"));
  for (pid_t child; children >> child;)
    if (read_file("/proc/" + std::to_string(child) + "/cmdline").find(name) != std::string::npos) return child;
  return -1;
}

size_t count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

class Faults : public ::testing::Test {
 protected:
  void SetUp() override {
    ttvla::testing::isolate_dds("faults");
    // Fast DDS's own warnings in the services' logs (kept when a test fails): a stall after a
    // kill then shows what the transports did (docs/RELIABILITY.md, "Open faults").
    setenv("TTVLA_FASTDDS_WARNINGS", "1", 1);
    dir_ = std::filesystem::temp_directory_path() /
           ("ttvla_faults_" + std::to_string(getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  // Runs a two-episode TT-VLA eval and SIGKILLs its `victim` service once the first recorded
  // episode is under way; returns the eval's exit code.
  int run_and_kill(const std::string& victim) {
    eval_ = std::make_unique<ttvla::testing::Service>(
        "ttvla", std::vector<std::string>{"eval", "--policy", "vla", "--arms", "ttvla", "--suite", "training", "--trials",
                                          "2", "--horizon", "40", "--out", out()},
        (dir_ / "eval.log").string());
    // The inference service logs each episode it starts.
    wait_into_first_recorded_episode([&] { return read_file(out() + "/logs/ttvla-inference.log"); }, ", lockstep");
    const pid_t pid = child_named(eval_->pid(), victim);
    EXPECT_GT(pid, 0) << victim << " is not a child of the eval";
    if (pid > 0) kill(pid, SIGKILL);
    return eval_->wait_exit(120s);
  }
  std::string out() const { return (dir_ / "eval").string(); }

  // Returns a few steps into the eval's first recorded episode: the eval says how many warm-up
  // episodes it took, and `service_log` holds `episode_line` once per episode its service began,
  // so the next one after those is the first recorded one. Within 90 s.
  void wait_into_first_recorded_episode(const std::function<std::string()>& service_log, const std::string& episode_line) {
    const auto deadline = std::chrono::steady_clock::now() + 90s;
    const std::regex warmed_up("warm-up episode ([0-9]+) of [0-9]+: the whole loop answered");
    std::smatch m;
    std::string log;
    while (!std::regex_search(log = eval_->log(), m, warmed_up) && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(20ms);
    ASSERT_FALSE(m.empty()) << "no warm-up passed within 90 s: " << log;
    const size_t warmups = std::stoul(m[1].str());
    while (count(service_log(), episode_line) < warmups + 1 && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(20ms);
    std::this_thread::sleep_for(300ms);
  }

  // Every episode on record finished, one per seed, none twice.
  void expect_every_episode_finished(size_t episodes) {
    std::ifstream records(out() + "/episodes.jsonl");
    std::set<uint64_t> seeds;
    size_t n = 0;
    for (std::string line; std::getline(records, line); ++n) {
      const nlohmann::json r = nlohmann::json::parse(line);
      EXPECT_TRUE(r["finished"].get<bool>()) << line;
      seeds.insert(r["seed"].get<uint64_t>());
    }
    EXPECT_EQ(n, episodes);
    EXPECT_EQ(seeds.size(), episodes);
  }

  std::filesystem::path dir_;
  std::unique_ptr<ttvla::testing::Service> eval_;
};

TEST_F(Faults, KilledInferenceIsRestartedAndItsEpisodeRunsAgain) {
  ASSERT_EQ(run_and_kill("ttvla-inference"), 0) << eval_->log();
  const std::string log = eval_->log();
  EXPECT_NE(log.find("ttvla-inference killed by signal"), std::string::npos) << log;
  EXPECT_NE(log.find("restarting it (1 of 3 restarts)"), std::string::npos) << log;
  EXPECT_NE(log.find("ttvla-inference died during the episode; running it again (retry 1 of 2)"), std::string::npos) << log;
  expect_every_episode_finished(2);
  EXPECT_EQ(count(read_file(out() + "/logs/ttvla-inference.log"), "ready on domain"), 2u) << "started, then restarted";
}

TEST_F(Faults, KilledLearnerLeavesTheInferenceActingWithItsLastAdapter) {
  ASSERT_EQ(run_and_kill("ttvla-learner"), 0) << eval_->log();
  const std::string inference = read_file(out() + "/logs/ttvla-inference.log");
  // The dead learner leaves when its lease ends, before or after the restarted one joins.
  EXPECT_NE(inference.find("a learner left the graph ("), std::string::npos) << inference;
  EXPECT_NE(inference.find("keeping adapter version"), std::string::npos) << inference;
  EXPECT_NE(inference.find("a learner joined"), std::string::npos) << "the restarted learner rejoins: " << inference;
  const std::string log = eval_->log();
  EXPECT_NE(log.find("ttvla-learner died during the episode; running it again"), std::string::npos) << log;
  expect_every_episode_finished(2);
  EXPECT_EQ(count(read_file(out() + "/logs/ttvla-learner.log"), "ready on domain"), 2u);
}

// --services external: the test, not the eval, runs the services, and restarts the sim it
// killed. The restarted sim takes the episode's command again and would run it from step 0 to a
// clean-looking finish, with the adapter already trained on the first part; the eval sees a
// participant join during the episode and runs it again instead.
TEST_F(Faults, ASimRestartedByOthersMidEpisodeMakesTheEvalRunItAgain) {
  using ttvla::testing::Service;
  const std::string logs = (dir_ / "logs").string();
  std::filesystem::create_directories(logs);
  auto sim = std::make_unique<Service>("ttvla-sim", std::vector<std::string>{}, logs + "/sim.log");
  Service inference("ttvla-inference", {}, logs + "/inference.log");
  Service reward("ttvla-reward", {"--estimator", "oracle"}, logs + "/reward.log");
  Service learner("ttvla-learner", {}, logs + "/learner.log");
  eval_ = std::make_unique<Service>(
      "ttvla", std::vector<std::string>{"eval", "--services", "external", "--policy", "vla", "--arms", "ttvla", "--suite",
                                        "training", "--trials", "2", "--horizon", "40", "--out", out()},
      (dir_ / "eval.log").string());
  wait_into_first_recorded_episode([&] { return sim->log(); }, ": task training seed");
  ASSERT_FALSE(HasFatalFailure());
  ASSERT_EQ(kill(sim->pid(), SIGKILL), 0);
  sim->wait_exit(5s);
  sim = std::make_unique<Service>("ttvla-sim", std::vector<std::string>{}, logs + "/sim-restarted.log");
  ASSERT_EQ(eval_->wait_exit(120s), 0) << eval_->log();
  const std::string log = eval_->log();
  EXPECT_NE(log.find("joined the loop (a service restarted?) during the episode; running it again (retry 1 of"),
            std::string::npos)
      << log;
  expect_every_episode_finished(2);
}

}  // namespace
