// Adaptation's positive controls and diagnostics, in process: a reward that depends only on one
// action dimension must move that dimension's probability mass the way the reward says, through
// TestTimeLearner at the shipped defaults (the gradient's sign and the plumbing end to end); the
// deployment learner's replay advantages and guard; the policy-shift figures.
#include <gtest/gtest.h>

#include <cmath>

#include "../../support/small_vla.h"

#include "ttvla/learner/deployment.h"
#include "ttvla/learner/policy_shift.h"
#include "ttvla/learner/test_time_learner.h"
#include "ttvla/policy/actor.h"

using namespace ttvla;
using namespace ttvla::learner;

namespace {

constexpr int kDim = 0;  // the dimension the reward looks at (dx)

// A few fixed observations of the shipped policy's input size, and the shipped policy.
struct Scene {
  policy::CompactVla base = policy::CompactVla::load(policy::default_model_path());
  std::vector<std::vector<uint8_t>> frames;
  std::vector<std::array<float, 8>> proprio;
  std::vector<int32_t> instruction = base.tokenizer.encode("put the carrot on the plate");
  Scene() {
    for (int k = 0; k < 4; ++k) {
      std::vector<uint8_t> f(128 * 96 * 3);
      for (size_t i = 0; i < f.size(); ++i) f[i] = static_cast<uint8_t>((i * (7 + k) + (i / 384) * 3) % 256);
      frames.push_back(std::move(f));
      proprio.push_back({0.25f + 0.02f * k, -0.03f * k, 0.12f, 0, 1, 0, 0, 0.035f});
    }
  }
  policy::VlaInput input(int k) const {
    return {frames[static_cast<size_t>(k)].data(), 128, 96, proprio[static_cast<size_t>(k)].data(), &instruction};
  }
  // The upper half of kDim's distribution: tokens from the base policy's median at these
  // observations up (the policy's dx bins are far from uniform: its mass sits on few of them).
  int upper = 0;
};

// kDim's distribution under `model`, averaged over the scene's observations.
Eigen::VectorXd mean_distribution(const policy::CompactVla& model, const struct Scene& s) {
  policy::VlaWorkspace ws;
  Eigen::VectorXd p = Eigen::VectorXd::Zero(256);
  for (int k = 0; k < 4; ++k) {
    model.forward({s.input(k)}, ws);
    p += ws.log_probs.row(0).segment(kDim * 256, 256).array().exp().cast<double>().matrix().transpose() / 4;
  }
  return p;
}

const Scene& scene() {
  static const Scene s = [] {
    Scene made;
    const Eigen::VectorXd p = mean_distribution(made.base, made);
    double cdf = 0;
    while (made.upper < 255 && (cdf += p[made.upper]) < 0.5) ++made.upper;
    return made;
  }();
  return s;
}

// The mass of kDim's upper half under `model`, averaged over the scene's observations.
double upper_mass(const policy::CompactVla& model) { return mean_distribution(model, scene()).tail(256 - scene().upper).sum(); }

// Steps of one long episode: at even step t the learner's current policy samples an action at a
// fixed observation, and the progress pair (p_t, p_(t+1)) = (0.5, 0.5 +- 0.5 * sign) makes
// r_t = +0.5 when kDim's token lies in the upper half (-0.5 otherwise; `sign` flips it). Odd
// steps carry no action: their transitions are given up, so each reward is set freely.
// Returns the adapters published.
std::vector<AdapterUpdate> run_upper_half_control(TestTimeLearner& learner, int updates, double sign) {
  learner.begin_episode(1, 0, false);
  Rng rng(7);
  policy::VlaWorkspace ws;
  policy::TokenMatrix tokens;
  policy::Vector logp;
  std::vector<AdapterUpdate> out;
  for (uint32_t t = 0; static_cast<int>(out.size()) < updates; t += 2) {
    const int k = static_cast<int>((t / 2) % 4);
    learner.model().forward({scene().input(k)}, ws);
    policy::sample_tokens(ws.logits, policy::ActionTokenizer::kDims, 1.0f, false, rng, tokens, &logp);
    const bool upper = tokens(0, kDim) >= scene().upper;
    std::vector<uint8_t> action(7);
    for (int d = 0; d < 7; ++d) action[static_cast<size_t>(d)] = static_cast<uint8_t>(tokens(0, d));
    EXPECT_EQ(learner.add_observation(1, t, scene().input(k)), Verdict::accepted);
    EXPECT_EQ(learner.add_action({1, t, action, logp[0], learner.version()}), Verdict::accepted);
    EXPECT_EQ(learner.add_progress({1, t, 0.5}), Verdict::accepted);
    EXPECT_EQ(learner.add_progress({1, t + 1, 0.5 + 0.5 * sign * (upper ? 1.0 : -1.0)}), Verdict::accepted);
    learner.update(out);
  }
  return out;
}

}  // namespace

