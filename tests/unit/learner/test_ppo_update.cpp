// PpoUpdater on a toy policy (one categorical action, logits are the parameters): the update
// improves the advantaged action, epochs, the GAE option, reset, and the non-finite guard.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "ttvla/learner/ppo_update.h"

using namespace ttvla::learner;

namespace {

// pi(a) = softmax(theta)[a], independent of the observation.
class Categorical : public PpoModel {
 public:
  explicit Categorical(int bins) : theta(bins, 0.0f), grad(bins, 0.0f) {}

  double logp(int a) const {
    double m = -INFINITY, sum = 0.0;
    for (float t : theta) m = std::max(m, static_cast<double>(t));
    for (float t : theta) sum += std::exp(t - m);
    return theta[a] - m - std::log(sum);
  }
  Eigen::VectorXd log_prob(const std::vector<Transition>& batch) override {
    ++forward_calls;
    actions.clear();
    Eigen::VectorXd out(static_cast<Eigen::Index>(batch.size()));
    for (size_t i = 0; i < batch.size(); ++i) {
      actions.push_back(batch[i].tokens.at(0));
      out[static_cast<Eigen::Index>(i)] = poison_logp ? std::nan("") : logp(actions.back());
    }
    return out;
  }
  void backward(const Eigen::VectorXd& g) override {
    std::fill(grad.begin(), grad.end(), 0.0f);
    for (size_t i = 0; i < actions.size(); ++i) {
      for (size_t j = 0; j < theta.size(); ++j) {
        const double p = std::exp(logp(static_cast<int>(j)));
        grad[j] += static_cast<float>(g[static_cast<Eigen::Index>(i)] * ((int(j) == actions[i] ? 1.0 : 0.0) - p));
      }
    }
    if (poison_grad) grad[1] = std::numeric_limits<float>::infinity();
  }
  std::vector<ttvla::policy::ParamRef> trainable() override {
    return {{"theta", theta.data(), grad.data(), theta.size()}};
  }

  std::vector<float> theta, grad;
  std::vector<int> actions;
  bool poison_logp = false, poison_grad = false;
  int forward_calls = 0;
};

std::vector<Transition> batch_for(const Categorical& model, std::vector<int> actions, std::vector<double> rewards) {
  std::vector<Transition> batch;
  for (size_t i = 0; i < actions.size(); ++i) {
    Transition t;
    t.step = static_cast<uint32_t>(i);
    t.tokens = {static_cast<uint8_t>(actions[i])};
    t.logp_old = model.logp(actions[i]);
    t.reward = rewards[i];
    batch.push_back(t);
  }
  return batch;
}

PpoUpdateConfig config(float lr = 0.05f) {
  PpoUpdateConfig c;
  c.adam.lr = lr;
  return c;
}

}  // namespace

TEST(PpoUpdate, RaisesTheProbabilityOfActionsWithPositiveAdvantage) {
  Categorical model(4);
  PpoUpdater updater(model, config());
  const double before2 = model.logp(2), before3 = model.logp(3);
  for (int k = 0; k < 5; ++k) {
    const auto stats = updater.update(batch_for(model, {2, 3, 2, 3}, {0.1, -0.1, 0.1, -0.1}));
    ASSERT_TRUE(stats.applied) << stats.skipped;
    EXPECT_EQ(stats.epochs, 1);
    EXPECT_NEAR(stats.ratio_mean, 1.0, 1e-6);  // logp_old is the current policy
    EXPECT_GT(stats.grad_norm, 0.0);
  }
  EXPECT_EQ(updater.updates(), 5);
  EXPECT_GT(model.logp(2), before2);
  EXPECT_LT(model.logp(3), before3);
}

TEST(PpoUpdate, EpochsReuseTheBatchAndTheClipBitesLater) {
  Categorical model(4);
  PpoUpdateConfig c = config(0.5f);
  c.epochs = 4;
  PpoUpdater updater(model, c);
  const auto stats = updater.update(batch_for(model, {1, 1}, {1.0, 1.0}));
  ASSERT_TRUE(stats.applied);
  EXPECT_EQ(stats.epochs, 4);
  EXPECT_EQ(model.forward_calls, 4);
  EXPECT_EQ(stats.clipped_fraction, 0.0);  // reported for the first epoch
  // After four large steps the ratio of action 1 is beyond 1 + eps.
  EXPECT_GT(std::exp(model.logp(1) - std::log(0.25)), 1.2);
}

TEST(PpoUpdate, GaeAdvantagesAreValueFreeOverTheBatch) {
  Categorical model(3);
  const auto batch = batch_for(model, {0, 1, 2}, {1.0, 2.0, 4.0});
  const Eigen::VectorXd progress = batch_advantages(batch, AdvantageMode::progress, GaeConfig{});
  EXPECT_EQ(progress[2], 4.0);
  const Eigen::VectorXd gae = batch_advantages(batch, AdvantageMode::gae, GaeConfig{1.0, 0.5, 2});
  EXPECT_DOUBLE_EQ(gae[0], 1.0 + 0.5 * 2.0);
  EXPECT_DOUBLE_EQ(gae[1], 2.0 + 0.5 * 4.0);
  EXPECT_DOUBLE_EQ(gae[2], 4.0);
}

