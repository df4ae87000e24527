// `ttvla eval` and `ttvla collect` end to end. eval starts ttvla-sim and ttvla-expert as child processes, runs
// a suite through DDS and writes results.json in the documented shape.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>
#include <nlohmann/json.hpp>

#include "ttvla/dds/endpoint.h"
#include "ttvla/sim/dataset.h"
#include "../support/scratch.h"
#include "../support/service.h"

TEST(Eval, ExpertRunsASuiteThroughDdsAndWritesResults) {
  const std::string out = ::testing::TempDir() + "ttvla-eval-" + std::to_string(getpid());
  setenv("TTVLA_PARTITION", ("eval-test-" + std::to_string(getpid())).c_str(), 1);
  std::filesystem::remove_all(out);
  const std::string cmd = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy expert --suite training --trials 3 --seed 100 --out " + out + " > " + out + ".log 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << out << ".log";
  std::ifstream in(out + "/results.json");
  ASSERT_TRUE(in.good());
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["tasks"].size(), 1u);
  const auto& t = j["tasks"][0];
  EXPECT_EQ(t["task"], "training");
  EXPECT_EQ(t["arm"], "baseline");
  EXPECT_EQ(t["policy"], "expert");
  EXPECT_EQ(t["episodes"], 3);
  EXPECT_EQ(t["seeds"], (std::vector<int>{100, 101, 102}));
  EXPECT_DOUBLE_EQ(t["success_rate"].get<double>(), t["successes"].get<double>() / 3.0);
  EXPECT_GE(t["successes"].get<int>(), 2) << "the expert solves the training setting";
  EXPECT_EQ(j["episodes_not_finished"], 0);
  // One record per finished episode, appended as they finish.
  std::ifstream records(out + "/episodes.jsonl");
  int lines = 0;
  for (std::string line; std::getline(records, line);) ++lines;
  EXPECT_EQ(lines, 3);
}

TEST(Eval, UnknownSuiteIsAClearError) {
  const std::string log = ttvla::test::scratch_path("eval-bad.log");
  const std::string cmd = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy expert --suite visoin --trials 1 --out /tmp/x > " + log + " 2>&1";
  EXPECT_NE(std::system(cmd.c_str()), 0);
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("unknown suite 'visoin'"), std::string::npos) << text;
}

// A service that cannot start: the eval's error carries the service's own reason (here the
// truncated weights file's), not only its exit status and the log to look in.
TEST(Eval, AServiceThatCannotStartIsReportedWithItsOwnReason) {
  const std::string weights = ttvla::test::scratch_path("truncated.safetensors");
  {
    std::ifstream shipped(std::string(TTVLA_SOURCE_DIR) + "/models/compact_vla.safetensors", std::ios::binary);
    std::string head(4096, '\0');
    shipped.read(head.data(), static_cast<std::streamsize>(head.size()));
    std::ofstream(weights, std::ios::binary) << head;
  }
  const std::string out = ttvla::test::scratch_path("eval-truncated");
  std::filesystem::remove_all(out);
  const std::string log = out + ".log";
  const std::string cmd = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy vla --weights " + weights +
                          " --suite training --trials 1 --out " + out + " > " + log + " 2>&1";
  EXPECT_NE(std::system(cmd.c_str()), 0);
  std::ifstream in(log);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t at = text.find("ttvla-inference exited with status");
  ASSERT_NE(at, std::string::npos) << text;
  const std::string line = text.substr(at, text.find('\n', at) - at);
  EXPECT_NE(line.find(weights), std::string::npos) << line;  // the reason names the file
  EXPECT_NE(line.find("(log: "), std::string::npos) << line;
}

