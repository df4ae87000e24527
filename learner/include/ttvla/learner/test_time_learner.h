// TestTimeLearner: TT-VLA's learning side of one policy, as a plain library (no DDS): the join of
// observations, actions and progress into transitions, one value-free PPO update per K
// transitions on the LoRA adapter, and the per-episode reset. ttvla-learner wires it to topics;
// the in-process loop of `ttvla bench loop` and the unit tests drive it directly.
//
// Versions: the adapter after the v-th update of an episode is version v (after_step = the last
// step it learned from); version 0 is the base adapter (B = 0). Per-episode reset returns the
// adapter to version 0 with the same initial A (seeded), and zeroes the optimiser; continual mode
// keeps both, and versions keep counting.
//
// Two modes. per_episode is the paper's: each update learns from the K transitions just joined
// (adv = r_t). deploy (docs/ADAPTATION.md) keeps the same cadence, one update per K joined
// transitions, but learns from a replay of the task's completed episodes (deployment.h) with a
// KL(adapted || base) penalty and a guard that rolls back an adapter whose episodes do worse
// than the base policy's; it is meant for continual episodes of one task.
// Every update reports how far it moved the policy (PolicyShift).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ttvla/learner/deployment.h"
#include "ttvla/learner/policy_shift.h"
#include "ttvla/learner/ppo_update.h"
#include "ttvla/learner/transition_buffer.h"
#include "ttvla/learner/vla_model.h"
#include "ttvla/policy/model.h"

namespace ttvla::learner {

enum class LearnerMode { per_episode, deploy };
LearnerMode learner_mode_from_name(const std::string& name);  // "ttvla", "deploy"

struct TestTimeLearnerConfig {
  LearnerMode mode = LearnerMode::per_episode;
  DeployConfig deploy;            // LearnerMode::deploy only
  TransitionBufferConfig buffer;  // batch_size = K (8)
  PpoUpdateConfig ppo;            // eps 0.2, one epoch, AdamW lr 1e-4, clip 10
  policy::LoraTargets lora;       // must match the inference service's (fc1, fc2, head; r 32, alpha 16)
  uint64_t lora_seed = 0;         // draws the initial A
  // The TTRL baseline instead of progress rewards when > 0 (the paper's comparison: 8): per
  // transition this many candidate actions are sampled from the current policy, the majority
  // vote of each action dimension is the pseudo-label, and each candidate's reward is the
  // fraction of its dimensions that match it; PPO then updates on the candidates. Progress
  // messages are still joined (they make a transition ready) but not used. Run it with K = 1.
  int ttrl_candidates = 0;
  // The self-supervised baseline of a model without a language head (Tent-style) when true:
  // each update takes one AdamW step that lowers the mean entropy of the action distributions
  // at the batch's observations; neither progress nor the sampled actions enter it.
  bool entropy_minimisation = false;
};

// What `--advantage` takes, in the learner service and `ttvla eval`: the names of
// advantage_modes(), "ttrl" (the TTRL baseline above, on the plain reward advantage) and
// "entropy" (entropy minimisation above).
std::vector<std::string> advantage_option_names();

// TTRL's pseudo-labelled batch for `batch` (see TestTimeLearnerConfig::ttrl_candidates), given
// the policy's per-group log-probabilities at its observations (batch x 7*256). Tokens are drawn
// from `rng`; ties of the vote go to the lower token. logp_old is each candidate's
// log-probability under `log_probs` (the current policy's: PPO's ratio starts at 1).
std::vector<Transition> ttrl_candidates(const std::vector<Transition>& batch, const policy::Matrix& log_probs,
                                        int candidates, Rng& rng);

struct AdapterUpdate {
  uint32_t version = 0;
  uint64_t episode_id = 0;
  uint32_t after_step = 0;
  PpoUpdateStats stats;          // stats.applied false: the step was undone (the adapter is unchanged)
  // deploy: no step by design, not undone: the guard's warm-up, or the adapter a rollback
  // restored, published as it is (stats.skipped says which).
  bool held = false;
  PolicyShift shift;             // how far this update moved the policy
  std::string guard;             // deploy: what the guard did at this update ("" if nothing)
  policy::Safetensors adapter;   // export_adapter() after the update (always finite)
};

class TestTimeLearner {
 public:
  // `base` must come without an adapter. Throws std::invalid_argument on a bad configuration.
  TestTimeLearner(policy::CompactVla base, const TestTimeLearnerConfig& config);
  TestTimeLearner(const TestTimeLearner&) = delete;
  TestTimeLearner& operator=(const TestTimeLearner&) = delete;

