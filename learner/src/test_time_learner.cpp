// TestTimeLearner: see test_time_learner.h.
#include "ttvla/learner/test_time_learner.h"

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
  base_model_id_ = model_.base_model_id();  // of the base tensors only, as the inference service's
  initial_adapter_ = model_.export_adapter(base_model_id_);
}

void TestTimeLearner::begin_episode(uint64_t episode_id, uint32_t horizon, bool continual) {
  buffer_.begin_episode(episode_id, horizon);
  ppo_model_.clear();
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
    u.stats = updater_.update(batch_);
    if (!u.stats.applied) ++updates_undone_;
    u.version = ++version_;
    u.episode_id = batch_.back().episode_id;
    u.after_step = batch_.back().step;
    u.adapter = model_.export_adapter(base_model_id_);
    out.push_back(std::move(u));
  }
}

}  // namespace ttvla::learner
