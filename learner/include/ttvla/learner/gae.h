// Advantages for test-time PPO. TT-VLA's default is the one-step advantage adv_t = r_t (the
// progress difference): GAE with gamma = lambda = 0 and no value function. The GAE ablation uses
// truncated GAE over a horizon: adv_t = sum_{k < horizon, t+k < T} (gamma lambda)^k delta_(t+k),
// delta_t = r_t + gamma v_(t+1) - v_t.
#pragma once

#include <Eigen/Core>

namespace ttvla::learner {

struct GaeConfig {
  double gamma = 0.99;
  double lambda = 0.95;
  int horizon = 8;  // terms per advantage; <= 0: untruncated (to the end of the data)
};

// rewards: T; values: T + 1 (v_T bootstraps the last step). Throws std::invalid_argument on a
// size mismatch, non-finite input or gamma/lambda outside [0, 1].
Eigen::VectorXd gae_advantages(const Eigen::VectorXd& rewards, const Eigen::VectorXd& values,
                               const GaeConfig& config);
// Value-free (v = 0, as TT-VLA has no critic): a truncated discounted sum of rewards;
// gamma = lambda = 0 gives adv_t = r_t exactly.
Eigen::VectorXd gae_advantages(const Eigen::VectorXd& rewards, const GaeConfig& config);

}  // namespace ttvla::learner
