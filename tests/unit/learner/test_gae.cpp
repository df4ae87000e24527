// Truncated GAE and TT-VLA's one-step advantage.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "ttvla/common/rng.h"
#include "ttvla/learner/gae.h"

using ttvla::learner::gae_advantages;
using ttvla::learner::GaeConfig;
using Vec = Eigen::VectorXd;

namespace {

Vec random(ttvla::Rng& rng, int n) {
  Vec v(n);
  for (int i = 0; i < n; ++i) v[i] = rng.normal(0.0, 0.1);
  return v;
}

// The definition, term by term.
Vec brute_force(const Vec& r, const Vec& v, double gamma, double lambda, int horizon) {
  const int T = static_cast<int>(r.size());
  Vec adv = Vec::Zero(T);
  for (int t = 0; t < T; ++t)
    for (int k = 0; k < horizon && t + k < T; ++k)
      adv[t] += std::pow(gamma * lambda, k) * (r[t + k] + gamma * v[t + k + 1] - v[t + k]);
  return adv;
}

}  // namespace

TEST(Gae, TtVlaAdvantageIsTheReward) {
  ttvla::Rng rng(1);
  const Vec r = random(rng, 20);
  const Vec adv = gae_advantages(r, GaeConfig{0.0, 0.0, 8});
  for (int t = 0; t < 20; ++t) EXPECT_EQ(adv[t], r[t]);
}

TEST(Gae, ZeroGammaLambdaWithValuesIsTheOneStepResidual) {
  ttvla::Rng rng(2);
  const Vec r = random(rng, 10), v = random(rng, 11);
  const Vec adv = gae_advantages(r, v, GaeConfig{0.0, 0.0, 8});
  for (int t = 0; t < 10; ++t) EXPECT_DOUBLE_EQ(adv[t], r[t] - v[t]);
}

TEST(Gae, TruncatedMatchesTheDefinition) {
  ttvla::Rng rng(3);
  for (int horizon : {1, 3, 8, 40}) {
    const Vec r = random(rng, 16), v = random(rng, 17);
    const Vec adv = gae_advantages(r, v, GaeConfig{0.99, 0.95, horizon});
    const Vec ref = brute_force(r, v, 0.99, 0.95, horizon);
    for (int t = 0; t < 16; ++t) EXPECT_NEAR(adv[t], ref[t], 1e-14) << "horizon " << horizon << " t " << t;
  }
}

TEST(Gae, UntruncatedEqualsAHorizonLongerThanTheData) {
  ttvla::Rng rng(4);
  const Vec r = random(rng, 12), v = random(rng, 13);
  const Vec a = gae_advantages(r, v, GaeConfig{0.9, 0.8, 0});
  const Vec b = gae_advantages(r, v, GaeConfig{0.9, 0.8, 100});
  for (int t = 0; t < 12; ++t) EXPECT_NEAR(a[t], b[t], 1e-14);
}

TEST(Gae, ValueFreeWithoutDiscountSumsTheNextRewards) {
  const Vec r = Vec::LinSpaced(6, 1.0, 6.0);  // 1..6
  const Vec adv = gae_advantages(r, GaeConfig{1.0, 1.0, 3});
  const double expected[] = {6, 9, 12, 15, 11, 6};
  for (int t = 0; t < 6; ++t) EXPECT_DOUBLE_EQ(adv[t], expected[t]);
}

TEST(Gae, RejectsBadInput) {
  const Vec r = Vec::Zero(4);
  EXPECT_THROW(gae_advantages(r, Vec::Zero(4), GaeConfig{}), std::invalid_argument);
  EXPECT_THROW(gae_advantages(r, GaeConfig{1.5, 0.9, 8}), std::invalid_argument);
  Vec nan = r;
  nan[2] = std::nan("");
  EXPECT_THROW(gae_advantages(nan, GaeConfig{}), std::invalid_argument);
}
