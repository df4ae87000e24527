// The deployment learner's replay, advantages and guard (see deployment.h).
#include "ttvla/learner/deployment.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <stdexcept>

namespace ttvla::learner {

const std::vector<std::string>& credit_names() {
  static const std::vector<std::string> names = {"episode", "to-go", "step"};  // Credit's order
  return names;
}

std::string credit_name(Credit credit) { return credit_names()[static_cast<size_t>(credit)]; }

Credit credit_from_name(const std::string& name) {
  const auto& names = credit_names();
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<Credit>(i);
  throw std::invalid_argument("credit '" + name + "': not one of episode, to-go, step");
}

void EpisodeReplay::add(ReplayEpisode episode) {
  assert(episode.progress.size() == episode.steps() + 1);
  if (episode.steps() == 0) return;
  transitions_ += episode.steps();
  episodes_.push_back(std::move(episode));
  while (episodes_.size() > std::max<size_t>(1, config_.replay_episodes)) {
    transitions_ -= episodes_.front().steps();
    episodes_.pop_front();
  }
  recompute_advantages();
}

void EpisodeReplay::recompute_advantages() {
  // to-go: G_t = p_T - p_t against the mean G_t of the replay's episodes that reached step t;
  // episode: G_0 against the mean G_0; step: r_t = p_(t+1) - p_t against the mean r_t. One spread
  // over all of them scales the advantages.
  size_t longest = 0;
  for (const auto& e : episodes_) longest = std::max(longest, e.steps());
  std::vector<double> sum(longest, 0.0);
  std::vector<int> count(longest, 0);
  auto credited = [this](const ReplayEpisode& e, size_t t) {  // what step t is credited with
    switch (config_.credit) {
      case Credit::episode: return e.progress.back() - e.progress.front();
      case Credit::to_go: return e.progress.back() - e.progress[t];
      case Credit::step: break;
    }
    return e.progress[t + 1] - e.progress[t];
  };
  for (const auto& e : episodes_)
    for (size_t t = 0; t < e.steps(); ++t) sum[t] += credited(e, t), ++count[t];
  double sq = 0.0;
  size_t n = 0;
  for (auto& e : episodes_) {
    e.advantage.resize(static_cast<Eigen::Index>(e.steps()));
    for (size_t t = 0; t < e.steps(); ++t) {
      const double centred = credited(e, t) - sum[t] / count[t];
      e.advantage[static_cast<Eigen::Index>(t)] = centred;
      sq += centred * centred, ++n;
    }
  }
  const double spread = std::max(config_.advantage_std_floor, n ? std::sqrt(sq / static_cast<double>(n)) : 0.0);
  for (auto& e : episodes_) e.advantage /= spread;
}

void EpisodeReplay::sample(size_t n, Rng& rng, policy::Matrix& features, policy::TokenMatrix& tokens,
                           Eigen::VectorXd& logp_old, Eigen::VectorXd& advantage) const {
  assert(!empty());
  const Eigen::Index rows = static_cast<Eigen::Index>(n);
  features.resize(rows, episodes_.front().features.cols());
  tokens.resize(rows, episodes_.front().tokens.cols());
  logp_old.resize(rows);
  advantage.resize(rows);
  for (Eigen::Index i = 0; i < rows; ++i) {
    size_t k = rng.below(static_cast<uint32_t>(transitions_));
    size_t e = 0;
    while (k >= episodes_[e].steps()) k -= episodes_[e++].steps();
    const ReplayEpisode& ep = episodes_[e];
    const Eigen::Index r = static_cast<Eigen::Index>(k);
    features.row(i) = ep.features.row(r);
    tokens.row(i) = ep.tokens.row(r);
    logp_old[i] = ep.logp_old[r];
    advantage[i] = ep.advantage[r];
  }
}

double DeployGuard::window_mean() const {
  return window_.empty() ? 0.0 : std::accumulate(window_.begin(), window_.end(), 0.0) / static_cast<double>(window_.size());
}

DeployGuard::Decision DeployGuard::after_episode(double progress_return) {
  if (episodes_ < config_.warmup_episodes) {
    ++episodes_;
    base_sum_ += progress_return, base_sq_ += progress_return * progress_return;
    return Decision::warm_up;
  }
  ++episodes_;
  window_.push_back(progress_return);
  if (static_cast<int>(window_.size()) > config_.guard_window) window_.pop_front();
  if (static_cast<int>(window_.size()) < config_.guard_window) return Decision::keep;
  const double mean = window_mean(), base = base_mean();
  // Standard error of (window mean - base mean) from the two samples' variances.
  const int nb = std::max(1, config_.warmup_episodes);
  const double base_var = nb > 1 ? std::max(0.0, (base_sq_ - nb * base * base) / (nb - 1)) : 0.0;
  double window_var = 0;
  for (double r : window_) window_var += (r - mean) * (r - mean);
  const double nw = static_cast<double>(window_.size());
  window_var = nw > 1 ? window_var / (nw - 1) : 0.0;
  const double se = std::sqrt(base_var / nb + window_var / nw);
  const double margin = std::max(config_.guard_margin, config_.guard_z * se);
  if (mean < base - margin) {
    char why[200];
    std::snprintf(why, sizeof why,
                  "the last %d episodes' mean progress return %.3f is below the base policy's %.3f by more than %.3f "
                  "(%.1f standard errors)", config_.guard_window, mean, base, margin, (base - mean) / std::max(se, 1e-12));
    reason_ = why;
    ++rollbacks_;
    window_.clear();  // the restored adapter gets a window of its own before it can be judged
    return Decision::roll_back;
  }
  return mean >= base ? Decision::trust : Decision::keep;
}

}  // namespace ttvla::learner
