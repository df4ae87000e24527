// The deployment-time learner's parts that are plain data and arithmetic (no model): the replay
// of a task's recent episodes, their advantages, and the safety guard. TestTimeLearner runs them
// in LearnerMode::deploy (docs/ADAPTATION.md).
//
// A deployed cell runs one task episode after episode; the adapter carries over. Each completed
// episode enters the replay with its progress curve; its advantages compare it with the other
// episodes there (a group baseline, GRPO-style): by default each step's progress difference
// r_t = p_(t+1) - p_t minus the replay's mean r_t at the same step, over the replay's spread
// (Credit lists the others). The
// learner's updates (one per K steps, as TT-VLA's cadence) draw minibatches from the replay, so
// every update learns from episodes that are finished and whose outcome is known.
#pragma once

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ttvla/common/rng.h"
#include "ttvla/policy/layers.h"

namespace ttvla::learner {

// What an advantage credits, each against the replay's mean at that step: the whole episode's
// return (every step the same), the return still to come from each step, or the one-step
// progress difference r_t (TT-VLA's reward).
enum class Credit { episode, to_go, step };
// The names `--credit` takes ("episode", "to-go", "step"), a credit's name, and the credit of a
// name (std::invalid_argument naming the choices for any other).
const std::vector<std::string>& credit_names();
std::string credit_name(Credit credit);
Credit credit_from_name(const std::string& name);

struct DeployConfig {
  size_t replay_episodes = 16;  // completed episodes kept (the group of the baseline)
  size_t minibatch = 64;        // transitions per gradient step, drawn from the replay
  float lr = 3e-4f;             // AdamW's (the rest of its settings and the epochs: PpoUpdateConfig)
  Credit credit = Credit::step;  // measured best on calib_shift's development seeds (docs/ADAPTATION.md)
  double advantage_std_floor = 0.05;  // progress units: a replay of near-equal episodes moves little
  double kl_coef = 0.05;        // beta of the beta * KL(adapted || base) penalty per gradient step
  // Guard. The first warmup_episodes of a task run with the base policy and measure its mean
  // return; then a rolling window of guard_window returns is compared with it: at or above, the
  // adapter now is trusted; below by more than max(guard_margin, guard_z standard errors of the
  // difference of the two means), the learner rolls back to the last trusted adapter (the base if
  // none). Episode returns are noisy (a success is worth about 0.6 more than a failure), so a
  // bare margin would roll back on chance alone. A step that takes KL(adapted || base) on its
  // minibatch above kl_max nats is undone.
  int warmup_episodes = 8;
  int guard_window = 12;
  double guard_margin = 0.1;
  double guard_z = 2.5;
  double kl_max = 3.0;
};

// One completed episode as the replay keeps it: the trunk's fusion rows (they do not depend on
// the adapter), the behaviour's tokens and log-probabilities, the progress curve.
struct ReplayEpisode {
  uint64_t episode_id = 0;
  policy::Matrix features;           // n x fusion_features
  policy::TokenMatrix tokens;        // n x 7
  Eigen::VectorXd logp_old;          // n
  std::vector<double> progress;      // n + 1: p_0 .. p_n
  Eigen::VectorXd advantage;         // n, set by EpisodeReplay
  size_t steps() const { return static_cast<size_t>(logp_old.size()); }
  double progress_return() const { return progress.empty() ? 0.0 : progress.back() - progress.front(); }
};

class EpisodeReplay {
 public:
  explicit EpisodeReplay(const DeployConfig& config) : config_(config) {}

  // Adds a completed episode (the oldest leaves beyond replay_episodes) and recomputes every
  // kept episode's advantages against the new group.
  void add(ReplayEpisode episode);
  void clear() { episodes_.clear(), transitions_ = 0; }
  bool empty() const { return transitions_ == 0; }
  size_t transitions() const { return transitions_; }
  const std::deque<ReplayEpisode>& episodes() const { return episodes_; }

  // Draws `n` transitions uniformly (with replacement) into the output rows.
  void sample(size_t n, Rng& rng, policy::Matrix& features, policy::TokenMatrix& tokens, Eigen::VectorXd& logp_old,
              Eigen::VectorXd& advantage) const;

 private:
  void recompute_advantages();
  DeployConfig config_;
  std::deque<ReplayEpisode> episodes_;
  size_t transitions_ = 0;
};

// The safety guard's bookkeeping over a task's episode returns.
class DeployGuard {
 public:
  enum class Decision { warm_up, keep, trust, roll_back };
  explicit DeployGuard(const DeployConfig& config) : config_(config) {}

  // After an episode with this progress return, run with the current adapter.
  Decision after_episode(double progress_return);
  void reset() { *this = DeployGuard(config_); }
  bool learning() const { return episodes_ >= config_.warmup_episodes; }
  double base_mean() const { return base_sum_ / std::max(1, std::min(episodes_, config_.warmup_episodes)); }
  double window_mean() const;
  int rollbacks() const { return rollbacks_; }
  // Why the last roll_back happened, in words.
  const std::string& reason() const { return reason_; }

 private:
  DeployConfig config_;
  int episodes_ = 0, rollbacks_ = 0;
  double base_sum_ = 0, base_sq_ = 0;
  std::deque<double> window_;
  std::string reason_;
};

}  // namespace ttvla::learner
