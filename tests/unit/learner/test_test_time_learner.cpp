// TestTimeLearner: one update per K joined transitions with versions and after_step, identical
// adapters from identical input, per-episode reset to the initial adapter, continual mode.
#include <gtest/gtest.h>

#include "../../support/small_vla.h"

#include "ttvla/learner/test_time_learner.h"

using namespace ttvla;
using namespace ttvla::learner;

namespace {

policy::CompactVla tiny_base() { return ttvla::testing::small_vla(2); }

TestTimeLearnerConfig tiny_config() {
  TestTimeLearnerConfig c;
  c.lora.config.rank = 4;
  c.ppo.adam.lr = 1e-2f;
  return c;
}

// Feeds steps [0, steps) of an episode (observation, action, progress p_t = t / steps), plus the
// final observation's progress, and collects the adapters.
std::vector<AdapterUpdate> feed(TestTimeLearner& learner, uint64_t episode, int steps) {
  std::vector<uint8_t> frame(16 * 12 * 3);
  std::array<float, 8> proprio{0.1f, 0, 0.2f, 1, 0, 0, 0, 0.04f};
  const std::vector<int32_t> instruction = learner.model().tokenizer.encode("put the cup on the plate");
  std::vector<AdapterUpdate> out;
  for (int t = 0; t <= steps; ++t) {
    for (size_t i = 0; i < frame.size(); ++i) frame[i] = static_cast<uint8_t>((i * 13 + t * 7) % 256);
    EXPECT_EQ(learner.add_observation(episode, t, {frame.data(), 16, 12, proprio.data(), &instruction}),
              Verdict::accepted);
    if (t < steps) {
      ActionPart a{episode, static_cast<uint32_t>(t), std::vector<uint8_t>(7, static_cast<uint8_t>(40 + t)), -30.0, 0};
      EXPECT_EQ(learner.add_action(a), Verdict::accepted);
    }
    EXPECT_EQ(learner.add_progress({episode, static_cast<uint32_t>(t), double(t % 5) / 5.0}), Verdict::accepted);
    learner.update(out);
  }
  return out;
}

}  // namespace

TEST(TestTimeLearner, OneUpdatePerKTransitionsWithVersionsAndAfterStep) {
  TestTimeLearner learner(tiny_base(), tiny_config());
  learner.begin_episode(7, 24, false);
  const auto updates = feed(learner, 7, 24);
  ASSERT_EQ(updates.size(), 3u);
  for (size_t i = 0; i < updates.size(); ++i) {
    EXPECT_EQ(updates[i].version, i + 1);
    EXPECT_EQ(updates[i].episode_id, 7u);
    EXPECT_EQ(updates[i].after_step, 8 * (i + 1) - 1);
    EXPECT_TRUE(updates[i].stats.applied) << updates[i].stats.skipped;
    EXPECT_EQ(updates[i].adapter.metadata.at("base_model_id"), learner.base_model_id());
  }
  EXPECT_NE(updates[0].adapter.tensors.at("head.lora_B").data, updates[2].adapter.tensors.at("head.lora_B").data);
}

TEST(TestTimeLearner, IdenticalInputGivesIdenticalAdapters) {
  TestTimeLearner a(tiny_base(), tiny_config()), b(tiny_base(), tiny_config());
  a.begin_episode(1, 16, false);
  b.begin_episode(1, 16, false);
  const auto ua = feed(a, 1, 16), ub = feed(b, 1, 16);
  ASSERT_EQ(ua.size(), ub.size());
  for (size_t i = 0; i < ua.size(); ++i)
    for (const auto& [name, t] : ua[i].adapter.tensors) EXPECT_EQ(ub[i].adapter.tensors.at(name).data, t.data) << name;
}

TEST(TestTimeLearner, EpisodeStartReturnsToTheInitialAdapterUnlessContinual) {
  TestTimeLearner learner(tiny_base(), tiny_config());
  const auto initial = learner.model().export_adapter();
  learner.begin_episode(1, 16, false);
  const auto first = feed(learner, 1, 16);
  learner.begin_episode(2, 16, false);
  EXPECT_EQ(learner.version(), 0u);
  EXPECT_EQ(learner.model().export_adapter().tensors.at("fc1.lora_B").data, initial.tensors.at("fc1.lora_B").data);
  // The second episode with the same data learns the same adapters: the optimiser was reset too.
  const auto second = feed(learner, 2, 16);
  EXPECT_EQ(second.back().adapter.tensors.at("head.lora_B").data, first.back().adapter.tensors.at("head.lora_B").data);

  learner.begin_episode(3, 16, /*continual=*/true);
  EXPECT_EQ(learner.version(), 2u);
  const auto third = feed(learner, 3, 16);
  EXPECT_EQ(third.front().version, 3u);
  EXPECT_NE(third.back().adapter.tensors.at("head.lora_B").data, first.back().adapter.tensors.at("head.lora_B").data);
}