  const std::string& base_model_id() const { return base_model_id_; }
  const TestTimeLearnerConfig& config() const { return config_; }
  const policy::CompactVla& model() const { return model_; }

  // Starts an episode (the current one ends). Unless continual, back to the base adapter. The
  // episode's seed (EpisodeCommand.seed) seeds its draws (TTRL's candidates, random-sign's coins):
  // episode ids differ from run to run, seeds do not.
  void begin_episode(uint64_t episode_id, uint32_t horizon, bool continual, uint64_t episode_seed = 0);
  void end_episode();
  std::optional<uint64_t> episode() const { return buffer_.episode(); }
  bool is_old_episode(uint64_t episode_id) const { return buffer_.is_old_episode(episode_id); }

  // Why this observation cannot be used ("" if it can): see CompactVla::check_input.
  std::string check_observation(const policy::VlaInput& input) const;
  // Runs the vision trunk once (O(1) per frame) and offers the observation to the join. The input
  // must pass check_observation.
  Verdict add_observation(uint64_t episode_id, uint32_t step, const policy::VlaInput& input);
  Verdict add_action(const ActionPart& part) { return buffer_.add(part); }
  Verdict add_progress(const ProgressPart& part) { return buffer_.add(part); }

  // Runs one PPO update per K ready transitions and appends the resulting adapters to `out`.
  void update(std::vector<AdapterUpdate>& out);

  uint32_t version() const { return version_; }
  const TransitionBufferStats& buffer_stats() const { return buffer_.stats(); }
  uint64_t updates_undone() const { return updates_undone_; }
  // deploy: the guard's state and the episodes in the replay.
  const DeployGuard& guard() const { return guard_; }
  const EpisodeReplay& replay() const { return replay_; }

 private:
  void per_episode_update(std::vector<AdapterUpdate>& out);
  void deploy_update(std::vector<AdapterUpdate>& out);
  // deploy: one update's gradient steps on replay minibatches; fills stats and shift.
  void deploy_steps(AdapterUpdate& u);
  // The entropy-minimisation baseline's update on the batch's observations.
  void entropy_step(AdapterUpdate& u);
  // One AdamW step on the loss whose d / d logits at mb_features_ (forwarded into mb_ws_) is
  // dlogits_: backward, the finite check, the global-norm clip. Returns the norm before clipping,
  // or NaN (and no step) for a non-finite gradient.
  float step_on_dlogits();
  void gather_features(const std::vector<Transition>& batch);  // their fusion rows into mb_features_
  // deploy: the current episode enters the replay and the guard judges it.
  struct GuardEvent {
    bool rolled_back = false;
    std::string text;  // for AdapterUpdate::guard; "" if there is nothing to say
  };
  GuardEvent finish_deploy_episode();
  PolicyShift shift_of(const policy::Matrix& before, const policy::Matrix& after, const policy::Matrix& base,
                       const Eigen::VectorXd& advantage) const;

  policy::CompactVla base_;   // the base weights without an adapter: the reference of kl_to_base
  policy::CompactVla model_;
  TestTimeLearnerConfig config_;
  std::string base_model_id_;
  policy::Safetensors initial_adapter_;
  TransitionBuffer buffer_;
  VlaPpoModel ppo_model_;
  PpoUpdater updater_;
  std::vector<Transition> batch_, candidates_;
  Rng ttrl_rng_{0};  // reseeded per episode from lora_seed and the episode's seed
  uint64_t episode_seed_ = 0;
  uint32_t version_ = 0;
  uint64_t updates_undone_ = 0;
  policy::Matrix lp_before_, lp_after_, lp_base_;
  policy::VlaWorkspace base_ws_;

  // deploy
  EpisodeReplay replay_;
  DeployGuard guard_;
  ReplayEpisode current_;             // the episode being joined
  std::vector<float> current_rows_;   // its fusion rows, flattened
  std::vector<uint8_t> current_tokens_;
  std::vector<double> current_logp_;
  uint32_t horizon_ = 0;
  size_t episode_transitions_ = 0;
  policy::Safetensors trusted_adapter_;
  // The learner's own gradient step (deploy, entropy minimisation) on the LoRA tensors.
  policy::CompactVlaGrad step_grad_;
  std::vector<policy::ParamRef> step_params_;
  std::optional<policy::AdamW> step_optimiser_;
  std::vector<std::vector<float>> step_snapshot_;
  policy::VlaWorkspace mb_ws_;
  policy::Matrix mb_features_, dlogits_;
  policy::TokenMatrix mb_tokens_;
  policy::Vector mb_logp_;
  Eigen::VectorXd mb_logp_old_, mb_advantage_;
  std::vector<Transition> ready_;
};

}  // namespace ttvla::learner
