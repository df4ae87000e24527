// Statistics for evaluation reports and benches: Wilson score intervals, the exact McNemar test
// of paired binary outcomes, the normal-approximation interval of a paired difference, and the
// project's one percentile rule.
#pragma once

#include <utility>
#include <vector>

namespace ttvla::stats {

// 95% Wilson score interval of `successes` out of `n` (n = 0: [0, 1]).
std::pair<double, double> wilson_interval(int successes, int n, double z = 1.959963984540054);

// Exact two-sided McNemar p-value from the discordant pairs: b = pairs where only the first arm
// succeeded, c = only the second. p = min(1, 2 * P(X <= min(b, c))), X ~ Binomial(b + c, 1/2).
double mcnemar_exact_p(int b, int c);

// Mean of the paired differences second - first (each 0/1) with its 95% normal-approximation
// interval, mean +- z * sd / sqrt(n). Sizes must agree (std::invalid_argument otherwise).
struct PairedDifference {
  double mean = 0, low = 0, high = 0;
  int only_first = 0, only_second = 0;  // discordant pairs (b, c)
};
PairedDifference paired_difference(const std::vector<int>& first, const std::vector<int>& second,
                                   double z = 1.959963984540054);

// numpy.percentile(values, 100 * q) with its default linear interpolation; q in [0, 1]. No
// values: std::invalid_argument (a percentile of nothing is a caller's bug, not a 0).
double percentile(std::vector<double> values, double q);

}  // namespace ttvla::stats
