// Policy-shift diagnostics (see policy_shift.h).
#include "ttvla/learner/policy_shift.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace ttvla::learner {

double mean_grouped_kl(const policy::Matrix& log_p, const policy::Matrix& log_q, int groups) {
  assert(log_p.rows() == log_q.rows() && log_p.cols() == log_q.cols() && groups > 0);
  if (log_p.rows() == 0) return 0.0;
  // sum over every bin of p (log p - log q) is the sum of the groups' KLs.
  const double total = (log_p.array().exp() * (log_p.array() - log_q.array())).cast<double>().sum();
  return std::max(0.0, total / static_cast<double>(log_p.rows()));
}

std::array<double, kActionDims> mean_group_entropy(const policy::Matrix& log_p) {
  std::array<double, kActionDims> h{};
  if (log_p.rows() == 0) return h;
  const int bins = static_cast<int>(log_p.cols()) / kActionDims;
  assert(bins * kActionDims == log_p.cols());
  for (int d = 0; d < kActionDims; ++d) {
    const auto lp = log_p.middleCols(d * bins, bins).array();
    h[static_cast<size_t>(d)] = -(lp.exp() * lp).cast<double>().sum() / static_cast<double>(log_p.rows());
  }
  return h;
}

double adapter_norm(const policy::CompactVla& model) {
  double sum = 0.0;
  for (const std::string& name : model.lora_layers()) {
    const policy::LoraLinear& l = *model.layer(name);
    // ||B A||_F^2 = trace((B^T B)(A A^T)): two rank x rank products instead of the out x in one.
    const Eigen::MatrixXd btb = (l.B.transpose() * l.B).cast<double>();
    const Eigen::MatrixXd aat = (l.A * l.A.transpose()).cast<double>();
    sum += l.lora.scale() * std::sqrt(std::max(0.0, (btb.array() * aat.array()).sum()));
  }
  return sum;
}

nlohmann::json to_json(const PolicyShift& s) {
  nlohmann::json j = {{"kl_to_base", s.kl_to_base},     {"kl_step", s.kl_step},
                      {"entropy", s.entropy},           {"adapter_norm", s.adapter_norm},
                      {"advantage_mean", s.advantage_mean}, {"advantage_std", s.advantage_std}};
  return j;
}

}  // namespace ttvla::learner
