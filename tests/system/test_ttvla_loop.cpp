// The TT-VLA loop as four processes (ttvla-sim, ttvla-inference, ttvla-reward --estimator oracle,
// ttvla-learner) in lockstep: the action at step t uses the adapter after floor(t / K) updates,
// adapters are learned and applied, and two episodes with one seed are bit-identical (per-episode
// reset of adapter, optimiser and sampling stream). A small random model keeps it fast.
#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include "ttvla/dds/endpoint.h"
#include "ttvla/policy/model.h"
#include "../support/messages.h"
#include "../support/service.h"

using namespace std::chrono_literals;
namespace msg = ttvla::msg;

namespace {

struct EpisodeTrace {
  std::vector<std::array<uint8_t, 7>> tokens;
  std::vector<uint32_t> adapter_version;
  std::vector<float> logp;
  bool finished = false;
};

// The four services, oracle estimator, with a participant of the test's own in the eval's place.
struct OracleLoop {
  OracleLoop(const std::filesystem::path& dir, const std::string& weights)
      : sim("ttvla-sim", {}, (dir / "sim.log").string()),
        inference("ttvla-inference", {"--weights", weights, "--lora-rank", "4"}, (dir / "inference.log").string()),
        reward("ttvla-reward", {"--estimator", "oracle"}, (dir / "reward.log").string()),
        learner("ttvla-learner", {"--weights", weights, "--lora-rank", "4", "--lr", "0.01"},
                (dir / "learner.log").string()) {}
  // Sim, inference and learner read the commands; the learner is ready.
  bool joined() { return commands.wait_for_matched(3, 30s) && learner.wait_for_log("ready on domain", 60s); }

