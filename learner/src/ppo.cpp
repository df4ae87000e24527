// Value-free PPO objective (see ppo.h).
#include "ttvla/learner/ppo.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace ttvla::learner {

namespace {

void check_finite(const Eigen::VectorXd& v, const char* what) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(std::string("ppo: ") + what + "[" + std::to_string(i) + "] is not finite");
    }
  }
}

}  // namespace

PpoResult ppo_clip_objective(const Eigen::VectorXd& logp_new, const Eigen::VectorXd& logp_old,
                             const Eigen::VectorXd& advantage, double clip_eps) {
  const Eigen::Index n = logp_new.size();
  if (n == 0) throw std::invalid_argument("ppo: empty batch");
  if (logp_old.size() != n || advantage.size() != n) {
    throw std::invalid_argument("ppo: logp_new, logp_old and advantage differ in size (" + std::to_string(n) + ", " +
                                std::to_string(logp_old.size()) + ", " + std::to_string(advantage.size()) + ")");
  }
  if (!(clip_eps > 0.0 && clip_eps < 1.0)) {
    throw std::invalid_argument("ppo: clip_eps must be in (0, 1), got " + std::to_string(clip_eps));
  }
  check_finite(logp_new, "logp_new");
  check_finite(logp_old, "logp_old");
  check_finite(advantage, "advantage");

  const double lo = 1.0 - clip_eps, hi = 1.0 + clip_eps;
  PpoResult r;
  r.ratio.resize(n);
  r.dloss_dlogp.resize(n);
  r.ratio_min = r.ratio_max = std::exp(logp_new[0] - logp_old[0]);
  double surrogate_sum = 0.0, ratio_sum = 0.0, kl_sum = 0.0;
  int clipped = 0, inactive = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double log_ratio = logp_new[i] - logp_old[i];
    const double ratio = std::exp(log_ratio);
    const double adv = advantage[i];
    const double s1 = ratio * adv;
    const double s2 = std::clamp(ratio, lo, hi) * adv;
    // torch.min's backward: all of the gradient to the smaller input, half to each on a tie.
    const double w1 = s1 < s2 ? 1.0 : (s1 == s2 ? 0.5 : 0.0);
    const double w2 = 1.0 - w1;
    const double clamp_pass = (ratio >= lo && ratio <= hi) ? 1.0 : 0.0;
    const double dmin_dratio = adv * (w1 + w2 * clamp_pass);
    // d ratio / d logp = ratio; the mean and the minus sign of the loss give -1/n.
    r.dloss_dlogp[i] = -dmin_dratio * ratio / static_cast<double>(n);
    r.ratio[i] = ratio;
    surrogate_sum += std::min(s1, s2);
    ratio_sum += ratio;
    kl_sum += (ratio - 1.0) - log_ratio;
    r.ratio_min = std::min(r.ratio_min, ratio);
    r.ratio_max = std::max(r.ratio_max, ratio);
    if (std::abs(ratio - 1.0) > clip_eps) ++clipped;
    if (adv != 0.0 && w1 == 0.0 && clamp_pass == 0.0) ++inactive;
  }
  r.loss = -surrogate_sum / static_cast<double>(n);
  r.ratio_mean = ratio_sum / static_cast<double>(n);
  r.approx_kl = kl_sum / static_cast<double>(n);
  r.clipped_fraction = static_cast<double>(clipped) / static_cast<double>(n);
  r.inactive_fraction = static_cast<double>(inactive) / static_cast<double>(n);
  return r;
}

}  // namespace ttvla::learner
