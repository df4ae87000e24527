// Actor: see actor.h.
#include "ttvla/policy/actor.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>

namespace ttvla::policy {

std::string default_model_path(const std::string& file) {
  const char* dir = std::getenv("TTVLA_MODELS");
  if (dir != nullptr && dir[0] != '\0') return (std::filesystem::path(dir) / file).string();
  return std::string(TTVLA_SOURCE_MODELS_DIR) + "/" + file;
}

Actor::Actor(CompactVla model, const ActorConfig& config) : model_(std::move(model)), config_(config) {
  if (!(config.temperature > 0) || !std::isfinite(config.temperature))
    throw std::invalid_argument("actor: temperature must be a positive number");
  if (model_.has_lora()) throw std::invalid_argument("actor: the base model must come without an adapter");
  base_model_id_ = model_.base_model_id();
  Rng rng(config.sampling_seed);
  model_.attach_lora(config.lora, rng);  // B = 0: the pretrained policy
  base_adapter_ = model_.export_adapter(base_model_id_);
  batch_.resize(1);
}

void Actor::start_episode(uint64_t episode_seed, bool keep_adapter) {
  episode_seed_ = episode_seed;
  if (!keep_adapter) model_.import_adapter(base_adapter_, "the base adapter", base_model_id_);
}

std::string Actor::check(const uint8_t* rgb, int width, int height, const float* proprio, int expected_width,
                         int expected_height) const {
  static const std::vector<int32_t> start_token = {0};
  return model_.check_input({rgb, width, height, proprio, &start_token}, expected_width, expected_height);
}

const std::vector<int32_t>& Actor::encode_instruction(std::string_view text) {
  if (text != cached_text_ || cached_tokens_.empty()) {
    cached_text_ = text;
    model_.tokenizer.encode(cached_text_, cached_tokens_);
  }
  return cached_tokens_;
}

std::vector<std::string> Actor::unknown_words(const std::string& text) const {
  return model_.tokenizer.unknown_words(text);
}

ActResult Actor::act(const uint8_t* rgb, int width, int height, const float* proprio, std::string_view instruction,
                     uint32_t step) {
  batch_[0] = {rgb, width, height, proprio, &encode_instruction(instruction)};
  model_.forward(batch_, ws_);
  Rng rng = Rng(config_.sampling_seed ^ episode_seed_).fork(step);
  sample_tokens(ws_.logits, ActionTokenizer::kDims, config_.temperature, config_.greedy, rng, tokens_, &logp_);
  ActResult r;
  for (int d = 0; d < ActionTokenizer::kDims; ++d) r.tokens[d] = tokens_(0, d);
  r.action = model_.actions.decode(r.tokens);
  r.logp = logp_(0);
  return r;
}

void Actor::set_adapter(const Safetensors& adapter, const std::string& source) {
  model_.import_adapter(adapter, source, base_model_id_);
}

}  // namespace ttvla::policy
