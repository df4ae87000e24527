// TestTimeLearner: see test_time_learner.h.
#include "ttvla/learner/test_time_learner.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <stdexcept>

namespace ttvla::learner {
namespace {

policy::CompactVla with_adapter(policy::CompactVla model, const TestTimeLearnerConfig& config) {
  if (model.has_lora()) throw std::invalid_argument("TestTimeLearner: the base model must come without an adapter");
  Rng rng(config.lora_seed);
  model.attach_lora(config.lora, rng);
  return model;
}

}  // namespace

TestTimeLearner::TestTimeLearner(policy::CompactVla base, const TestTimeLearnerConfig& config)
    : model_(with_adapter(std::move(base), config)),
      config_(config),
      buffer_(config.buffer),
      ppo_model_(model_, config.buffer.capacity),
      updater_(ppo_model_, config.ppo) {
  if (config.ttrl_candidates < 0 || (config.ttrl_candidates > 0 && config.ppo.advantage != AdvantageMode::progress))
    throw std::invalid_argument("test-time learner: TTRL needs ttrl_candidates >= 1 and the plain reward advantage");
  base_model_id_ = model_.base_model_id();  // of the base tensors only, as the inference service's
  initial_adapter_ = model_.export_adapter(base_model_id_);
}

std::vector<std::string> advantage_option_names() {
  std::vector<std::string> names;
  for (const auto& [name, mode] : advantage_modes()) names.push_back(name);
  names.push_back("ttrl");
  return names;
}

void TestTimeLearner::begin_episode(uint64_t episode_id, uint32_t horizon, bool continual) {
  buffer_.begin_episode(episode_id, horizon);
  ppo_model_.clear();
  ttrl_rng_ = Rng(config_.lora_seed ^ (episode_id * 0x9e3779b97f4a7c15ULL), 0x771);
  if (continual) return;
  // Same shapes: the LoRA buffers stay in place, so the updater's parameter views stay valid.
  model_.import_adapter(initial_adapter_, "the initial adapter", base_model_id_);
  updater_.reset();
  version_ = 0;
}

void TestTimeLearner::end_episode() {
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

void TestTimeLearner::update(std::vector<AdapterUpdate>& out) {
  while (buffer_.pop_batch(batch_)) {
    AdapterUpdate u;
    if (config_.ttrl_candidates > 0) {
      ppo_model_.log_prob(batch_);
      candidates_ = ttrl_candidates(batch_, ppo_model_.last_log_probs(), config_.ttrl_candidates, ttrl_rng_);
      u.stats = updater_.update(candidates_);
    } else {
      u.stats = updater_.update(batch_);
    }
    if (!u.stats.applied) ++updates_undone_;
    u.version = ++version_;
    u.episode_id = batch_.back().episode_id;
    u.after_step = batch_.back().step;
    u.adapter = model_.export_adapter(base_model_id_);
    out.push_back(std::move(u));
  }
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
