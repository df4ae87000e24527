// Finite-difference gradient checking for the policy layers' tests: central differences of a
// double-valued loss with respect to float parameters, on a random sample of entries.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "ttvla/common/rng.h"
#include "ttvla/policy/layers.h"

namespace ttvla::policy::test {

inline void fill_normal(Matrix& m, Rng& rng, double stddev = 1.0) {
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<float>(rng.normal(0.0, stddev));
}
inline void fill_normal(Vector& v, Rng& rng, double stddev = 1.0) {
  for (Eigen::Index i = 0; i < v.size(); ++i) v[i] = static_cast<float>(rng.normal(0.0, stddev));
}

// Checks analytic[i] against (loss(p + eps) - loss(p - eps)) / (2 eps) for up to `samples` entries.
// Float forward passes limit the accuracy: |num - ana| <= atol + rtol * max(|num|, |ana|).
inline void expect_gradient_matches(const std::string& what, float* param, const float* analytic, size_t size,
                                    const std::function<double()>& loss, Rng& rng, int samples = 40,
                                    float eps = 1e-2f, double rtol = 1e-2, double atol = 1e-3) {
  ASSERT_GT(size, 0u) << what;
  const int n = static_cast<int>(std::min<size_t>(size, static_cast<size_t>(samples)));
  for (int k = 0; k < n; ++k) {
    const size_t i = size <= static_cast<size_t>(samples) ? static_cast<size_t>(k) : rng.below(static_cast<uint32_t>(size));
    const float saved = param[i];
    param[i] = saved + eps;
    const double up = loss();
    param[i] = saved - eps;
    const double down = loss();
    param[i] = saved;
    const double numeric = (up - down) / (2.0 * static_cast<double>(eps));
    const double ana = analytic[i];
    EXPECT_LE(std::abs(numeric - ana), atol + rtol * std::max(std::abs(numeric), std::abs(ana)))
        << what << "[" << i << "]: numeric " << numeric << " analytic " << ana;
  }
}

// The derivative of loss along `dir` (normalised here) by central differences of step eps, against
// the analytic one (grad . dir / |dir|): |num - ana| <= atol + rtol * |ana|. Every entry moves, so
// it covers what sampling entries can miss. Returns the analytic derivative; restores `value`.
inline double expect_directional_derivative(const std::string& what, float* value, const float* grad,
                                            const std::vector<float>& dir, const std::function<double()>& loss,
                                            double eps = 2e-3, double atol = 3e-3, double rtol = 2e-2) {
  const size_t size = dir.size();
  std::vector<float> saved(value, value + size);
  double norm = 0.0, analytic = 0.0;
  for (float d : dir) norm += double(d) * d;
  norm = std::sqrt(norm);
  for (size_t j = 0; j < size; ++j) analytic += grad[j] * dir[j] / norm;
  for (size_t j = 0; j < size; ++j) value[j] = saved[j] + static_cast<float>(eps * dir[j] / norm);
  const double up = loss();
  for (size_t j = 0; j < size; ++j) value[j] = saved[j] - static_cast<float>(eps * dir[j] / norm);
  const double down = loss();
  std::copy(saved.begin(), saved.end(), value);
  EXPECT_NEAR((up - down) / (2 * eps), analytic, atol + rtol * std::abs(analytic)) << what << " (directional)";
  return analytic;
}

inline std::vector<float> random_direction(size_t size, Rng& rng) {
  std::vector<float> dir(size);
  for (auto& d : dir) d = static_cast<float>(rng.normal());
  return dir;
}

// A smooth non-linear loss of a layer output: sum_ij r_ij (y_ij^2 / 2 + y_ij); dL/dy = r .* (y + 1).
struct QuadraticLoss {
  Matrix r;
  double value(const Matrix& y) const {
    double s = 0.0;
    for (Eigen::Index i = 0; i < y.size(); ++i) {
      const double v = y.data()[i];
      s += r.data()[i] * (0.5 * v * v + v);
    }
    return s;
  }
  Matrix grad(const Matrix& y) const { return (r.array() * (y.array() + 1.0f)).matrix(); }
};

// sum_i weight[i] * logp[i] accumulated in double straight from the log-probabilities (a float
// logp of ~ -40 per sample would quantise finite differences at ~1e-4).
inline double weighted_log_prob(const Matrix& log_probs, const TokenMatrix& tokens, const Vector& weight) {
  const Eigen::Index bins = log_probs.cols() / tokens.cols();
  double s = 0.0;
  for (Eigen::Index i = 0; i < tokens.rows(); ++i)
    for (Eigen::Index d = 0; d < tokens.cols(); ++d)
      s += static_cast<double>(weight[i]) * log_probs(i, d * bins + tokens(i, d));
  return s;
}

}  // namespace ttvla::policy::test
