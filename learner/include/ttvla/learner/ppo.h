// The value-free PPO objective of TT-VLA (paper eq. PPO_2: no value loss, no entropy bonus) on
// per-sample log-probabilities. Model-agnostic: the caller computes log pi_new(a_t | o_t) with its
// network, gets d loss / d logp per sample here and backpropagates it through the network.
#pragma once

#include <Eigen/Core>

namespace ttvla::learner {

struct PpoResult {
  // loss = -mean_t min(ratio_t * adv_t, clip(ratio_t, 1 - eps, 1 + eps) * adv_t)
  double loss = 0.0;
  // d loss / d logp_new_t: the subgradient autograd gives (torch.min splits ties in half, clamp
  // passes the gradient on its closed range), so it is zero where the clipped branch is chosen.
  Eigen::VectorXd dloss_dlogp;
  Eigen::VectorXd ratio;           // exp(logp_new - logp_old)
  double clipped_fraction = 0.0;   // share of samples with |ratio - 1| > eps (PPO's usual clipfrac)
  double inactive_fraction = 0.0;  // share of samples whose gradient the clip removes
  double ratio_mean = 1.0, ratio_min = 1.0, ratio_max = 1.0;
  double approx_kl = 0.0;  // mean((ratio - 1) - log ratio), the non-negative KL(old || new) estimate
};

// Log-probabilities are doubles: logp of a 7 x 256-bin action is around -40 and the ratio needs
// the difference of two such numbers, so the subtraction is done in double whatever the network
// computes in. Throws std::invalid_argument on empty or mismatched inputs, non-finite values or
// clip_eps outside (0, 1).
PpoResult ppo_clip_objective(const Eigen::VectorXd& logp_new, const Eigen::VectorXd& logp_old,
                             const Eigen::VectorXd& advantage, double clip_eps);

}  // namespace ttvla::learner
