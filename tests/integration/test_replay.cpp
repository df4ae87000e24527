// Replay-based tests of the services: the golden recording of the TT-VLA loop
// (tests/data/golden/loop.mcap, made by scripts/regen-goldens.sh) is replayed in lockstep into one
// service, run as its own process; the replayer records what the service answers, which is
// compared with what the recording holds, field by field:
//   ttvla-reward     sim states               -> progress: identical
//   ttvla-learner    observations, actions,   -> adapters: identical versions, steps and
//                    progress, commands          checksums
//   ttvla-inference  commands, observations,  -> actions: identical tokens, actions, logp and
//                    adapters                    adapter versions
// Floating-point results are bit-exact between builds of one SIMD level and compiler. When this
// build's level is not the golden's, or its compiler is not GCC (the goldens come from
// scripts/build.sh's build; clang, as in the sanitizer builds, contracts and vectorises
// differently), the learner and inference comparisons use an explicit tolerance
// (kCrossSimdTolerance, relative) on floating-point fields and leave out the hashes of float data
// (checksums, tensor hashes); integers (versions, steps, tokens) stay exact.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "ttvla/policy/actor.h"
#include "ttvla/policy/model.h"
#include "ttvla/record/record.h"
#include "../support/scratch.h"
#include "../support/service.h"

using namespace ttvla;
using namespace std::chrono_literals;

namespace {

constexpr double kCrossSimdTolerance = 1e-3;
#if defined(__GNUC__) && !defined(__clang__)
constexpr bool kGoldensCompiler = true;  // built by the goldens' compiler (GCC)
#else
constexpr bool kGoldensCompiler = false;
#endif

const std::string kGoldenDir = std::string(TTVLA_SOURCE_DIR) + "/tests/data/golden";
const std::string kGolden = kGoldenDir + "/loop.mcap";

nlohmann::json golden_info() {
  std::ifstream in(kGoldenDir + "/golden.json");
  return nlohmann::json::parse(in);
}

class Replay : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(std::filesystem::exists(kGolden)) << kGolden << " is missing: run scripts/regen-goldens.sh";
    const nlohmann::json info = golden_info();
    const std::string shipped = policy::CompactVla::load(policy::default_model_path()).base_model_id();
    ASSERT_EQ(info.at("base_model_id").get<std::string>(), shipped)
        << "the goldens were recorded with another policy than the shipped one: run scripts/regen-goldens.sh";
    same_simd_ = info.at("simd_level").get<std::string>() == TTVLA_SIMD_LEVEL && kGoldensCompiler;
    if (!same_simd_)
      std::fprintf(stderr, "goldens recorded by GCC at SIMD level %s, this build is %s at %s: comparing with tolerance %g\n",
                   info.at("simd_level").get<std::string>().c_str(), kGoldensCompiler ? "GCC" : "another compiler",
                   TTVLA_SIMD_LEVEL, kCrossSimdTolerance);
  }

  // Starts `service` with `args`, replays `inputs` of the golden in lockstep and returns the
  // recording of the service's answers (the replayer's own; lockstep waits for every one the
  // golden holds).
  std::string replay_into(const std::string& service, const std::vector<std::string>& inputs,
                          std::vector<std::string> args = {}) {
    const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
    ttvla::testing::isolate_dds("replay-" + name);
    const std::string out = test::scratch_path(name + ".mcap");
    ttvla::testing::Service live(service, std::move(args), test::scratch_path(name + ".log"));
    dds::Participant replay_participant({.name = "test-replay"});
    record::Replayer replayer(replay_participant, kGolden,
                              {.mode = record::ReplayMode::kLockstep, .topics = inputs, .wait_for_readers = 1,
                               .match_timeout = 30s, .answers_path = out});
    EXPECT_TRUE(live.wait_for_log("ready on domain", 60s)) << live.log();
    const record::ReplayReport report = replayer.run();
    log_ = live.log();
    EXPECT_EQ(report.answers_missing, 0u) << log_;
    return out;
  }

  // The golden's `topic` against the replay's; ids are the golden's, so nothing is renumbered.
  void expect_same(const std::string& replayed, const std::string& topic, record::DiffOptions options) {
    options.topics = {topic};
    options.renumber_episodes = false;
    const auto diffs = record::diff_recordings(kGolden, replayed, options);
    ASSERT_EQ(diffs.size(), 1u);
    std::string shown;
    for (const auto& line : diffs[0].shown) shown += "  " + line + "\n";
    EXPECT_GT(diffs[0].left, 0u) << "the golden holds no " << topic;
    EXPECT_TRUE(diffs[0].same()) << topic << ": golden " << diffs[0].left << " messages, replay " << diffs[0].right
                                 << ", " << diffs[0].differing << " differ:\n"
                                 << shown << "service log:\n"
                                 << log_;
  }

  record::DiffOptions float_options() const {
    record::DiffOptions o;
    if (!same_simd_) {
      o.float_tolerance = kCrossSimdTolerance;
      o.ignore_fields.insert(o.ignore_fields.end(), {"checksum", "A_hash", "B_hash"});
    }
    return o;
  }

  bool same_simd_ = true;
  std::string log_;
};

TEST_F(Replay, RewardServiceGivesTheRecordedProgress) {
  const std::string out = replay_into("ttvla-reward", {"sim_state"}, {"--estimator", "oracle"});
  expect_same(out, "progress", {});  // the oracle is a copy of the sim's staged progress: exact anywhere
}

TEST_F(Replay, LearnerGivesTheRecordedAdapters) {
  const std::string out = replay_into("ttvla-learner", {"observation", "action", "progress", "episode_command"});
  expect_same(out, "lora_delta", float_options());
}

TEST_F(Replay, InferenceGivesTheRecordedActions) {
  const std::string out = replay_into("ttvla-inference", {"episode_command", "observation", "lora_delta"});
  expect_same(out, "action", float_options());
}

// The replay tests can fail: a service that answers differently is caught, and the report says
// where. Here the inference service samples with another seed mix than the golden's.
TEST_F(Replay, ADifferentPolicyConfigurationIsReportedAsChangedActions) {
  const std::string out =
      replay_into("ttvla-inference", {"episode_command", "observation", "lora_delta"}, {"--sampling-seed", "12345"});
  const auto diffs = record::diff_recordings(kGolden, out, {.topics = {"action"}, .renumber_episodes = false});
  ASSERT_EQ(diffs.size(), 1u);
  EXPECT_EQ(diffs[0].left, diffs[0].right);
  EXPECT_GT(diffs[0].differing, diffs[0].left / 2) << "sampling with another seed should change most actions";
  ASSERT_FALSE(diffs[0].shown.empty());
  EXPECT_TRUE(std::any_of(diffs[0].shown.begin(), diffs[0].shown.end(),
                          [](const std::string& line) { return line.find("/tokens") != std::string::npos; }))
      << diffs[0].shown[0];
}

}  // namespace