TEST(Collect, WritesADatasetThatReadsBack) {
  const std::string out = ::testing::TempDir() + "ttvla-collect-" + std::to_string(getpid());
  std::filesystem::remove_all(out);
  const std::string cmd = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla collect --suite training --episodes 2 --seed 3 --frame-size 64x48 --action-noise 0.005 --out " + out + " > " + out + ".log 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << out << ".log";
  uint32_t w = 0, h = 0;
  const auto infos = ttvla::sim::read_demo_manifest(out, &w, &h);
  EXPECT_EQ(w, 64u);
  EXPECT_EQ(h, 48u);
  ASSERT_EQ(infos.size(), 2u);
  EXPECT_EQ(infos[1].seed, 4u);
  const auto ep = ttvla::sim::read_demo_episode(out + "/" + infos[0].file);
  ASSERT_EQ(ep.steps.size(), 160u);
  EXPECT_EQ(ep.instruction, infos[0].instruction);
  EXPECT_EQ(ep.steps[0].rgb.size(), 64u * 48u * 3u);
  // The expert label and the executed (noisy) action differ in translation, not in the gripper.
  int differ = 0;
  for (const auto& s : ep.steps) {
    differ += s.action[0] != s.expert_action[0];
    EXPECT_EQ(s.action[6], s.expert_action[6]);
  }
  EXPECT_GT(differ, 100);
  // A successful demonstration ends placed, with full progress; progress starts at 0.
  EXPECT_TRUE(ep.has_progress);
  EXPECT_EQ(ep.steps.front().progress, 0.0f);
  if (infos[0].success) {
    EXPECT_EQ(ep.steps.back().stage, 3);
    EXPECT_EQ(ep.steps.back().progress, 1.0f);
  }

  // The shipped policy acting (DAgger-style rollouts): the labels stay the expert's.
  const std::string rollouts = out + "-vla";
  std::filesystem::remove_all(rollouts);
  const std::string vla = std::string(TTVLA_BINARY_DIR) + "/bin/ttvla collect --suite training --episodes 1 --seed 3 --policy vla --out " + rollouts + " > " + rollouts + ".log 2>&1";
  ASSERT_EQ(std::system(vla.c_str()), 0) << "see " << rollouts << ".log";
  const auto rollout_infos = ttvla::sim::read_demo_manifest(rollouts, nullptr, nullptr);
  ASSERT_EQ(rollout_infos.size(), 1u);
  const auto rollout = ttvla::sim::read_demo_episode(rollouts + "/" + rollout_infos[0].file);
  int policy_differs = 0;
  for (const auto& s : rollout.steps) {
    policy_differs += s.action != s.expert_action;
    EXPECT_TRUE(s.progress >= 0.0f && s.progress <= 1.0f);
  }
  EXPECT_GT(policy_differs, 10);
  std::filesystem::remove_all(rollouts);
  // DAgger's beta = 1: the expert acts at every step, so what ran is the label.
  ASSERT_EQ(std::system((vla + " --expert-mix 1").c_str()), 0) << "see " << rollouts << ".log";
  for (const auto& s : ttvla::sim::read_demo_episode(rollouts + "/" + rollout_infos[0].file).steps)
    ASSERT_EQ(s.action, s.expert_action);
  std::filesystem::remove_all(rollouts);
}