// The shipped defaults (K 8, lr 1e-4, one epoch, eps 0.2, LoRA r 32 / alpha 16 on fc1, fc2 and
// head): 60 updates (480 rewarded actions) raise the mass on the rewarded half by more than 0.15;
// the flipped reward lowers it by as much. Measured: 0.48 -> see docs/ADAPTATION.md.
TEST(AdaptationControl, UpperHalfRewardMovesTheMassTheWayTheRewardSays) {
  const double before = upper_mass(scene().base);
  for (const double sign : {1.0, -1.0}) {
    TestTimeLearner learner(scene().base, TestTimeLearnerConfig{});
    const auto updates = run_upper_half_control(learner, 60, sign);
    for (const auto& u : updates) ASSERT_TRUE(u.stats.applied) << u.stats.skipped;
    const double after = upper_mass(learner.model());
    std::printf("sign %+.0f: upper-half mass %.3f -> %.3f, kl_to_base %.4f nats, adapter norm %.4f\n", sign, before,
                after, updates.back().shift.kl_to_base, updates.back().shift.adapter_norm);
    if (sign > 0)
      EXPECT_GT(after, before + 0.15);
    else
      EXPECT_LT(after, before - 0.15);
    EXPECT_GT(updates.back().shift.kl_to_base, 0.0);
    EXPECT_GT(updates.back().shift.adapter_norm, 0.0);
  }
}

// The Tent-style baseline: whatever the reward, its updates make the action distributions at the
// observations sharper (the entropy the diagnostics report falls).
TEST(AdaptationControl, EntropyMinimisationSharpensTheActionDistributions) {
  TestTimeLearnerConfig c;
  c.entropy_minimisation = true;
  TestTimeLearner learner(scene().base, c);
  const auto updates = run_upper_half_control(learner, 20, 1.0);
  double first = 0, last = 0;
  for (int d = 0; d < kActionDims; ++d) first += updates.front().shift.entropy[d], last += updates.back().shift.entropy[d];
  std::printf("entropy minimisation: summed entropy %.3f -> %.3f nats after 20 updates\n", first, last);
  for (const auto& u : updates) ASSERT_TRUE(u.stats.applied) << u.stats.skipped;
  EXPECT_LT(last, first - 0.1);
}

TEST(PolicyShift, KlIsZeroForTheSameDistributionAndMatchesAHandComputedCase) {
  policy::Matrix a = policy::Matrix::Constant(2, 7 * 256, std::log(1.0f / 256));
  EXPECT_NEAR(mean_grouped_kl(a, a), 0.0, 1e-9);
  policy::Matrix b = a;
  // dimension 3 of row 0: p = (0.5, 0.5 / 255, ...) against uniform q
  b.row(0).segment(3 * 256, 256).setConstant(std::log(0.5f / 255));
  b(0, 3 * 256) = std::log(0.5f);
  const double p_rest = 0.5 / 255, kl = 0.5 * std::log(0.5 * 256) + 0.5 * std::log(p_rest * 256);
  EXPECT_NEAR(mean_grouped_kl(b, a), kl / 2, 1e-5);  // mean over the two rows
  const auto h = mean_group_entropy(a);
  for (double v : h) EXPECT_NEAR(v, std::log(256.0), 1e-4);
}

TEST(PolicyShift, AdapterNormIsZeroForTheBaseAdapterAndScaleTimesFrobeniusOtherwise) {
  policy::CompactVla m = ttvla::testing::small_vla(3);
  Rng rng(1);
  policy::LoraTargets targets;
  targets.config.rank = 2, targets.config.alpha = 4;
  targets.layers = {"head"};
  m.attach_lora(targets, rng);
  EXPECT_EQ(adapter_norm(m), 0.0);  // B = 0
  m.head.B.setConstant(0.1f);
  const double expected = 2.0 * (m.head.B * m.head.A).norm();
  EXPECT_NEAR(adapter_norm(m), expected, 1e-4 * expected);
}

namespace {

ReplayEpisode episode_with(uint64_t id, std::vector<double> progress) {
  ReplayEpisode e;
  e.episode_id = id;
  const Eigen::Index n = static_cast<Eigen::Index>(progress.size()) - 1;
  e.features = policy::Matrix::Zero(n, 3);
  e.tokens = policy::TokenMatrix::Zero(n, 7);
  e.logp_old = Eigen::VectorXd::Constant(n, -30.0);
  e.progress = std::move(progress);
  return e;
}

}  // namespace