TEST(TestTimeLearner, DataOfOtherEpisodesIsRejectedWithoutRunningTheModel) {
  TestTimeLearner learner(tiny_base(), tiny_config());
  learner.begin_episode(5, 16, false);
  std::vector<uint8_t> frame(16 * 12 * 3, 9);
  std::array<float, 8> proprio{};
  const std::vector<int32_t> instruction = {0};
  EXPECT_EQ(learner.add_observation(4, 0, {frame.data(), 16, 12, proprio.data(), &instruction}),
            Verdict::unknown_episode);
  EXPECT_EQ(learner.add_progress({5, 0, 1.5}), Verdict::invalid_progress);
  EXPECT_EQ(learner.add_progress({5, 0, 0.5}), Verdict::accepted);
  EXPECT_EQ(learner.add_progress({5, 0, 0.5}), Verdict::duplicate);
}

// TTRL's pseudo-labels: candidates come from the policy's distribution, the vote of each
// dimension is its most drawn token, and a candidate's reward is its share of matching dimensions.
TEST(Ttrl, CandidatesVoteAndAreRewardedByAgreement) {
  policy::Matrix log_probs = policy::Matrix::Constant(1, 7 * 256, -1e9f);
  for (int d = 0; d < 7; ++d) {  // dimension d: token 10 + d with 0.75, token 200 with 0.25
    log_probs(0, d * 256 + 10 + d) = std::log(0.75f);
    log_probs(0, d * 256 + 200) = std::log(0.25f);
  }
  Transition t;
  t.episode_id = 3, t.step = 5, t.observation = 11, t.tokens.assign(7, 0), t.reward = 0.9;
  Rng rng(1);
  const std::vector<Transition> c = ttrl_candidates({t}, log_probs, 64, rng);
  ASSERT_EQ(c.size(), 64u);
  int at_vote = 0;
  for (const Transition& x : c) {
    EXPECT_EQ(x.observation, 11u);
    EXPECT_EQ(x.step, 5u);
    int matches = 0;
    for (int d = 0; d < 7; ++d) {
      EXPECT_TRUE(x.tokens[d] == 10 + d || x.tokens[d] == 200) << int(x.tokens[d]);
      matches += x.tokens[d] == 10 + d;  // with 64 draws the vote is the 0.75 token
      at_vote += x.tokens[d] == 10 + d;
    }
    EXPECT_DOUBLE_EQ(x.reward, matches / 7.0);
    EXPECT_NEAR(x.logp_old, matches * std::log(0.75) + (7 - matches) * std::log(0.25), 1e-5);
  }
  EXPECT_NEAR(at_vote / (64.0 * 7), 0.75, 0.06);
}

// Driven like TT-VLA but with TTRL's rewards, every step: the progress values play no part, and
// two learners with the same input still agree bit for bit.
TEST(Ttrl, LearnerUpdatesEveryStepWithoutProgressAndIsDeterministic) {
  TestTimeLearnerConfig c = tiny_config();
  c.buffer.batch_size = 1;
  c.ttrl_candidates = 8;
  TestTimeLearner a(tiny_base(), c), b(tiny_base(), c);
  a.begin_episode(4, 6, false);
  b.begin_episode(4, 6, false);
  const auto ua = feed(a, 4, 6), ub = feed(b, 4, 6);
  ASSERT_EQ(ua.size(), 6u);
  for (size_t i = 0; i < ua.size(); ++i) {
    EXPECT_TRUE(ua[i].stats.applied) << ua[i].stats.skipped;
    EXPECT_EQ(ua[i].stats.advantage.size(), 8);  // one per candidate
    EXPECT_GE(ua[i].stats.advantage.minCoeff(), 0.0);
    EXPECT_LE(ua[i].stats.advantage.maxCoeff(), 1.0);
    for (const auto& [name, t] : ua[i].adapter.tensors) EXPECT_EQ(ub[i].adapter.tensors.at(name).data, t.data) << name;
  }
  c.ppo.advantage = AdvantageMode::gae;
  EXPECT_THROW(TestTimeLearner(tiny_base(), c), std::invalid_argument);
}
