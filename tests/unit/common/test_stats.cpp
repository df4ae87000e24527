// Success-rate statistics against values computed by hand / with scipy.stats.
#include <gtest/gtest.h>

#include "ttvla/common/stats.h"

using namespace ttvla::stats;

TEST(Stats, WilsonIntervalMatchesTheClosedForm) {
  const auto [lo, hi] = wilson_interval(8, 10);  // statsmodels proportion_confint(8, 10, method="wilson")
  EXPECT_NEAR(lo, 0.4901625, 1e-6);
  EXPECT_NEAR(hi, 0.9433178, 1e-6);
  const auto [lo0, hi0] = wilson_interval(0, 40);
  EXPECT_EQ(lo0, 0.0);
  EXPECT_NEAR(hi0, 0.0876216, 1e-6);
  EXPECT_EQ(wilson_interval(0, 0), std::make_pair(0.0, 1.0));
}

TEST(Stats, McNemarExactIsTheTwoSidedBinomialTest) {
  EXPECT_DOUBLE_EQ(mcnemar_exact_p(0, 0), 1.0);
  EXPECT_NEAR(mcnemar_exact_p(1, 9), 0.021484375, 1e-12);  // scipy.stats.binomtest(1, 10).pvalue
  EXPECT_NEAR(mcnemar_exact_p(9, 1), 0.021484375, 1e-12);
  EXPECT_DOUBLE_EQ(mcnemar_exact_p(5, 5), 1.0);
  EXPECT_NEAR(mcnemar_exact_p(100, 140), 0.011664092317677663, 1e-9);  // exact, with math.comb
}

TEST(Stats, PairedDifferenceCountsDiscordantPairs) {
  const PairedDifference d = paired_difference({1, 0, 0, 1, 0}, {1, 1, 1, 0, 0});
  EXPECT_DOUBLE_EQ(d.mean, 0.2);
  EXPECT_EQ(d.only_first, 1);
  EXPECT_EQ(d.only_second, 2);
  EXPECT_LT(d.low, d.mean);
  EXPECT_GT(d.high, d.mean);
  EXPECT_THROW(paired_difference({1}, {1, 0}), std::invalid_argument);
}

TEST(Stats, PercentileMatchesNumpyLinear) {
  EXPECT_DOUBLE_EQ(percentile({1, 2, 3, 4}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(percentile({4, 1, 3, 2}, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(percentile({4, 1, 3, 2}, 1.0), 4.0);
  // numpy.percentile(np.arange(101), 1) == 1.0; of arange(11), 99 -> 9.9
  std::vector<double> v(101);
  for (int i = 0; i <= 100; ++i) v[i] = i;
  EXPECT_NEAR(percentile(v, 0.01), 1.0, 1e-12);
  std::vector<double> w(11);
  for (int i = 0; i <= 10; ++i) w[i] = i;
  EXPECT_NEAR(percentile(w, 0.99), 9.9, 1e-12);
  EXPECT_THROW(percentile({}, 0.5), std::invalid_argument);
  EXPECT_THROW(percentile({1.0}, 1.5), std::invalid_argument);
}
