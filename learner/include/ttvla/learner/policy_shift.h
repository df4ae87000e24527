// How far an update moved the policy: the KL divergence between factorised action distributions
// (7 dimensions x 256 bins, each a softmax), the entropy per dimension, and the adapter's size.
// The learner computes these for every update (docs/ADAPTATION.md reads them); nothing here
// changes the model.
#pragma once

#include <array>
#include <nlohmann/json.hpp>

#include "ttvla/policy/model.h"

namespace ttvla::learner {

inline constexpr int kActionDims = policy::ActionTokenizer::kDims;

// Mean over rows of sum_d KL(p_d || q_d), nats; log_p and log_q are per-group log-softmax rows
// (n x groups * bins) at the same observations.
double mean_grouped_kl(const policy::Matrix& log_p, const policy::Matrix& log_q, int groups = kActionDims);
// Mean over rows of each group's entropy, nats.
std::array<double, kActionDims> mean_group_entropy(const policy::Matrix& log_p);
// Sum over the adapted layers of ||scale * B A||_F: 0 for the base adapter (B = 0).
double adapter_norm(const policy::CompactVla& model);

struct PolicyShift {
  double kl_to_base = 0;      // KL(adapted || base) at the update's observations, after it
  double kl_step = 0;         // KL(after || before) at the same observations
  std::array<double, kActionDims> entropy{};  // the adapted policy's, after the update
  double adapter_norm = 0;
  double advantage_mean = 0, advantage_std = 0;
};

// A shift as JSON: what the learner logs per update.
nlohmann::json to_json(const PolicyShift& shift);

}  // namespace ttvla::learner
