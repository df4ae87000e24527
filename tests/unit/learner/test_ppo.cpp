// Value-free PPO objective: the loss, the autograd subgradient on each branch of the clip, the
// statistics, finite differences, and input validation.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "ttvla/common/rng.h"
#include "ttvla/learner/ppo.h"

using ttvla::learner::ppo_clip_objective;
using Vec = Eigen::VectorXd;

namespace {

Vec vec(std::initializer_list<double> v) {
  Vec out(static_cast<Eigen::Index>(v.size()));
  Eigen::Index i = 0;
  for (double x : v) out[i++] = x;
  return out;
}

}  // namespace

TEST(Ppo, RatioOneIsTheAdvantageWeightedLogLikelihood) {
  // The first update after sampling: ratio = 1, loss = -mean(adv), d loss / d logp = -adv / n.
  const Vec logp = vec({-40.0, -41.5, -39.25});
  const Vec adv = vec({0.02, -0.01, 0.05});
  const auto r = ppo_clip_objective(logp, logp, adv, 0.2);
  EXPECT_DOUBLE_EQ(r.loss, -(0.02 - 0.01 + 0.05) / 3.0);
  for (int i = 0; i < 3; ++i) {
    EXPECT_DOUBLE_EQ(r.ratio[i], 1.0);
    EXPECT_DOUBLE_EQ(r.dloss_dlogp[i], -adv[i] / 3.0);
  }
  EXPECT_EQ(r.clipped_fraction, 0.0);
  EXPECT_EQ(r.inactive_fraction, 0.0);
  EXPECT_EQ(r.ratio_min, 1.0);
  EXPECT_EQ(r.ratio_max, 1.0);
  EXPECT_EQ(r.approx_kl, 0.0);
}

TEST(Ppo, ClipRemovesTheGradientOnlyWhereTheClippedBranchIsChosen) {
  const double up = std::log(1.5), down = std::log(0.5);
  const Vec logp_old = Vec::Zero(4);
  const Vec logp_new = vec({up, up, down, down});
  const Vec adv = vec({1.0, -1.0, 1.0, -1.0});
  const auto r = ppo_clip_objective(logp_new, logp_old, adv, 0.2);
  // min(1.5, 1.2) + min(-1.5, -1.2) + min(0.5, 0.8) + min(-0.5, -0.8) = -0.6
  EXPECT_NEAR(r.loss, 0.6 / 4.0, 1e-12);
  EXPECT_EQ(r.dloss_dlogp[0], 0.0);                  // ratio above 1 + eps, adv > 0: clipped
  EXPECT_NEAR(r.dloss_dlogp[1], 1.5 / 4.0, 1e-12);   // adv < 0: the unclipped branch is smaller
  EXPECT_NEAR(r.dloss_dlogp[2], -0.5 / 4.0, 1e-12);  // below 1 - eps, adv > 0: unclipped is smaller
  EXPECT_EQ(r.dloss_dlogp[3], 0.0);                  // below 1 - eps, adv < 0: clipped
  EXPECT_EQ(r.clipped_fraction, 1.0);
  EXPECT_EQ(r.inactive_fraction, 0.5);
  EXPECT_NEAR(r.ratio_min, 0.5, 1e-12);
  EXPECT_NEAR(r.ratio_max, 1.5, 1e-12);
  EXPECT_NEAR(r.ratio_mean, 1.0, 1e-12);
  EXPECT_GT(r.approx_kl, 0.0);
}

TEST(Ppo, GradientMatchesFiniteDifferences) {
  ttvla::Rng rng(7);
  const int n = 16;
  Vec logp_old(n), logp_new(n), adv(n);
  for (int i = 0; i < n; ++i) {
    logp_old[i] = rng.uniform(-60.0, -30.0);
    logp_new[i] = logp_old[i] + rng.uniform(-0.5, 0.5);  // ratios on both sides of the clip range
    adv[i] = rng.normal(0.0, 0.05);
  }
  const auto r = ppo_clip_objective(logp_new, logp_old, adv, 0.2);
  const double h = 1e-6;
  for (int i = 0; i < n; ++i) {
    const double ratio = r.ratio[i];
    if (std::abs(ratio - 0.8) < 1e-3 || std::abs(ratio - 1.2) < 1e-3) continue;  // at a kink
    Vec plus = logp_new, minus = logp_new;
    plus[i] += h;
    minus[i] -= h;
    const double fd = (ppo_clip_objective(plus, logp_old, adv, 0.2).loss -
                       ppo_clip_objective(minus, logp_old, adv, 0.2).loss) / (2 * h);
    EXPECT_NEAR(r.dloss_dlogp[i], fd, 1e-8) << "sample " << i << " ratio " << ratio;
  }
}

TEST(Ppo, RatioIsComputedFromTheDifferenceInDouble) {
  // logp ~ -50 with a difference of 1e-7: a float subtraction would lose it.
  const Vec logp_old = vec({-50.0});
  const Vec logp_new = vec({-50.0 + 1e-7});
  const auto r = ppo_clip_objective(logp_new, logp_old, vec({1.0}), 0.2);
  EXPECT_NEAR(r.ratio[0] - 1.0, 1e-7, 1e-12);
}

TEST(Ppo, RejectsBadInput) {
  const Vec a = Vec::Zero(3), b = Vec::Zero(2);
  EXPECT_THROW(ppo_clip_objective(Vec(), Vec(), Vec(), 0.2), std::invalid_argument);
  EXPECT_THROW(ppo_clip_objective(a, b, a, 0.2), std::invalid_argument);
  EXPECT_THROW(ppo_clip_objective(a, a, a, 0.0), std::invalid_argument);
  EXPECT_THROW(ppo_clip_objective(a, a, a, 1.0), std::invalid_argument);
  Vec nan = a;
  nan[1] = std::nan("");
  EXPECT_THROW(ppo_clip_objective(nan, a, a, 0.2), std::invalid_argument);
  EXPECT_THROW(ppo_clip_objective(a, a, nan, 0.2), std::invalid_argument);
}
