// One test-time PPO update (see ppo_update.h).
#include "ttvla/learner/ppo_update.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "ttvla/common/rng.h"
#include "ttvla/learner/ppo.h"

namespace ttvla::learner {

namespace {

bool all_finite(const std::vector<policy::ParamRef>& params, bool grads) {
  for (const auto& p : params) {
    const float* v = grads ? p.grad : p.value;
    for (size_t i = 0; i < p.size; ++i)
      if (!std::isfinite(v[i])) return false;
  }
  return true;
}

}  // namespace

const std::vector<std::pair<std::string, AdvantageMode>>& advantage_modes() {
  static const std::vector<std::pair<std::string, AdvantageMode>> modes = {
      {"progress", AdvantageMode::progress},
      {"centered", AdvantageMode::centered},
      {"gae", AdvantageMode::gae},
      {"random-sign", AdvantageMode::random_sign}};
  return modes;
}

AdvantageMode advantage_mode_from_name(const std::string& name) {
  std::string names;
  for (const auto& [n, mode] : advantage_modes()) {
    if (n == name) return mode;
    names += (names.empty() ? "" : ", ") + n;
  }
  throw std::invalid_argument("advantage '" + name + "': not one of " + names);
}

Eigen::VectorXd batch_advantages(const std::vector<Transition>& batch, AdvantageMode mode, const GaeConfig& gae,
                                 uint64_t episode_seed) {
  Eigen::VectorXd rewards(static_cast<Eigen::Index>(batch.size()));
  for (size_t i = 0; i < batch.size(); ++i) rewards[static_cast<Eigen::Index>(i)] = batch[i].reward;
  if (mode == AdvantageMode::progress) return rewards;
  if (mode == AdvantageMode::centered) return (rewards.array() - rewards.mean()).matrix();
  if (mode == AdvantageMode::random_sign) {
    for (size_t i = 0; i < batch.size(); ++i) {
      Rng coin(episode_seed, 0x5eedc0de00000000ULL | batch[i].step);
      if (coin.next_u32() & 1u) rewards[static_cast<Eigen::Index>(i)] = -rewards[static_cast<Eigen::Index>(i)];
    }
    return rewards;
  }
  return gae_advantages(rewards, gae);
}

PpoUpdater::PpoUpdater(PpoModel& model, PpoUpdateConfig config)
    : model_(model), config_(config), params_(model.trainable()), optimiser_(config.adam, params_) {
  if (!(config_.clip_eps > 0.0 && config_.clip_eps < 1.0)) throw std::invalid_argument("ppo update: clip_eps in (0, 1)");
  if (config_.epochs < 1) throw std::invalid_argument("ppo update: epochs must be >= 1");
  if (!(config_.adam.lr > 0.0f)) throw std::invalid_argument("ppo update: lr must be > 0");
  if (params_.empty()) throw std::invalid_argument("ppo update: the model has no trainable tensors");
  snapshot_.resize(params_.size());
  for (size_t i = 0; i < params_.size(); ++i) snapshot_[i].resize(params_[i].size);
}

void PpoUpdater::reset() {
  optimiser_.reset();
  updates_ = 0;
}

PpoUpdateStats PpoUpdater::update(const std::vector<Transition>& batch, uint64_t episode_seed) {
  PpoUpdateStats stats;
  if (batch.empty()) {
    stats.skipped = "empty batch";
    return stats;
  }
  Eigen::VectorXd logp_old(static_cast<Eigen::Index>(batch.size()));
  for (size_t i = 0; i < batch.size(); ++i) logp_old[static_cast<Eigen::Index>(i)] = batch[i].logp_old;
  try {
    stats.advantage = batch_advantages(batch, config_.advantage, config_.gae, episode_seed);
  } catch (const std::invalid_argument& e) {
    stats.skipped = e.what();
    return stats;
  }
  for (size_t i = 0; i < params_.size(); ++i) {
    std::copy(params_[i].value, params_[i].value + params_[i].size, snapshot_[i].begin());
  }
  // Back to the parameters from before the batch; after a step the optimiser's moments have seen
  // it too, so they restart.
  bool stepped = false;
  auto undo = [&](const std::string& why) {
    for (size_t i = 0; i < params_.size(); ++i) std::copy(snapshot_[i].begin(), snapshot_[i].end(), params_[i].value);
    if (stepped) optimiser_.reset();
    stats.applied = false;
    stats.epochs = 0;
    stats.skipped = why;
    return stats;
  };

  for (int epoch = 0; epoch < config_.epochs; ++epoch) {
    PpoResult ppo;
    try {
      ppo = ppo_clip_objective(model_.log_prob(batch), logp_old, stats.advantage, config_.clip_eps);
    } catch (const std::invalid_argument& e) {
      return undo(e.what());  // e.g. a non-finite log-probability
    }
    model_.backward(ppo.dloss_dlogp);
    if (!all_finite(params_, /*grads=*/true)) return undo("non-finite gradient");
    const float norm = policy::clip_grad_norm(
        params_, config_.max_grad_norm > 0.0f ? config_.max_grad_norm : std::numeric_limits<float>::infinity());
    optimiser_.step();
    stepped = true;
    if (!all_finite(params_, /*grads=*/false)) return undo("non-finite parameter after the step");
    if (epoch == 0) {
      stats.loss = ppo.loss;
      stats.clipped_fraction = ppo.clipped_fraction;
      stats.inactive_fraction = ppo.inactive_fraction;
      stats.ratio_mean = ppo.ratio_mean;
      stats.ratio_min = ppo.ratio_min;
      stats.ratio_max = ppo.ratio_max;
      stats.approx_kl = ppo.approx_kl;
      stats.grad_norm = norm;
    }
    ++stats.epochs;
  }
  stats.applied = true;
  ++updates_;
  return stats;
}

}  // namespace ttvla::learner