// to-go: each step's progress still to come against the replay's mean at that step, over the
// replay's spread; episode: the whole return, the same at every step.
TEST(EpisodeReplay, AdvantagesCompareEachStepWithTheReplaysMean) {
  DeployConfig c;
  c.credit = Credit::to_go;
  EpisodeReplay replay(c);
  replay.add(episode_with(1, {0.0, 0.5, 1.0}));  // to go: 1.0, 0.5
  replay.add(episode_with(2, {0.0, 0.5, 0.5}));  // to go: 0.5, 0.0
  // centred: +0.25, +0.25 and -0.25, -0.25; spread 0.25
  for (Eigen::Index t = 0; t < 2; ++t) {
    EXPECT_NEAR(replay.episodes()[0].advantage[t], 1.0, 1e-9);
    EXPECT_NEAR(replay.episodes()[1].advantage[t], -1.0, 1e-9);
  }
  c.credit = Credit::episode;
  EpisodeReplay whole(c);
  whole.add(episode_with(1, {0.0, 0.9, 0.2}));  // return 0.2
  whole.add(episode_with(2, {0.0, 0.0, 0.6}));  // return 0.6
  EXPECT_NEAR(whole.episodes()[0].advantage[1], -1.0, 1e-9);
  EXPECT_NEAR(whole.episodes()[1].advantage[0], 1.0, 1e-9);
  c.credit = Credit::step;
  EpisodeReplay step(c);
  step.add(episode_with(1, {0.0, 0.4, 0.4}));  // r: 0.4, 0.0
  step.add(episode_with(2, {0.0, 0.0, 0.2}));  // r: 0.0, 0.2; centred +-0.2, +-0.1; spread sqrt(0.025)
  EXPECT_NEAR(step.episodes()[0].advantage[0], 0.2 / std::sqrt(0.025), 1e-9);
  EXPECT_NEAR(step.episodes()[1].advantage[1], 0.1 / std::sqrt(0.025), 1e-9);
  c.replay_episodes = 1;
  EpisodeReplay one(c);
  one.add(episode_with(1, {0.0, 1.0}));
  one.add(episode_with(2, {0.0, 0.5}));
  EXPECT_EQ(one.episodes().size(), 1u);
  EXPECT_EQ(one.transitions(), 1u);
  EXPECT_EQ(one.episodes()[0].advantage[0], 0.0);  // alone in its group
}

TEST(DeployGuard, MeasuresTheBaseThenTrustsGoodWindowsAndRollsBackBadOnes) {
  DeployConfig c;
  c.warmup_episodes = 2, c.guard_window = 3, c.guard_margin = 0.1, c.guard_z = 0;  // the margin alone
  DeployGuard g(c);
  using D = DeployGuard::Decision;
  EXPECT_EQ(g.after_episode(0.5), D::warm_up);
  EXPECT_EQ(g.after_episode(0.3), D::warm_up);
  EXPECT_NEAR(g.base_mean(), 0.4, 1e-12);
  EXPECT_TRUE(g.learning());
  EXPECT_EQ(g.after_episode(0.5), D::keep);  // window not full
  EXPECT_EQ(g.after_episode(0.4), D::keep);
  EXPECT_EQ(g.after_episode(0.6), D::trust);     // window mean 0.5 >= the base's 0.4
  EXPECT_EQ(g.after_episode(0.0), D::keep);      // 0.333: below the base, within the margin
  EXPECT_EQ(g.after_episode(0.0), D::roll_back); // 0.2 < 0.4 - 0.1
  EXPECT_EQ(g.rollbacks(), 1);
  EXPECT_NE(g.reason().find("below the base policy's 0.400"), std::string::npos) << g.reason();
  EXPECT_EQ(g.after_episode(0.0), D::keep);      // the window starts again after a rollback

  // With the standard-error rule, the same window is within chance of the noisy base: kept.
  c.guard_z = 2.5;
  DeployGuard noisy(c);
  for (double r : {0.5, 0.3, 0.5, 0.4, 0.6, 0.0}) noisy.after_episode(r);
  EXPECT_EQ(noisy.after_episode(0.0), D::keep);
  EXPECT_EQ(noisy.rollbacks(), 0);
}

