// Statistics for reports and benches: see stats.h.
#include "ttvla/common/stats.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ttvla::stats {

std::pair<double, double> wilson_interval(int successes, int n, double z) {
  if (n <= 0) return {0.0, 1.0};
  const double p = double(successes) / n, z2 = z * z;
  const double centre = (p + z2 / (2 * n)) / (1 + z2 / n);
  const double half = z * std::sqrt(p * (1 - p) / n + z2 / (4.0 * n * n)) / (1 + z2 / n);
  return {successes == 0 ? 0.0 : std::max(0.0, centre - half), successes == n ? 1.0 : std::min(1.0, centre + half)};
}

double mcnemar_exact_p(int b, int c) {
  const int n = b + c;
  if (n == 0) return 1.0;
  const int k = std::min(b, c);
  // P(X <= k) for X ~ Bin(n, 1/2), summed in log space (n can be in the thousands).
  double cdf = 0;
  for (int i = 0; i <= k; ++i)
    cdf += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) - n * std::log(2.0));
  return std::min(1.0, 2 * cdf);
}

PairedDifference paired_difference(const std::vector<int>& first, const std::vector<int>& second, double z) {
  if (first.size() != second.size()) throw std::invalid_argument("paired_difference: the arms have different sizes");
  PairedDifference d;
  const size_t n = first.size();
  if (n == 0) return d;
  double sum = 0, sum_sq = 0;
  for (size_t i = 0; i < n; ++i) {
    const int diff = second[i] - first[i];
    sum += diff, sum_sq += double(diff) * diff;
    d.only_first += diff < 0, d.only_second += diff > 0;
  }
  d.mean = sum / n;
  const double var = n > 1 ? std::max(0.0, (sum_sq - n * d.mean * d.mean) / (n - 1)) : 0.0;
  const double half = z * std::sqrt(var / n);
  d.low = d.mean - half, d.high = d.mean + half;
  return d;
}

double percentile(std::vector<double> values, double q) {
  if (values.empty()) throw std::invalid_argument("percentile of no values");
  if (!(q >= 0.0 && q <= 1.0)) throw std::invalid_argument("percentile: q must lie in [0, 1]");
  std::sort(values.begin(), values.end());
  const double pos = q * static_cast<double>(values.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (pos - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

}  // namespace ttvla::stats