// Both arms with the shipped policy: paired comparisons in results.json, the Table 1 layout in
// results.md, results.csv, and --resume running only the episodes not yet on record.
TEST(Eval, ArmsAreComparedPairedAndResumeSkipsWhatIsOnRecord) {
  const std::string out = ::testing::TempDir() + "ttvla-eval-arms-" + std::to_string(getpid());
  setenv("TTVLA_PARTITION", ("eval-arms-test-" + std::to_string(getpid())).c_str(), 1);
  std::filesystem::remove_all(out);
  const std::string base = std::string(TTVLA_BINARY_DIR) +
                           "/bin/ttvla eval --policy vla --arms baseline,ttvla --suite obj_pos --horizon 20 --seed 5 --out " + out;
  ASSERT_EQ(std::system((base + " --trials 1 > " + out + ".log 2>&1").c_str()), 0) << "see " << out << ".log";
  EXPECT_NE(std::system((base + " --trials 2 >> " + out + ".log 2>&1").c_str()), 0) << "an existing run needs --resume";
  {  // As if the first episode had been disrupted for good: --resume runs it again.
    std::ifstream in(out + "/episodes.jsonl");
    std::vector<nlohmann::json> kept;
    for (std::string line; std::getline(in, line);) kept.push_back(nlohmann::json::parse(line));
    ASSERT_EQ(kept.size(), 2u);
    kept[0]["finished"] = false;
    std::ofstream rewrite(out + "/episodes.jsonl", std::ios::trunc);
    for (const auto& r : kept) rewrite << r.dump() << "\n";
  }
  ASSERT_EQ(std::system((base + " --trials 2 --resume >> " + out + ".log 2>&1").c_str()), 0) << "see " << out << ".log";
  std::ifstream records(out + "/episodes.jsonl");
  int lines = 0;
  for (std::string line; std::getline(records, line);) {
    const nlohmann::json r = nlohmann::json::parse(line);
    EXPECT_TRUE(r["finished"].get<bool>()) << line;
    if (r["arm"] == "ttvla") {
      EXPECT_EQ(r["progress"].size(), 21u) << "one progress per observation, final included";
    }
    ++lines;
  }
  EXPECT_EQ(lines, 4) << "2 arms x 2 seeds, each on record once";
  std::ifstream in(out + "/results.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["comparisons"].size(), 2u);  // obj_pos and pooled
  EXPECT_EQ(j["comparisons"][0]["pairs"], 2);
  EXPECT_TRUE(j["comparisons"][0].contains("mcnemar_p"));
  EXPECT_TRUE(std::filesystem::exists(out + "/results.md"));
  EXPECT_TRUE(std::filesystem::exists(out + "/results.csv"));
  EXPECT_TRUE(std::filesystem::exists(out + "/success.png"));
  EXPECT_TRUE(std::filesystem::exists(out + "/progress.png"));
}

// The deploy arm through DDS: its episodes of a task are continual (versions count on across
// them), the first runs the base policy (the guard's warm-up), the later ones learn from the
// replay, every update is on record with how far it moved the policy, and a second run of the
// same command repeats every figure (lockstep is deterministic per seed).
TEST(Eval, TheDeployArmCarriesItsAdapterAcrossEpisodesAndRecordsEachUpdate) {
  const std::string root = ::testing::TempDir() + "ttvla-eval-deploy-" + std::to_string(getpid());
  setenv("TTVLA_PARTITION", ("eval-deploy-test-" + std::to_string(getpid())).c_str(), 1);
  std::vector<std::vector<nlohmann::json>> runs;
  for (const std::string run : {"a", "b"}) {
    const std::string out = root + "-" + run;
    std::filesystem::remove_all(out);
    const std::string cmd = std::string(TTVLA_BINARY_DIR) +
                            "/bin/ttvla eval --policy vla --arms deploy --suite calib_shift --horizon 24 --trials 3 "
                            "--seed 100000000 --estimator oracle --deploy-warmup-episodes 1 --deploy-replay-episodes 2 --out " +
                            out + " > " + out + ".log 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << out << ".log";
    std::ifstream in(out + "/episodes.jsonl");
    std::vector<nlohmann::json> records;
    for (std::string line; std::getline(in, line);) records.push_back(nlohmann::json::parse(line));
    ASSERT_EQ(records.size(), 3u);
    uint32_t version = 0;
    for (size_t e = 0; e < records.size(); ++e) {
      const auto& updates = records[e]["updates"];
      ASSERT_EQ(updates.size(), 3u) << "one per K = 8 of 24 steps: " << records[e].dump();
      for (const auto& u : updates) {
        EXPECT_EQ(u["version"].get<uint32_t>(), ++version) << "continual: versions count on";
        EXPECT_EQ(u["episode_id"], records[e]["episode_id"]);
        for (const char* key : {"kl_to_base", "kl_step", "adapter_norm", "entropy", "advantage_std"})
          EXPECT_TRUE(u["shift"].contains(key)) << key;
      }
      if (e == 0) {
        EXPECT_FALSE(updates[0]["applied"].get<bool>());
        EXPECT_NE(updates[0]["skipped"].get<std::string>().find("warm-up"), std::string::npos);
        EXPECT_NE(updates[2]["guard"].get<std::string>().find("warm-up episode"), std::string::npos);
      } else {
        EXPECT_TRUE(updates[0]["applied"].get<bool>()) << updates[0].dump();
      }
    }
    EXPECT_GT(records[2]["updates"][2]["shift"]["kl_to_base"].get<double>(), 0.0);
    EXPECT_GT(records[2]["updates"][2]["shift"]["adapter_norm"].get<double>(),
              records[1]["updates"][0]["shift"]["adapter_norm"].get<double>());
    std::ifstream results(out + "/results.json");
    const nlohmann::json j = nlohmann::json::parse(results);
    ASSERT_EQ(j["learning_curves"].size(), 1u);
    EXPECT_EQ(j["learning_curves"][0]["blocks"][0]["episodes"], 3);
    EXPECT_TRUE(std::filesystem::exists(out + "/kl.png"));
    runs.push_back(std::move(records));
  }
  for (size_t e = 0; e < 3; ++e) {
    EXPECT_EQ(runs[0][e]["success"], runs[1][e]["success"]) << e;
    EXPECT_EQ(runs[0][e]["progress"], runs[1][e]["progress"]) << e;
    for (size_t k = 0; k < 3; ++k)
      EXPECT_EQ(runs[0][e]["updates"][k]["shift"], runs[1][e]["updates"][k]["shift"]) << e << " " << k;
  }
}

// --workers: two worker groups (each its own sim and policy on a DDS domain of its own) share the
// episodes; the merged results hold every seed once, and each worker ran its half.
TEST(Eval, WorkersShareTheEpisodesAndTheirResultsAreMerged) {
  const std::string out = ::testing::TempDir() + "ttvla-eval-workers-" + std::to_string(getpid());
  setenv("TTVLA_PARTITION", ("eval-workers-" + std::to_string(getpid())).c_str(), 1);
  std::filesystem::remove_all(out);
  const std::string cmd = std::string(TTVLA_BINARY_DIR) +
                          "/bin/ttvla eval --policy expert --suite training --trials 4 --seed 10 --horizon 60 --workers 2 "
                          "--out " + out + " > " + out + ".log 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "see " << out << ".log";
  std::ifstream in(out + "/results.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["tasks"].size(), 1u);
  EXPECT_EQ(j["tasks"][0]["seeds"], (std::vector<int>{10, 11, 12, 13}));
  std::set<int> domains;
  for (int worker = 0; worker < 2; ++worker) {
    const std::string dir = out + "/workers/" + std::to_string(worker);
    std::ifstream records(dir + "/episodes.jsonl");
    int lines = 0;
    for (std::string line; std::getline(records, line);) ++lines;
    EXPECT_EQ(lines, 2) << dir;
    std::ifstream sim_log(dir + "/logs/ttvla-sim.log");
    const std::string log(std::istreambuf_iterator<char>(sim_log), {});
    const size_t at = log.find("ready on domain ");
    ASSERT_NE(at, std::string::npos) << log;
    domains.insert(std::atoi(log.c_str() + at + 16));
  }
  EXPECT_EQ(domains.size(), 2u) << "each worker group on its own domain";

  // Without --resume a finished folder is refused; with it, the merged records reach the worker
  // whose share they are (here the workers' folders are gone), so nothing runs again.
  EXPECT_NE(std::system(cmd.c_str()), 0);
  std::filesystem::remove_all(out + "/workers");
  const std::string resume = std::string(TTVLA_BINARY_DIR) +
                             "/bin/ttvla eval --policy expert --suite training --trials 4 --seed 10 --horizon 60 "
                             "--workers 2 --resume --out " + out + " > " + out + ".resume.log 2>&1";
  ASSERT_EQ(std::system(resume.c_str()), 0) << "see " << out << ".resume.log";
  for (int worker = 0; worker < 2; ++worker) {
    std::ifstream sim_log(out + "/workers/" + std::to_string(worker) + "/logs/ttvla-sim.log");
    const std::string log(std::istreambuf_iterator<char>(sim_log), {});
    EXPECT_EQ(log.find(": task training seed"), std::string::npos) << "worker " << worker << " ran an episode again:\n" << log;
  }
  std::ifstream again(out + "/results.json");
  EXPECT_EQ(nlohmann::json::parse(again)["tasks"][0]["seeds"], (std::vector<int>{10, 11, 12, 13}));
  std::filesystem::remove_all(out);
}

// The TT-VLA warm-up must show the whole loop: here the progress publisher (this test, standing in
// for a reward service that has not yet matched the sim) ignores the first episode it sees, so
// that warm-up falls short, runs again, and the recorded episode has every progress.
TEST(Eval, AWarmUpThatFallsShortOfTheWholeLoopRunsAgain) {
  using namespace ttvla;
  ttvla::testing::isolate_dds("eval-warmup");
  const std::string out = ::testing::TempDir() + "ttvla-eval-warmup-" + std::to_string(getpid());
  std::filesystem::remove_all(out);
  dds::Participant participant({.name = "test-progress"});
  dds::Reader<msg::Observation> observations(participant);
  dds::Writer<msg::Progress> progress(participant);
  std::atomic<bool> stop{false};
  std::thread estimator([&] {
    msg::Observation o;
    uint64_t ignored = 0;
    while (!stop) {
      if (!observations.take(o, std::chrono::milliseconds(100))) continue;
      if (ignored == 0) ignored = o.episode_id();
      if (o.episode_id() == ignored) continue;
      msg::Progress& p = progress.sample();
      p.episode_id(o.episode_id());
      p.step(o.step());
      p.estimate(0.5f);
      p.estimator("test");
      p.latency_us(0);
      (void)progress.write(p);
    }
  });
  const int rc = std::system((std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy vla --arms ttvla --estimator external "
                              "--suite training --trials 1 --horizon 9 --out " + out + " > " + out + ".log 2>&1").c_str());
  stop = true;
  estimator.join();
  std::ifstream log_file(out + ".log");
  const std::string log(std::istreambuf_iterator<char>(log_file), {});
  ASSERT_EQ(rc, 0) << log;
  EXPECT_NE(log.find("warm-up episode 1 of 6: progress came for 0 of its 10 observations; running it again"),
            std::string::npos) << log;
  // The next one has the whole loop: its last action (step K, after the update) carries the
  // adapter, and the eval reads it even though the final status follows it closely.
  EXPECT_NE(log.find("warm-up episode 2 of 6: the whole loop answered"), std::string::npos) << log;
  std::ifstream records(out + "/episodes.jsonl");
  std::string line;
  ASSERT_TRUE(std::getline(records, line)) << log;
  const nlohmann::json r = nlohmann::json::parse(line);
  EXPECT_TRUE(r["finished"].get<bool>()) << line;
  ASSERT_EQ(r["progress"].size(), 10u) << line;
  for (const auto& p : r["progress"]) EXPECT_EQ(p.get<float>(), 0.5f) << line;
}

// --policy external starts no policy: a participant started elsewhere (here ttvla-inference, run
// by the test as a user would on another host) acts in both arms, and in the learning arm it
// applies the learner's adapters (docs/POLICY.md).
TEST(Eval, AnExternalPolicyActsInBothArms) {
  using namespace ttvla;
  ttvla::testing::isolate_dds("eval-external-policy");
  const std::string out = ::testing::TempDir() + "ttvla-eval-external-policy-" + std::to_string(getpid());
  std::filesystem::remove_all(out);
  ttvla::testing::Service policy("ttvla-inference", {}, out + "-policy.log");
  ASSERT_TRUE(policy.wait_for_log("ready on domain", std::chrono::seconds(30))) << policy.log();
  const int rc = std::system((std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy external --arms baseline,ttvla "
                              "--estimator oracle --suite training --trials 1 --horizon 17 --out " + out + " > " + out +
                              ".log 2>&1").c_str());
  std::ifstream log_file(out + ".log");
  const std::string log(std::istreambuf_iterator<char>(log_file), {});
  ASSERT_EQ(rc, 0) << log;
  std::ifstream records(out + "/episodes.jsonl");
  std::map<std::string, nlohmann::json> by_arm;
  for (std::string line; std::getline(records, line);) {
    const nlohmann::json r = nlohmann::json::parse(line);
    by_arm[r["arm"].get<std::string>()] = r;
    EXPECT_TRUE(r["finished"].get<bool>()) << line;
    EXPECT_EQ(r["policy"], "external") << line;
  }
  ASSERT_EQ(by_arm.size(), 2u) << log;
  EXPECT_FALSE(by_arm["baseline"].contains("updates")) << by_arm["baseline"];
  ASSERT_TRUE(by_arm["ttvla"].contains("updates")) << by_arm["ttvla"];
  EXPECT_EQ(by_arm["ttvla"]["updates"].size(), 2u) << by_arm["ttvla"];
  EXPECT_TRUE(policy.wait_for_log("a learner joined", std::chrono::seconds(5))) << policy.log();
  std::filesystem::remove_all(out);
}

// With no policy on the graph, --policy external gives up after --join-timeout and says what
// is missing.
TEST(Eval, AnExternalPolicyThatNeverJoinsIsNamedAfterTheJoinTimeout) {
  ttvla::testing::isolate_dds("eval-no-policy");
  const std::string out = ::testing::TempDir() + "ttvla-eval-no-policy-" + std::to_string(getpid());
  std::filesystem::remove_all(out);
  const int rc = std::system((std::string(TTVLA_BINARY_DIR) + "/bin/ttvla eval --policy external --join-timeout 3 "
                              "--suite training --trials 1 --out " + out + " > " + out + ".log 2>&1").c_str());
  std::ifstream log_file(out + ".log");
  const std::string log(std::istreambuf_iterator<char>(log_file), {});
  EXPECT_NE(rc, 0) << log;
  EXPECT_NE(log.find("no policy (a publisher of ttvla/action, docs/POLICY.md) did not join domain"), std::string::npos)
      << log;
  EXPECT_NE(log.find("within 3 s"), std::string::npos) << log;
  std::filesystem::remove_all(out);
}
