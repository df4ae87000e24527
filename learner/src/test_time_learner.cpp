// TestTimeLearner: see test_time_learner.h.
#include "ttvla/learner/test_time_learner.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "ttvla/learner/ppo.h"

namespace ttvla::learner {
namespace {

policy::CompactVla with_adapter(policy::CompactVla model, const TestTimeLearnerConfig& config) {
  if (model.has_lora()) throw std::invalid_argument("TestTimeLearner: the base model must come without an adapter");
  Rng rng(config.lora_seed);
  model.attach_lora(config.lora, rng);
  return model;
}

}  // namespace

LearnerMode learner_mode_from_name(const std::string& name) {
  if (name == "ttvla") return LearnerMode::per_episode;
  if (name == "deploy") return LearnerMode::deploy;
  throw std::invalid_argument("learner mode '" + name + "': not one of ttvla, deploy");
}

TestTimeLearner::TestTimeLearner(policy::CompactVla base, const TestTimeLearnerConfig& config)
    : base_(base),
      model_(with_adapter(std::move(base), config)),
      config_(config),
      buffer_(config.buffer),
      ppo_model_(model_, config.buffer.capacity),
      updater_(ppo_model_, config.ppo),
      replay_(config.deploy),
      guard_(config.deploy) {
  if (config.ttrl_candidates < 0 || (config.ttrl_candidates > 0 && config.ppo.advantage != AdvantageMode::progress))
    throw std::invalid_argument("test-time learner: TTRL needs ttrl_candidates >= 1 and the plain reward advantage");
  if (config.entropy_minimisation && config.ttrl_candidates > 0)
    throw std::invalid_argument("test-time learner: entropy minimisation and TTRL are two baselines, not one");
  const DeployConfig& d = config.deploy;
  if (config.mode == LearnerMode::deploy) {
    if (config.ttrl_candidates > 0 || config.entropy_minimisation)
      throw std::invalid_argument("test-time learner: TTRL and entropy minimisation are per-episode modes");
    if (d.replay_episodes < 1 || d.minibatch < 1 || d.guard_window < 1 || d.warmup_episodes < 0 ||
        !(d.kl_coef >= 0) || !(d.kl_max > 0) || !(d.advantage_std_floor > 0) || !(d.guard_margin >= 0) ||
        !(d.lr > 0))
      throw std::invalid_argument(
          "test-time learner: deploy needs replay_episodes, minibatch and guard_window >= 1, warmup_episodes >= 0, "
          "kl_coef >= 0, kl_max > 0, advantage_std_floor > 0, guard_margin >= 0 and lr > 0");
  }
  base_model_id_ = model_.base_model_id();  // of the base tensors only, as the inference service's
  initial_adapter_ = model_.export_adapter(base_model_id_);
  trusted_adapter_ = initial_adapter_;
  model_.init_grad(step_grad_);
  step_params_ = model_.lora_params(step_grad_);
  policy::AdamWConfig adam = config.ppo.adam;
  if (config.mode == LearnerMode::deploy) adam.lr = config.deploy.lr;
  step_optimiser_.emplace(adam, step_params_);
  step_snapshot_.resize(step_params_.size());
  for (size_t i = 0; i < step_params_.size(); ++i) step_snapshot_[i].resize(step_params_[i].size);
}

std::vector<std::string> advantage_option_names() {
  std::vector<std::string> names;
  for (const auto& [name, mode] : advantage_modes()) names.push_back(name);
  names.push_back("ttrl");
  names.push_back("entropy");
  return names;
}

void TestTimeLearner::begin_episode(uint64_t episode_id, uint32_t horizon, bool continual, uint64_t episode_seed) {
  // deploy: an episode whose last transition never joined enters the replay with what it has.
  if (config_.mode == LearnerMode::deploy && continual && buffer_.episode()) finish_deploy_episode();
  buffer_.begin_episode(episode_id, horizon);
  ppo_model_.clear();
  episode_seed_ = episode_seed;
  ttrl_rng_ = Rng(config_.lora_seed ^ (episode_seed * 0x9e3779b97f4a7c15ULL), 0x771);
  horizon_ = horizon, episode_transitions_ = 0;
  current_ = {};
  current_.episode_id = episode_id;
  current_rows_.clear(), current_tokens_.clear(), current_logp_.clear();
  if (continual) return;
  // Same shapes: the LoRA buffers stay in place, so the updater's parameter views stay valid.
  model_.import_adapter(initial_adapter_, "the initial adapter", base_model_id_);
  updater_.reset();
  version_ = 0;
  replay_.clear();
  guard_.reset();
  trusted_adapter_ = initial_adapter_;
  step_optimiser_->reset();
}

void TestTimeLearner::end_episode() {
  if (config_.mode == LearnerMode::deploy && buffer_.episode()) finish_deploy_episode();
  buffer_.end_episode();
  ppo_model_.clear();
}

std::string TestTimeLearner::check_observation(const policy::VlaInput& input) const {
  return model_.check_input(input);
}

Verdict TestTimeLearner::add_observation(uint64_t episode_id, uint32_t step, const policy::VlaInput& input) {
  if (buffer_.episode() != episode_id)
    return buffer_.add(ObservationPart{episode_id, step, 0});  // the buffer's verdict, no trunk run
  const ObservationHandle handle = ppo_model_.add_observation(input);
  return buffer_.add(ObservationPart{episode_id, step, handle});
}

PolicyShift TestTimeLearner::shift_of(const policy::Matrix& before, const policy::Matrix& after,
                                      const policy::Matrix& base, const Eigen::VectorXd& advantage) const {
  PolicyShift s;
  s.kl_to_base = mean_grouped_kl(after, base);
  s.kl_step = mean_grouped_kl(after, before);
  s.entropy = mean_group_entropy(after);
  s.adapter_norm = adapter_norm(model_);
  if (advantage.size() > 0) {
    s.advantage_mean = advantage.mean();
    s.advantage_std = std::sqrt((advantage.array() - s.advantage_mean).square().mean());
  }
  return s;
}

void TestTimeLearner::update(std::vector<AdapterUpdate>& out) {
  if (config_.mode == LearnerMode::deploy) return deploy_update(out);
  per_episode_update(out);
}

void TestTimeLearner::per_episode_update(std::vector<AdapterUpdate>& out) {
  while (buffer_.pop_batch(batch_)) {
    AdapterUpdate u;
    ppo_model_.log_prob(batch_);
    lp_before_ = ppo_model_.last_log_probs();
    if (config_.entropy_minimisation) {
      entropy_step(u);
    } else if (config_.ttrl_candidates > 0) {
      candidates_ = ttrl_candidates(batch_, lp_before_, config_.ttrl_candidates, ttrl_rng_);
      u.stats = updater_.update(candidates_, episode_seed_);
    } else {
      u.stats = updater_.update(batch_, episode_seed_);
    }
    if (!u.stats.applied) ++updates_undone_;
    ppo_model_.log_prob(batch_);
    lp_after_ = ppo_model_.last_log_probs();
    ppo_model_.log_probs_under(base_, batch_, base_ws_, lp_base_);
    u.shift = shift_of(lp_before_, lp_after_, lp_base_, u.stats.advantage);
    u.version = ++version_;
    u.episode_id = batch_.back().episode_id;
    u.after_step = batch_.back().step;
    u.adapter = model_.export_adapter(base_model_id_);
    out.push_back(std::move(u));
  }
}

void TestTimeLearner::deploy_update(std::vector<AdapterUpdate>& out) {
  if (buffer_.pop_all(ready_) == 0) return;
  const Eigen::Index width = model_.fusion_features();
  GuardEvent event;
  for (const Transition& t : ready_) {
    const auto row = ppo_model_.feature_row(t.observation);
    current_rows_.insert(current_rows_.end(), row.data(), row.data() + width);
    current_tokens_.insert(current_tokens_.end(), t.tokens.begin(), t.tokens.end());
    current_logp_.push_back(t.logp_old);
    if (current_.progress.empty()) current_.progress.push_back(t.progress);
    current_.progress.push_back(t.next_progress);  // after a gap (a transition never joined) indices run one behind the steps
    ++episode_transitions_;
    // The episode's last transition: it enters the replay before the update it completes.
    if (horizon_ > 0 && t.step + 1 == horizon_) event = finish_deploy_episode();
    // One update per K joined transitions, as TT-VLA's cadence (the inference service waits for it).
    if (episode_transitions_ % config_.buffer.batch_size == 0) {
      AdapterUpdate u;
      u.version = ++version_;
      u.episode_id = t.episode_id;
      u.after_step = t.step;
      if (event.rolled_back) {
        u.held = true;
        u.stats.skipped = "rolled back: the restored adapter is published as it is";
      } else {
        deploy_steps(u);
      }
      if (!u.stats.applied && !u.held) ++updates_undone_;
      if (u.stats.epochs == 0) u.shift.adapter_norm = adapter_norm(model_);  // no step: only the adapter to report
      u.guard = std::move(event.text);
      event = {};
      u.adapter = model_.export_adapter(base_model_id_);
      out.push_back(std::move(u));
    }
  }
}

TestTimeLearner::GuardEvent TestTimeLearner::finish_deploy_episode() {
  if (current_logp_.empty()) return {};
  const Eigen::Index n = static_cast<Eigen::Index>(current_logp_.size()), width = model_.fusion_features();
  ReplayEpisode& e = current_;
  e.features = Eigen::Map<const policy::Matrix>(current_rows_.data(), n, width);
  e.tokens.resize(n, kActionDims);
  for (Eigen::Index i = 0; i < n; ++i)
    for (int d = 0; d < kActionDims; ++d) e.tokens(i, d) = current_tokens_[static_cast<size_t>(i * kActionDims + d)];
  e.logp_old = Eigen::Map<const Eigen::VectorXd>(current_logp_.data(), n);
  e.progress.resize(static_cast<size_t>(n) + 1, e.progress.empty() ? 0.0 : e.progress.back());
  const double ret = e.progress_return();
  const uint64_t id = e.episode_id;
  replay_.add(std::move(e));
  current_ = {};
  current_.episode_id = id;
  current_rows_.clear(), current_tokens_.clear(), current_logp_.clear();
  char line[200];
  switch (guard_.after_episode(ret)) {
    case DeployGuard::Decision::warm_up:
      std::snprintf(line, sizeof line, "warm-up episode: progress return %.3f with the base policy", ret);
      return {false, line};
    case DeployGuard::Decision::keep: return {};
    case DeployGuard::Decision::trust:
      trusted_adapter_ = model_.export_adapter(base_model_id_);
      return {};
    case DeployGuard::Decision::roll_back:
      model_.import_adapter(trusted_adapter_, "the last trusted adapter", base_model_id_);
      step_optimiser_->reset();
      return {true, "rolled back to the last trusted adapter: " + guard_.reason()};
  }
  return {};
}

void TestTimeLearner::deploy_steps(AdapterUpdate& u) {
  PpoUpdateStats& st = u.stats;
  if (!guard_.learning() || replay_.empty()) {
    st.skipped = replay_.empty() ? "warm-up: no completed episode yet" : "warm-up: measuring the base policy";
    u.held = true;
    return;
  }
  const DeployConfig& d = config_.deploy;
  // Draws depend on the seed and the version (counted from the task's first episode) only, not on
  // episode ids, which differ from run to run: lockstep runs repeat exactly.
  Rng rng(config_.lora_seed ^ (uint64_t{u.version} * 0x9e3779b97f4a7c15ULL), 0xd3e);
  for (int epoch = 0; epoch < config_.ppo.epochs; ++epoch) {
    replay_.sample(d.minibatch, rng, mb_features_, mb_tokens_, mb_logp_old_, mb_advantage_);
    for (size_t i = 0; i < step_params_.size(); ++i)
      std::copy(step_params_[i].value, step_params_[i].value + step_params_[i].size, step_snapshot_[i].begin());
    auto undo = [&](const std::string& why) {
      for (size_t i = 0; i < step_params_.size(); ++i)
        std::copy(step_snapshot_[i].begin(), step_snapshot_[i].end(), step_params_[i].value);
      st.skipped = why;
    };
    model_.forward_features(mb_features_, mb_ws_);
    model_.log_prob(mb_ws_, mb_tokens_, mb_logp_);
    lp_before_ = mb_ws_.log_probs;
    base_.forward_features(mb_features_, base_ws_);
    lp_base_ = base_ws_.log_probs;
    PpoResult ppo;
    try {
      ppo = ppo_clip_objective(mb_logp_.cast<double>(), mb_logp_old_, mb_advantage_, config_.ppo.clip_eps);
    } catch (const std::invalid_argument& e) {
      undo(e.what());
      break;
    }
    // d loss / d logits: the clipped objective's, plus beta * mean_i KL(p_i || base_i), whose
    // gradient per group is p (log p - log q - KL_d).
    policy::log_prob_backward(lp_before_, mb_tokens_, ppo.dloss_dlogp.cast<float>(), dlogits_);
    if (d.kl_coef > 0) {
      const int bins = static_cast<int>(lp_before_.cols()) / kActionDims;
      const float beta = static_cast<float>(d.kl_coef / static_cast<double>(mb_features_.rows()));
      for (Eigen::Index i = 0; i < lp_before_.rows(); ++i)
        for (int g = 0; g < kActionDims; ++g) {
          const auto lp = lp_before_.row(i).segment(g * bins, bins).array();
          const auto diff = lp - lp_base_.row(i).segment(g * bins, bins).array();
          const float kl = (lp.exp() * diff).sum();
          dlogits_.row(i).segment(g * bins, bins).array() += beta * lp.exp() * (diff - kl);
        }
    }
    const float norm = step_on_dlogits();
    if (std::isnan(norm)) {
      undo("non-finite gradient");
      break;
    }
    model_.forward_features(mb_features_, mb_ws_);
    lp_after_ = mb_ws_.log_probs;
    const double kl_to_base = mean_grouped_kl(lp_after_, lp_base_);
    if (!lp_after_.allFinite()) {
      undo("non-finite parameter after the step");
      step_optimiser_->reset();
      break;
    }
    if (kl_to_base > d.kl_max) {
      undo("the step would take KL to the base policy to " + std::to_string(kl_to_base) + " nats (bound " +
           std::to_string(d.kl_max) + ")");
      break;
    }
    if (epoch == 0) {
      st.loss = ppo.loss;
      st.clipped_fraction = ppo.clipped_fraction;
      st.inactive_fraction = ppo.inactive_fraction;
      st.ratio_mean = ppo.ratio_mean, st.ratio_min = ppo.ratio_min, st.ratio_max = ppo.ratio_max;
      st.approx_kl = ppo.approx_kl;
      st.grad_norm = norm;
      st.advantage = mb_advantage_;
    }
    ++st.epochs;
    u.shift = shift_of(lp_before_, lp_after_, lp_base_, mb_advantage_);
  }
  st.applied = st.epochs > 0;  // a later epoch undone leaves the earlier ones standing
}

float TestTimeLearner::step_on_dlogits() {
  step_grad_.set_zero();
  model_.backward_logits(dlogits_, mb_ws_, step_grad_, /*train_base=*/false);
  for (const auto& p : step_params_)
    for (size_t i = 0; i < p.size; ++i)
      if (!std::isfinite(p.grad[i])) return std::numeric_limits<float>::quiet_NaN();
  const float norm = policy::clip_grad_norm(
      step_params_, config_.ppo.max_grad_norm > 0 ? config_.ppo.max_grad_norm : std::numeric_limits<float>::infinity());
  step_optimiser_->step();
  return norm;
}

void TestTimeLearner::gather_features(const std::vector<Transition>& batch) {
  mb_features_.resize(static_cast<Eigen::Index>(batch.size()), model_.fusion_features());
  for (size_t i = 0; i < batch.size(); ++i)
    mb_features_.row(static_cast<Eigen::Index>(i)) = ppo_model_.feature_row(batch[i].observation);
}

void TestTimeLearner::entropy_step(AdapterUpdate& u) {
  // loss = mean_i sum_d H(pi_d(. | o_i)); entropy_backward gives d(sum_i w_i H_i) / d logits.
  gather_features(batch_);
  model_.forward_features(mb_features_, mb_ws_);
  const Eigen::Index n = mb_features_.rows();
  policy::entropy_backward(mb_ws_.log_probs, kActionDims, policy::Vector::Constant(n, 1.0f / static_cast<float>(n)),
                           dlogits_);
  for (size_t i = 0; i < step_params_.size(); ++i)
    std::copy(step_params_[i].value, step_params_[i].value + step_params_[i].size, step_snapshot_[i].begin());
  const float norm = step_on_dlogits();
  if (std::isnan(norm)) {
    u.stats.skipped = "non-finite gradient";
    return;
  }
  model_.forward_features(mb_features_, mb_ws_);
  if (!mb_ws_.log_probs.allFinite()) {
    for (size_t i = 0; i < step_params_.size(); ++i)
      std::copy(step_snapshot_[i].begin(), step_snapshot_[i].end(), step_params_[i].value);
    step_optimiser_->reset();
    u.stats.skipped = "non-finite parameter after the step";
    return;
  }
  u.stats.applied = true;
  u.stats.epochs = 1;
  u.stats.grad_norm = norm;
}

std::vector<Transition> ttrl_candidates(const std::vector<Transition>& batch, const policy::Matrix& log_probs,
                                        int candidates, Rng& rng) {
  constexpr int kDims = policy::ActionTokenizer::kDims, kBins = 256;
  assert(log_probs.rows() == static_cast<Eigen::Index>(batch.size()) && log_probs.cols() == kDims * kBins);
  std::vector<Transition> out;
  out.reserve(batch.size() * static_cast<size_t>(candidates));
  std::vector<std::array<uint8_t, kDims>> drawn(static_cast<size_t>(candidates));
  std::array<double, kBins> prob{};
  for (size_t i = 0; i < batch.size(); ++i) {
    std::array<uint8_t, kDims> vote{};
    for (int d = 0; d < kDims; ++d) {
      for (int k = 0; k < kBins; ++k)  // once per dimension: every candidate draws from them
        prob[k] = std::exp(static_cast<double>(log_probs(static_cast<Eigen::Index>(i), d * kBins + k)));
      std::array<int, kBins> count{};
      for (int c = 0; c < candidates; ++c) {  // inverse CDF of softmax(logits_d)
        double u = rng.uniform(), cdf = 0;
        int k = 0;
        for (; k < kBins - 1; ++k) {
          cdf += prob[k];
          if (u < cdf) break;
        }
        drawn[static_cast<size_t>(c)][d] = static_cast<uint8_t>(k);
        ++count[k];
      }
      vote[d] = static_cast<uint8_t>(std::max_element(count.begin(), count.end()) - count.begin());
    }
    for (int c = 0; c < candidates; ++c) {
      Transition t = batch[i];
      t.tokens.assign(drawn[static_cast<size_t>(c)].begin(), drawn[static_cast<size_t>(c)].end());
      int matches = 0;
      t.logp_old = 0;
      for (int d = 0; d < kDims; ++d) {
        matches += t.tokens[static_cast<size_t>(d)] == vote[d];
        t.logp_old += log_probs(static_cast<Eigen::Index>(i), d * kBins + t.tokens[static_cast<size_t>(d)]);
      }
      t.reward = static_cast<double>(matches) / kDims;
      out.push_back(std::move(t));
    }
  }
  return out;
}

}  // namespace ttvla::learner
