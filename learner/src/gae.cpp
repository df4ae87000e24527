// Truncated GAE and the one-step TT-VLA advantage (see gae.h).
#include "ttvla/learner/gae.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace ttvla::learner {

namespace {

void check(const Eigen::VectorXd& v, const char* what) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(std::string("gae: ") + what + "[" + std::to_string(i) + "] is not finite");
    }
  }
}

}  // namespace

Eigen::VectorXd gae_advantages(const Eigen::VectorXd& rewards, const Eigen::VectorXd& values,
                               const GaeConfig& config) {
  const Eigen::Index T = rewards.size();
  if (values.size() != T + 1) {
    throw std::invalid_argument("gae: values must have T + 1 = " + std::to_string(T + 1) + " entries, got " +
                                std::to_string(values.size()));
  }
  if (!(config.gamma >= 0.0 && config.gamma <= 1.0) || !(config.lambda >= 0.0 && config.lambda <= 1.0)) {
    throw std::invalid_argument("gae: gamma and lambda must be in [0, 1]");
  }
  check(rewards, "rewards");
  check(values, "values");

  Eigen::VectorXd delta(T);
  for (Eigen::Index t = 0; t < T; ++t) delta[t] = rewards[t] + config.gamma * values[t + 1] - values[t];
  const double gl = config.gamma * config.lambda;
  Eigen::VectorXd adv(T);
  if (config.horizon <= 0) {
    // Untruncated: the usual backward recursion.
    double acc = 0.0;
    for (Eigen::Index t = T - 1; t >= 0; --t) adv[t] = acc = delta[t] + gl * acc;
    return adv;
  }
  // Truncated: the window sum as written (the weight starts at 1, so gamma = lambda = 0 gives
  // exactly delta_t); O(T * horizon) with horizon ~8 and T ~ K.
  for (Eigen::Index t = 0; t < T; ++t) {
    double sum = 0.0, weight = 1.0;
    for (Eigen::Index k = 0; k < config.horizon && t + k < T; ++k) {
      sum += weight * delta[t + k];
      weight *= gl;
    }
    adv[t] = sum;
  }
  return adv;
}

Eigen::VectorXd gae_advantages(const Eigen::VectorXd& rewards, const GaeConfig& config) {
  return gae_advantages(rewards, Eigen::VectorXd::Zero(rewards.size() + 1), config);
}

}  // namespace ttvla::learner