  ttvla::testing::Service sim, inference, reward, learner;
  ttvla::dds::Participant participant{{.name = "test-eval"}};
  ttvla::dds::Writer<msg::EpisodeCommand> commands{participant};
  ttvla::dds::Reader<msg::Action> actions{participant};
  ttvla::dds::Reader<msg::EpisodeStatus> statuses{participant};
};

class TtvlaLoop : public ::testing::Test {
 protected:
  void SetUp() override {
    ttvla::testing::isolate_dds("loop-test");
    dir_ = std::filesystem::temp_directory_path() / ("ttvla_loop_test_" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    ttvla::policy::CompactVlaConfig c;
    c.image_w = 32, c.image_h = 24, c.channels = {4, 6, 8, 8}, c.embed_dim = 8, c.hidden = 32;
    c.tokenizer.buckets = 97;
    ttvla::policy::CompactVla model(c);
    ttvla::Rng rng(4);
    model.init_base(rng);
    // Small actions (a few mm per step) so the arm stays in its workspace.
    ttvla::policy::ActionTokenizer::Action low{}, high{};
    for (int d = 0; d < 7; ++d) low[d] = d < 3 ? -0.01f : -0.05f, high[d] = -low[d];
    model.actions = ttvla::policy::ActionTokenizer(low, high);
    weights_ = (dir_ / "model.safetensors").string();
    model.save(weights_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  EpisodeTrace run_episode(ttvla::dds::Writer<msg::EpisodeCommand>& commands, ttvla::dds::Reader<msg::Action>& actions,
                           ttvla::dds::Reader<msg::EpisodeStatus>& statuses, uint64_t id, uint64_t seed,
                           uint32_t horizon, bool warm_up = false, bool continual = false) {
    EpisodeTrace trace;
    trace.tokens.resize(horizon);
    trace.adapter_version.assign(horizon, ~0u);
    trace.logp.resize(horizon);
    msg::EpisodeCommand command = ttvla::testing::start_command(id, "training", seed, horizon);
    command.continual(continual);
    EXPECT_TRUE(commands.write(command));
    const auto deadline = std::chrono::steady_clock::now() + 120s;
    msg::Action a;
    msg::EpisodeStatus s;
    while (!trace.finished && std::chrono::steady_clock::now() < deadline) {
      while (actions.try_take(a)) {
        if (a.episode_id() == id && a.step() < horizon) {
          for (int d = 0; d < 7; ++d) trace.tokens[a.step()][d] = a.tokens()[d];
          trace.adapter_version[a.step()] = a.adapter_version();
          trace.logp[a.step()] = a.logp();
        }
      }
      if (statuses.take(s, 20ms) && s.episode_id() == id && (s.state() == msg::FINISHED || s.state() == msg::FAILED)) {
        if (!warm_up) {
          EXPECT_EQ(s.state(), msg::FINISHED) << s.reason().to_string();
        }
        trace.finished = true;
      }
    }
    while (actions.try_take(a))
      if (a.episode_id() == id && a.step() < horizon) {
        for (int d = 0; d < 7; ++d) trace.tokens[a.step()][d] = a.tokens()[d];
        trace.adapter_version[a.step()] = a.adapter_version();
        trace.logp[a.step()] = a.logp();
      }
    return trace;
  }

  std::filesystem::path dir_;
  std::string weights_;
};

}  // namespace

TEST_F(TtvlaLoop, LockstepUsesTheDueAdapterAndRepeatsBitForBit) {
  OracleLoop loop(dir_, weights_);
  ASSERT_TRUE(loop.joined());
  auto [commands, actions, statuses] = std::tie(loop.commands, loop.actions, loop.statuses);

  const uint32_t horizon = 26, k = 8;
  // A warm-up episode, as `ttvla eval` runs one: writers that matched a reader a moment after the
  // reader matched them would lose the first samples of the first episode.
  run_episode(commands, actions, statuses, 10, 1, k + 1, /*warm_up=*/true);
  const EpisodeTrace first = run_episode(commands, actions, statuses, 11, 7, horizon);
  const EpisodeTrace second = run_episode(commands, actions, statuses, 12, 7, horizon);
  ASSERT_TRUE(first.finished && second.finished);
  for (uint32_t t = 0; t < horizon; ++t) {
    EXPECT_EQ(first.adapter_version[t], t / k) << "step " << t;
    EXPECT_EQ(second.adapter_version[t], t / k) << "step " << t;
  }
  EXPECT_EQ(first.tokens, second.tokens) << "one seed, two episodes: the actions differ";
  EXPECT_EQ(first.logp, second.logp);
  // The seed is what makes them equal: another seed samples other actions.
  const EpisodeTrace third = run_episode(commands, actions, statuses, 13, 8, horizon);
  EXPECT_NE(third.tokens, first.tokens);
  EXPECT_FALSE(loop.learner.log().find("updates (undone 0)") == std::string::npos);
}

// Continual mode: the next episode starts with the adapter the last one ended with (version 2
// after 17 steps at K = 8), and lockstep waits, as ever, for the update due every K steps.
TEST_F(TtvlaLoop, AContinualEpisodeKeepsTheAdapterAndStillWaitsForEachUpdate) {
  OracleLoop loop(dir_, weights_);
  ASSERT_TRUE(loop.joined());
  auto [commands, actions, statuses] = std::tie(loop.commands, loop.actions, loop.statuses);
  const uint32_t horizon = 17, k = 8;
  run_episode(commands, actions, statuses, 40, 1, k + 1, /*warm_up=*/true);  // see above
  const EpisodeTrace first = run_episode(commands, actions, statuses, 41, 7, horizon);
  const EpisodeTrace next = run_episode(commands, actions, statuses, 42, 8, horizon, false, /*continual=*/true);
  ASSERT_TRUE(first.finished && next.finished);
  for (uint32_t t = 0; t < horizon; ++t) {
    EXPECT_EQ(first.adapter_version[t], t / k) << "step " << t;
    EXPECT_EQ(next.adapter_version[t], 2 + t / k) << "step " << t << " of the continual episode";
  }
  // A plain episode after it starts from the shipped policy again.
  const EpisodeTrace fresh = run_episode(commands, actions, statuses, 43, 7, horizon);
  EXPECT_EQ(fresh.adapter_version[0], 0u);
  EXPECT_EQ(fresh.tokens, first.tokens) << "the reset episode differs from the first of the same seed";
}

// Swapping the progress estimator: a separate process that publishes ttvla/progress (here the
// OpenCV example) replaces ttvla-reward; the learner neither knows nor cares.
TEST_F(TtvlaLoop, AnyProcessPublishingProgressReplacesTheRewardService) {
  using ttvla::testing::Service;
  Service sim("ttvla-sim", {}, (dir_ / "sim.log").string());
  Service inference("ttvla-inference", {"--weights", weights_, "--lora-rank", "4"}, (dir_ / "inference.log").string());
  Service estimator("ttvla-progress-opencv", {}, (dir_ / "opencv.log").string());
  Service learner("ttvla-learner", {"--weights", weights_, "--lora-rank", "4"}, (dir_ / "learner.log").string());
  ttvla::dds::Participant participant({.name = "test-eval"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::Action> actions(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ttvla::dds::Reader<msg::Progress> progress(participant);
  ASSERT_TRUE(commands.wait_for_matched(3, 30s));
  ASSERT_TRUE(progress.wait_for_matched(1, 30s));
  ASSERT_TRUE(learner.wait_for_log("ready on domain", 60s)) << learner.log();
  const uint32_t horizon = 17;
  run_episode(commands, actions, statuses, 20, 1, 9, /*warm_up=*/true);  // see above
  const EpisodeTrace trace = run_episode(commands, actions, statuses, 21, 3, horizon);
  ASSERT_TRUE(trace.finished);
  ASSERT_NE(trace.adapter_version[0], ~0u) << "sim:\n" << sim.log() << "\ninference:\n" << inference.log();
  for (uint32_t t = 0; t < horizon; ++t) EXPECT_EQ(trace.adapter_version[t], t / 8) << "step " << t;
  msg::Progress p;
  ASSERT_TRUE(progress.take(p, 5s));
  EXPECT_EQ(p.estimator().to_string(), "opencv-motion");
}

// The learned estimator (shipped weights) as the reward service: one progress per frame, said to
// be "learned", in [0, 1], equal for two episodes of one seed; a late observation of an ended
// episode is rejected with a reason and the service keeps scoring.
TEST_F(TtvlaLoop, LearnedEstimatorScoresEachFrameOnceAndRepeats) {
  using ttvla::testing::Service;
  Service sim("ttvla-sim", {}, (dir_ / "sim.log").string());
  Service inference("ttvla-inference", {"--weights", weights_, "--lora-rank", "4"}, (dir_ / "inference.log").string());
  Service reward("ttvla-reward", {"--estimator", "learned"}, (dir_ / "reward.log").string());
  ttvla::dds::Participant participant({.name = "test-eval"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Reader<msg::Action> actions(participant);
  ttvla::dds::Reader<msg::EpisodeStatus> statuses(participant);
  ttvla::dds::Reader<msg::Progress> progress(participant);
  ttvla::dds::Writer<msg::Observation> late(participant);
  ASSERT_TRUE(commands.wait_for_matched(2, 30s));
  ASSERT_TRUE(progress.wait_for_matched(1, 30s)) << reward.log();
  ASSERT_TRUE(reward.wait_for_log("estimator learned", 60s)) << reward.log();
  const uint32_t horizon = 9;
  run_episode(commands, actions, statuses, 30, 1, horizon, /*warm_up=*/true);
  auto scores = [&](uint64_t id) {
    std::vector<float> p(horizon + 1, -1.0f);
    msg::Progress m;
    const auto deadline = std::chrono::steady_clock::now() + 10s;
    while (std::count(p.begin(), p.end(), -1.0f) > 0 && std::chrono::steady_clock::now() < deadline) {
      if (!progress.take(m, 100ms) || m.episode_id() != id || m.step() > horizon) continue;
      EXPECT_EQ(m.estimator().to_string(), "learned");
      EXPECT_EQ(p[m.step()], -1.0f) << "step " << m.step() << " scored twice";
      p[m.step()] = m.estimate();
    }
    return p;
  };
  scores(30);
  ASSERT_TRUE(run_episode(commands, actions, statuses, 31, 5, horizon).finished);
  const std::vector<float> first = scores(31);
  ASSERT_TRUE(run_episode(commands, actions, statuses, 32, 5, horizon).finished);
  const std::vector<float> second = scores(32);
  for (uint32_t t = 0; t <= horizon; ++t) {
    EXPECT_GE(first[t], 0.0f) << "no progress for step " << t << "\n" << reward.log();
    EXPECT_LE(first[t], 1.0f);
  }
  EXPECT_EQ(first, second) << "one seed, two episodes: the learned progress differs";

  msg::Observation o = ttvla::testing::observation(31, 3, 640, 480);
  ASSERT_TRUE(late.write(o));
  EXPECT_TRUE(reward.wait_for_log("its episode has ended", 10s)) << reward.log();
  ASSERT_TRUE(run_episode(commands, actions, statuses, 33, 6, horizon).finished);
  EXPECT_GE(scores(33)[horizon], 0.0f) << "the service stopped scoring\n" << reward.log();
}

// The first data of a continual episode can reach the learner before the evaluator's command for
// it (other writers, other paths). The learner waits for the command: the episode keeps the
// adapter and its versions count on (3, 4 after an episode of two updates), where it used to start
// afresh at 1 and leave the inference service waiting for versions that never came.
TEST_F(TtvlaLoop, AContinualEpisodeWhoseDataComesBeforeItsCommandKeepsCountingVersions) {
  using ttvla::testing::Service;
  Service learner("ttvla-learner", {"--weights", weights_, "--lora-rank", "4"}, (dir_ / "learner.log").string());
  ttvla::dds::Participant participant({.name = "test-loop"});
  ttvla::dds::Writer<msg::EpisodeCommand> commands(participant);
  ttvla::dds::Writer<msg::Observation> observations(participant);
  ttvla::dds::Writer<msg::Action> actions(participant);
  ttvla::dds::Writer<msg::Progress> progress(participant);
  ttvla::dds::Reader<msg::LoraDelta> deltas(participant);
  ASSERT_TRUE(learner.wait_for_log("ready on domain", 60s)) << learner.log();
  // Each side sees only its own half of a match: these writers must have matched the learner too.
  ASSERT_TRUE(commands.wait_for_matched(1, 30s) && observations.wait_for_matched(1, 30s) &&
              actions.wait_for_matched(1, 30s) && progress.wait_for_matched(1, 30s) && deltas.wait_for_matched(1, 30s));
  const uint32_t horizon = 16;  // two updates of K = 8
  auto feed = [&](uint64_t id, bool continual, bool command_late) {
    msg::EpisodeCommand c = ttvla::testing::start_command(id, "training", id, horizon);
    c.continual(continual);
    if (!command_late) {
      ASSERT_TRUE(commands.write(c));
    }
    for (uint32_t t = 0; t <= horizon; ++t) {
      // Paced as a lockstep loop is: the topics keep the last 8 frames, not a burst of 17.
      std::this_thread::sleep_for(30ms);
      ASSERT_TRUE(observations.write(ttvla::testing::observation(id, t, 32, 24)));
      if (command_late && t == 0) {
        std::this_thread::sleep_for(300ms);
        ASSERT_TRUE(commands.write(c));
      }
      auto p = ttvla::dds::make_sample<msg::Progress>();
      p.episode_id(id), p.step(t), p.estimate(0.05f * static_cast<float>(t % 7)), p.estimator("test");
      ASSERT_TRUE(progress.write(p));
      if (t == horizon) break;
      auto a = ttvla::dds::make_sample<msg::Action>();
      a.episode_id(id), a.step(t), a.logp(-30.0f), a.adapter_version(t / 8);
      for (int d = 0; d < 7; ++d) a.tokens()[d] = static_cast<uint8_t>(100 + t + d);
      ASSERT_TRUE(actions.write(a));
    }
  };
  // The version of `id`'s last adapter (after its step horizon - 1), or 0 if none came.
  auto last_version = [&](uint64_t id) {
    msg::LoraDelta d;
    const auto deadline = std::chrono::steady_clock::now() + 20s;
    while (std::chrono::steady_clock::now() < deadline)
      if (deltas.take(d, 100ms) && d.episode_id() == id && d.after_step() == horizon - 1) return d.version();
    return 0u;
  };
  feed(1, false, false);
  EXPECT_EQ(last_version(1), 2u) << learner.log();
  feed(2, true, /*command_late=*/true);
  EXPECT_EQ(last_version(2), 4u) << learner.log();
}