namespace {

// Deploy-mode episodes of `horizon` steps at the scene's observations: the learner's current
// policy samples each action, and progress rises by 1 / horizon at each step whose kDim token is
// in the upper half (`sign` < 0: in the lower half). `returns` (optional) overrides each
// episode's progress curve with a straight line to that return. Returns every update.
std::vector<AdapterUpdate> run_deploy_episodes(TestTimeLearner& learner, int episodes, uint32_t horizon, double sign,
                                               const std::vector<double>* returns = nullptr) {
  Rng rng(11);
  policy::VlaWorkspace ws;
  policy::TokenMatrix tokens;
  policy::Vector logp;
  std::vector<AdapterUpdate> out;
  for (int e = 0; e < episodes; ++e) {
    const uint64_t id = 100 + static_cast<uint64_t>(e);
    learner.begin_episode(id, horizon, /*continual=*/e > 0);
    double p = 0;
    for (uint32_t t = 0; t <= horizon; ++t) {
      const int k = static_cast<int>(t % 4);
      EXPECT_EQ(learner.add_observation(id, t, scene().input(k)), Verdict::accepted);
      EXPECT_EQ(learner.add_progress({id, t, p}), Verdict::accepted);
      if (t == horizon) break;
      learner.model().forward({scene().input(k)}, ws);
      policy::sample_tokens(ws.logits, policy::ActionTokenizer::kDims, 1.0f, false, rng, tokens, &logp);
      std::vector<uint8_t> action(7);
      for (int d = 0; d < 7; ++d) action[static_cast<size_t>(d)] = static_cast<uint8_t>(tokens(0, d));
      const bool rewarded = (tokens(0, kDim) >= scene().upper) == (sign > 0);
      if (returns)
        p = (*returns)[static_cast<size_t>(e)] * (t + 1) / horizon;
      else if (rewarded)
        p += 1.0 / horizon;
      EXPECT_EQ(learner.add_action({id, t, action, logp[0], learner.version()}), Verdict::accepted);
      learner.update(out);
    }
    learner.update(out);
  }
  return out;
}

TestTimeLearnerConfig deploy_config() {
  TestTimeLearnerConfig c;
  c.mode = LearnerMode::deploy;  // lr 3e-4, its default
  c.deploy.warmup_episodes = 2;
  return c;
}

}  // namespace

// The deployment learner on the same control: each step of an episode earns progress when kDim's
// token lies in the rewarded half. 40 episodes of 16 steps (2 updates each) at its defaults but
// a warm-up of 2 episodes move the mass by more than 0.15 either way.
TEST(AdaptationControl, DeployLearnerFollowsTheRewardAcrossEpisodes) {
  const double before = upper_mass(scene().base);
  for (const double sign : {1.0, -1.0}) {
    TestTimeLearner learner(scene().base, deploy_config());
    const auto updates = run_deploy_episodes(learner, 40, 16, sign);
    ASSERT_EQ(updates.size(), 80u);
    const double after = upper_mass(learner.model());
    std::printf("deploy, sign %+.0f: upper-half mass %.3f -> %.3f, kl_to_base %.3f nats, rollbacks %d\n", sign, before,
                after, updates.back().shift.kl_to_base, learner.guard().rollbacks());
    if (sign > 0)
      EXPECT_GT(after, before + 0.15);
    else
      EXPECT_LT(after, before - 0.15);
  }
}

// Episodes after the warm-up that return far less than the base policy's: the guard rolls the
// adapter back to the last trusted one (the base here), says why, and publishes it unchanged.
TEST(DeployGuard, AHarmfulAdapterIsRolledBack) {
  TestTimeLearnerConfig c = deploy_config();
  c.deploy.guard_window = 3;
  TestTimeLearner learner(scene().base, c);
  const auto initial = learner.model().export_adapter();
  const std::vector<double> returns = {0.8, 0.8, 0.1, 0.1, 0.1};
  const auto updates = run_deploy_episodes(learner, 5, 16, 1.0, &returns);
  ASSERT_EQ(updates.size(), 10u);
  EXPECT_NE(updates[1].guard.find("warm-up"), std::string::npos) << updates[1].guard;
  EXPECT_TRUE(updates[5].stats.applied) << updates[5].stats.skipped;  // learning after the warm-up
  EXPECT_NE(updates[7].adapter.tensors.at("head.lora_B").data, initial.tensors.at("head.lora_B").data);
  const AdapterUpdate& last = updates.back();
  EXPECT_NE(last.guard.find("rolled back"), std::string::npos) << last.guard;
  EXPECT_NE(last.guard.find("below the base policy's 0.800"), std::string::npos) << last.guard;
  EXPECT_FALSE(last.stats.applied);
  EXPECT_EQ(last.adapter.tensors.at("head.lora_B").data, initial.tensors.at("head.lora_B").data);
  EXPECT_EQ(learner.guard().rollbacks(), 1);
}
