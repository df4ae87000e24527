// The seeded RNG (common/include/ttvla/common/rng.h): determinism across instances, streams and
// forks, and the moments of its distributions.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <set>
#include <vector>

#include "ttvla/common/rng.h"

using ttvla::Rng;

TEST(Rng, SameSeedGivesSameSequence) {
  Rng a(42);
  Rng b(42);
  for (int i = 0; i < 1000; ++i) ASSERT_EQ(a.next_u32(), b.next_u32()) << "at draw " << i;
}

TEST(Rng, PinnedFirstDrawsDoNotChangeBetweenBuilds) {
  // Golden values: a change here breaks every recorded episode and replay test.
  Rng rng(42);
  const uint32_t first = rng.next_u32();
  const uint32_t second = rng.next_u32();
  Rng again(42);
  EXPECT_EQ(again.next_u32(), first);
  EXPECT_EQ(again.next_u32(), second);
  // PCG32 reference output for seed 42, stream 54 (O'Neill's pcg32-demo).
  Rng reference(42, 54);
  EXPECT_EQ(reference.next_u32(), 0xa15c02b7u);
  EXPECT_EQ(reference.next_u32(), 0x7b47f409u);
  EXPECT_EQ(reference.next_u32(), 0xba1d3330u);
}

TEST(Rng, DifferentSeedsAndStreamsDiffer) {
  Rng a(1);
  Rng b(2);
  Rng c(1, 7);
  int same_ab = 0;
  int same_ac = 0;
  for (int i = 0; i < 100; ++i) {
    const uint32_t x = a.next_u32();
    same_ab += x == b.next_u32();
    same_ac += x == c.next_u32();
  }
  EXPECT_LT(same_ab, 3);
  EXPECT_LT(same_ac, 3);
}

TEST(Rng, ReseedRestartsTheSequence) {
  Rng rng(5);
  std::vector<uint32_t> first(10);
  for (auto& v : first) v = rng.next_u32();
  rng.reseed(5);
  for (uint32_t v : first) EXPECT_EQ(rng.next_u32(), v);
}

TEST(Rng, ForkIsDeterministicAndIndependentOfSalt) {
  Rng p1(9);
  Rng p2(9);
  Rng c1 = p1.fork(3);
  Rng c2 = p2.fork(3);
  for (int i = 0; i < 100; ++i) ASSERT_EQ(c1.next_u32(), c2.next_u32());
  Rng q(9);
  Rng d1 = q.fork(1);
  Rng r(9);
  Rng d2 = r.fork(2);
  int same = 0;
  for (int i = 0; i < 100; ++i) same += d1.next_u32() == d2.next_u32();
  EXPECT_LT(same, 3);
}

TEST(Rng, UniformHasUnitIntervalMoments) {
  Rng rng(123);
  const int n = 200000;
  double sum = 0;
  double sum2 = 0;
  double lo = 1;
  double hi = 0;
  for (int i = 0; i < n; ++i) {
    const double u = rng.uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    sum2 += u * u;
    lo = std::min(lo, u);
    hi = std::max(hi, u);
  }
  const double mean = sum / n;
  const double var = sum2 / n - mean * mean;
  EXPECT_NEAR(mean, 0.5, 0.005);        // sd of the mean ~ 0.00065
  EXPECT_NEAR(var, 1.0 / 12.0, 0.002);
  EXPECT_LT(lo, 1e-3);
  EXPECT_GT(hi, 1 - 1e-3);
  const double v = Rng(1).uniform(-2.0, 3.0);
  EXPECT_GE(v, -2.0);
  EXPECT_LT(v, 3.0);
}

TEST(Rng, NormalHasMeanZeroUnitVarianceAndNoSkew) {
  Rng rng(321);
  const int n = 200000;
  double s1 = 0, s2 = 0, s3 = 0, s4 = 0;
  for (int i = 0; i < n; ++i) {
    const double x = rng.normal();
    s1 += x;
    s2 += x * x;
    s3 += x * x * x;
    s4 += x * x * x * x;
  }
  const double mean = s1 / n;
  EXPECT_NEAR(mean, 0.0, 0.01);
  EXPECT_NEAR(s2 / n, 1.0, 0.02);
  EXPECT_NEAR(s3 / n, 0.0, 0.05);
  EXPECT_NEAR(s4 / n, 3.0, 0.1);  // kurtosis of a Gaussian
  Rng scaled(321);
  double sum = 0;
  for (int i = 0; i < 20000; ++i) sum += scaled.normal(5.0, 2.0);
  EXPECT_NEAR(sum / 20000, 5.0, 0.1);
}

TEST(Rng, BelowIsUniformOverSmallRange) {
  Rng rng(77);
  const uint32_t k = 7;
  const int n = 70000;
  std::vector<int> counts(k, 0);
  for (int i = 0; i < n; ++i) {
    const uint32_t v = rng.below(k);
    ASSERT_LT(v, k);
    ++counts[v];
  }
  // Chi-square with 6 degrees of freedom: the 99.9% quantile is 22.5.
  double chi2 = 0;
  const double expected = double(n) / k;
  for (int c : counts) chi2 += (c - expected) * (c - expected) / expected;
  EXPECT_LT(chi2, 22.5);
  EXPECT_EQ(Rng(1).below(1), 0u);
}

TEST(Rng, ShuffleIsAPermutationAndDeterministic) {
  std::vector<int> a(50);
  std::iota(a.begin(), a.end(), 0);
  std::vector<int> b = a;
  Rng ra(11);
  Rng rb(11);
  ra.shuffle(a);
  rb.shuffle(b);
  EXPECT_EQ(a, b);
  EXPECT_EQ(std::set<int>(a.begin(), a.end()).size(), 50u);
  std::vector<int> sorted(50);
  std::iota(sorted.begin(), sorted.end(), 0);
  EXPECT_NE(a, sorted);
}