TEST(PpoUpdate, CenteredAdvantagesSubtractTheBatchMeanReward) {
  Categorical model(3);
  const auto batch = batch_for(model, {0, 1, 2}, {1.0, 2.0, 6.0});
  const Eigen::VectorXd centered = batch_advantages(batch, AdvantageMode::centered, GaeConfig{});
  EXPECT_DOUBLE_EQ(centered[0], -2.0);
  EXPECT_DOUBLE_EQ(centered[1], -1.0);
  EXPECT_DOUBLE_EQ(centered[2], 3.0);
}

// The control keeps TT-VLA's step sizes and throws away its direction: |adv| = |r|, the sign a
// function of (episode seed, step) alone, both signs common; another seed draws other signs.
TEST(PpoUpdate, RandomSignAdvantagesKeepTheMagnitudesAndRepeat) {
  Categorical model(2);
  std::vector<int> actions(64, 0);
  std::vector<double> rewards(64);
  for (size_t i = 0; i < rewards.size(); ++i) rewards[i] = 0.01 * static_cast<double>(i + 1);
  const auto batch = batch_for(model, actions, rewards);
  const Eigen::VectorXd a = batch_advantages(batch, AdvantageMode::random_sign, GaeConfig{}, 7);
  const Eigen::VectorXd again = batch_advantages(batch, AdvantageMode::random_sign, GaeConfig{}, 7);
  EXPECT_EQ(a, again);
  EXPECT_NE(a, batch_advantages(batch, AdvantageMode::random_sign, GaeConfig{}, 8));
  int negative = 0;
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    EXPECT_DOUBLE_EQ(std::abs(a[i]), rewards[static_cast<size_t>(i)]);
    negative += a[i] < 0;
  }
  EXPECT_GT(negative, 16);
  EXPECT_LT(negative, 48);
}

TEST(PpoUpdate, AdvantageNamesMapToTheirModesAndAnUnknownNameListsTheChoices) {
  for (const auto& [name, mode] : advantage_modes()) EXPECT_EQ(advantage_mode_from_name(name), mode) << name;
  try {
    advantage_mode_from_name("value");
    FAIL() << "no error for an unknown advantage";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("progress, centered, gae, random-sign"), std::string::npos) << e.what();
  }
}

TEST(PpoUpdate, ANonFiniteBatchIsUndoneAndTheAdapterStaysFinite) {
  Categorical model(4);
  PpoUpdater updater(model, config());
  ASSERT_TRUE(updater.update(batch_for(model, {0, 1}, {0.1, -0.1})).applied);
  const std::vector<float> good = model.theta;

  model.poison_logp = true;
  auto stats = updater.update(batch_for(model, {0, 1}, {0.1, -0.1}));
  EXPECT_FALSE(stats.applied);
  EXPECT_NE(stats.skipped.find("not finite"), std::string::npos) << stats.skipped;
  EXPECT_EQ(model.theta, good);

  model.poison_logp = false;
  model.poison_grad = true;
  stats = updater.update(batch_for(model, {0, 1}, {0.1, -0.1}));
  EXPECT_FALSE(stats.applied);
  EXPECT_EQ(stats.skipped, "non-finite gradient");
  EXPECT_EQ(model.theta, good);

  std::vector<Transition> bad = batch_for(model, {0}, {0.0});
  bad[0].reward = std::nan("");
  EXPECT_FALSE(updater.update(bad).applied);
  EXPECT_FALSE(updater.update({}).applied);
  EXPECT_EQ(updater.updates(), 1);
  for (float t : model.theta) EXPECT_TRUE(std::isfinite(t));
}

TEST(PpoUpdate, ResetRestartsTheOptimiser) {
  // Adam's first step moves every parameter with a non-zero gradient by about lr: after a reset
  // the next step is a first step again.
  Categorical a(3), b(3);
  PpoUpdater ua(a, config(0.01f)), ub(b, config(0.01f));
  ASSERT_TRUE(ua.update(batch_for(a, {0}, {1.0})).applied);
  ua.reset();
  EXPECT_EQ(ua.updates(), 0);
  a.theta = b.theta;
  ASSERT_TRUE(ua.update(batch_for(a, {0}, {1.0})).applied);
  ASSERT_TRUE(ub.update(batch_for(b, {0}, {1.0})).applied);
  for (int j = 0; j < 3; ++j) EXPECT_FLOAT_EQ(a.theta[j], b.theta[j]);
}

TEST(PpoUpdate, RejectsABadConfig) {
  Categorical model(2);
  PpoUpdateConfig c = config();
  c.epochs = 0;
  EXPECT_THROW(PpoUpdater(model, c), std::invalid_argument);
  c = config();
  c.clip_eps = 0.0;
  EXPECT_THROW(PpoUpdater(model, c), std::invalid_argument);
}
