// One test-time PPO update (TT-VLA; docs/ADAPTATION.md) on any differentiable policy: advantages
// from the batch's rewards (raw progress differences, or value-free truncated GAE for the
// ablation), the clipped value-free objective, global-norm gradient clipping and AdamW on the
// trainable (LoRA) tensors. A batch that yields a non-finite log-probability, gradient or
// parameter is undone (parameters as before it; the optimiser restarts if it had stepped), so
// the adapter that gets published is always finite.
#pragma once

#include <Eigen/Core>

#include <string>
#include <utility>
#include <vector>

#include "ttvla/learner/gae.h"
#include "ttvla/learner/transition_buffer.h"
#include "ttvla/policy/optim.h"

namespace ttvla::learner {

// What the updater needs from a policy. The model resolves observation handles itself.
class PpoModel {
 public:
  virtual ~PpoModel() = default;
  // log pi(tokens_i | o_i) under the current parameters for each transition (double: see ppo.h);
  // keeps what backward() needs.
  virtual Eigen::VectorXd log_prob(const std::vector<Transition>& batch) = 0;
  // Given d loss / d logp for the batch of the last log_prob() call, writes d loss / d parameter
  // into the gradient buffers of trainable() (overwriting, not accumulating).
  virtual void backward(const Eigen::VectorXd& dloss_dlogp) = 0;
  // The trained tensors and their gradient buffers; valid while the model lives.
  virtual std::vector<policy::ParamRef> trainable() = 0;
};

// progress: adv_t = r_t (TT-VLA); centered: r_t minus the batch's mean reward (a per-update
// baseline, still value-free: an ablation); gae: value-free truncated GAE over the batch;
// random_sign: +-r_t, the sign drawn from (episode seed, step) — steps as large as TT-VLA's in a
// direction that carries no information (a control for what the updates' direction is worth).
enum class AdvantageMode { progress, centered, gae, random_sign };

struct PpoUpdateConfig {
  double clip_eps = 0.2;
  int epochs = 1;                // gradient steps per batch (TT-VLA: one)
  float max_grad_norm = 10.0f;   // global-norm clip; <= 0: none
  policy::AdamWConfig adam{};    // lr 1e-4, betas (0.9, 0.999)
  AdvantageMode advantage = AdvantageMode::progress;  // TT-VLA: adv_t = r_t
  GaeConfig gae{};               // for AdvantageMode::gae (value-free, over the batch)
};

struct PpoUpdateStats {
  bool applied = false;      // false: the step was undone or never taken (see skipped)
  std::string skipped;       // why not applied; empty when applied
  int epochs = 0;            // epochs applied
  double loss = 0.0;         // of the first epoch (before any step on this batch)
  double clipped_fraction = 0.0, inactive_fraction = 0.0;
  double ratio_mean = 1.0, ratio_min = 1.0, ratio_max = 1.0, approx_kl = 0.0;
  double grad_norm = 0.0;    // global norm before clipping, first epoch
  Eigen::VectorXd advantage;
};

class PpoUpdater {
 public:
  // Throws std::invalid_argument on a bad config.
  PpoUpdater(PpoModel& model, PpoUpdateConfig config);

  // `episode_seed`: the episode's seed (EpisodeCommand.seed), which random_sign's draws come
  // from, so that a run repeats whatever ids its episodes had.
  PpoUpdateStats update(const std::vector<Transition>& batch, uint64_t episode_seed = 0);
  // The optimiser's moments and step count back to zero (per-episode reset; resetting the
  // adapter itself is the model owner's job).
  void reset();
  int updates() const { return updates_; }
  const PpoUpdateConfig& config() const { return config_; }

 private:
  PpoModel& model_;
  PpoUpdateConfig config_;
  std::vector<policy::ParamRef> params_;
  policy::AdamW optimiser_;
  std::vector<std::vector<float>> snapshot_;
  int updates_ = 0;
};

// The advantages by the names the learner service and `ttvla eval` take (--advantage):
// "progress", "centered", "gae", "random-sign", in that order.
const std::vector<std::pair<std::string, AdvantageMode>>& advantage_modes();
// The mode called `name`; std::invalid_argument naming the choices for any other.
AdvantageMode advantage_mode_from_name(const std::string& name);

// Advantages for a batch in step order (see AdvantageMode).
Eigen::VectorXd batch_advantages(const std::vector<Transition>& batch, AdvantageMode mode, const GaeConfig& gae,
                                 uint64_t episode_seed = 0);

}  // namespace ttvla::learner
