// Actor: the acting side of the compact VLA, the core of the ttvla-inference service (no DDS).
// It owns the base model with a LoRA adapter attached (B = 0 at start: exactly the pretrained
// policy), turns one observation into sampled action tokens, the continuous action and their
// log-probability, swaps adapters after validating them, and returns to the base adapter at
// each episode start.
//
// Sampling is reproducible: the draws of step t of an episode come from
// Rng(sampling_seed ^ episode_seed).fork(t), so an episode's actions depend only on its seed, the
// weights and the adapter sequence, never on timing or on what ran before.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "ttvla/policy/model.h"

namespace ttvla::policy {

// Where the shipped weights live: $TTVLA_MODELS/<file> if set, else the source tree's models/.
std::string default_model_path(const std::string& file = "compact_vla.safetensors");

struct ActorConfig {
  float temperature = 1.0f;  // softmax temperature of the action heads
  bool greedy = false;       // argmax instead of sampling (no draws)
  uint64_t sampling_seed = 0;
  LoraTargets lora;          // must match the learner's (names, rank, alpha)
};

struct ActResult {
  ActionTokenizer::Tokens tokens{};
  ActionTokenizer::Action action{};
  float logp = 0;  // log of the tokens' probability under softmax(logits / temperature)
};

class Actor {
 public:
  Actor(CompactVla model, const ActorConfig& config);

  const CompactVla& model() const { return model_; }
  const ActorConfig& config() const { return config_; }
  const std::string& base_model_id() const { return base_model_id_; }

  // Starts an episode: back to the base adapter (unless keep_adapter, continual mode) and the
  // sampling stream of `episode_seed`.
  void start_episode(uint64_t episode_seed, bool keep_adapter = false);

  // Why this observation cannot be acted on ("" if it can): a frame other than
  // expected_width x expected_height (0: any size at least the model's input), non-finite proprio.
  std::string check(const uint8_t* rgb, int width, int height, const float* proprio, int expected_width = 0,
                    int expected_height = 0) const;
  // The tokens of an instruction (cached: the instruction of an episode rarely changes), and
  // the words the tokenizer has never seen in training (reported, never an error).
  const std::vector<int32_t>& encode_instruction(std::string_view text);
  std::vector<std::string> unknown_words(const std::string& text) const;

  // One action for step `step` of the current episode. The input must pass check().
  ActResult act(const uint8_t* rgb, int width, int height, const float* proprio, std::string_view instruction,
                uint32_t step);

  // Replaces the adapter. Throws std::invalid_argument (naming `source`) if it is for another base
  // model, other layers, other shapes or has non-finite values; the current adapter then stays.
  void set_adapter(const Safetensors& adapter, const std::string& source);
  // The base adapter (B = 0): what start_episode returns to.
  const Safetensors& base_adapter() const { return base_adapter_; }

 private:
  CompactVla model_;
  ActorConfig config_;
  std::string base_model_id_;
  Safetensors base_adapter_;
  VlaWorkspace ws_;
  std::vector<VlaInput> batch_;
  TokenMatrix tokens_;
  Vector logp_;
  uint64_t episode_seed_ = 0;
  std::string cached_text_;
  std::vector<int32_t> cached_tokens_;
};

}  // namespace ttvla::policy
