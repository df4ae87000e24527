// CompactVla: the compact vision-language-action policy on Eigen.
//
//   frame (any size, RGB8 HWC, top row first) --area resize--> image_h x image_w x 3 in [-1, 1]
//   conv1 5x5/2 -> ReLU -> conv2 3x3/2 -> FiLM1 -> ReLU -> conv3 3x3 -> FiLM2 -> ReLU
//        -> conv4 3x3 -> FiLM3 -> ReLU -> spatial softmax -> 2 * c4 keypoints
//   instruction tokens -> embedding bag (mean) -> e (the FiLM conditioning and a fusion input)
//   [keypoints, standardised proprio, e] -> fc1 -> ReLU -> fc2 -> ReLU -> head -> 7 x 256 logits
//
// log pi(a|o) = sum_d log_softmax(logits_d)[a_d]. Every conv, FiLM and fc layer is a LoraLinear,
// so LoRA can target any of them by name (default: fc1, fc2, head). The backward pass returns
// the gradient of sum_i w_i log pi(a_i|o_i) (w: per-sample weights, e.g. PPO's) with respect to
// the LoRA parameters, and with train_base also to the base weights (behaviour cloning); it only
// descends as deep as the earliest layer that needs a gradient.
// Workspaces keep every activation; after the first call with a given batch size, forward does
// not allocate.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "ttvla/policy/augmentation.h"
#include "ttvla/policy/layers.h"
#include "ttvla/policy/safetensors.h"
#include "ttvla/policy/tokenizer.h"

namespace ttvla::policy {

struct CompactVlaConfig {
  int image_w = 128;  // 640x480 / 5: area resize by an integer factor, aspect kept
  int image_h = 96;
  std::array<int, 4> channels = {32, 32, 64, 64};
  int embed_dim = 64;
  int hidden = 256;
  int proprio_dims = 8;
  float keypoint_temperature = 1.0f;
  InstructionTokenizerConfig tokenizer;

  std::string to_json() const;
  static CompactVlaConfig from_json(const std::string& json, const std::string& source);
};

// "fc1,fc2,head" -> {"fc1", "fc2", "head"} (command lines and metadata name layer lists so).
std::vector<std::string> parse_layer_list(const std::string& csv);

struct LoraTargets {
  std::vector<std::string> layers = {"fc1", "fc2", "head"};
  LoraConfig config;  // r = 32, alpha = 16
};

// One observation of a batch. The pointers must stay valid during forward.
struct VlaInput {
  const uint8_t* rgb = nullptr;  // height x width x 3, row-major, top row first
  int width = 0, height = 0;
  const float* proprio = nullptr;                     // proprio_dims values
  const std::vector<int32_t>* instruction = nullptr;  // InstructionTokenizer::encode output
};

// Activations of one batch (and backward scratch).
struct VlaWorkspace {
  int batch = 0;
  bool has_trunk = false;  // false after forward_features (no vision activations)
  // Preprocessing: separable area-resize taps, valid for (taps_in_w, taps_in_h).
  int taps_in_w = 0, taps_in_h = 0;
  std::vector<int> tap_x_first, tap_x_offset, tap_x_count, tap_y_first, tap_y_offset, tap_y_count;
  std::vector<float> tap_x_weight, tap_y_weight;
  std::vector<float> row_pass;  // in_h x image_w x 3
  std::vector<uint16_t> column_sums;  // integer-factor path: one input row's f-row sums
  Matrix image;                 // n*h*w x 3
  std::vector<float> augment_scratch;
  ImageShape shape[5];          // image, conv1..conv4 outputs
  Matrix conv_out[4], act[4];   // conv outputs (pre-activation; FiLM outputs for 2..4) and ReLUs
  Matrix film_in[3];            // conv2..4 raw outputs (FiLM inputs)
  Conv2d::Workspace conv_ws[4];
  Film::Workspace film_ws[3];
  Matrix keypoints, softmax;
  Matrix embedding;             // n x embed_dim
  std::vector<std::vector<int32_t>> instruction_tokens;  // copies, for the embedding's backward
  Matrix fused, h1, h2, logits, log_probs;
  Matrix xa_fc1, xa_fc2, xa_head;
  // backward scratch
  Matrix dlogits, dh2, dh1, dfused, dkeypoints, dcond, dembedding;
  Matrix dact[4], dpre[4], dfilm_in[3];  // dL/d act[i], dL/d conv_out[i], dL/d film_in[i]
};

struct CompactVlaGrad {
  LoraLinearGrad conv[4], film[3], fc1, fc2, head;
  Matrix embedding;  // buckets x embed_dim (base only)
  void set_zero();
  // this += other (same shapes): per-thread gradients of a data-parallel step, summed.
  void add(const CompactVlaGrad& other);
};

class CompactVla {
 public:
  explicit CompactVla(const CompactVlaConfig& config = {});

  const CompactVlaConfig& config() const { return config_; }
  // Base initialisation (torch defaults; embedding N(0, 1); FiLM zero = identity).
  void init_base(Rng& rng);

  // LoRA life cycle over the targeted layers. Unknown layer names throw std::invalid_argument.
  void attach_lora(const LoraTargets& targets, Rng& rng);
  void reset_lora(Rng& rng);
  void merge_lora();
  bool has_lora() const;
  std::vector<std::string> lora_layers() const;

  // Why `input` cannot be fed to forward (empty string if it can): missing buffers, a frame
  // other than expected_width x expected_height (0: any size at least the model's image size),
  // non-finite proprio, empty or out-of-range instruction tokens. forward itself only asserts.
  std::string check_input(const VlaInput& input, int expected_width = 0, int expected_height = 0) const;

  // Logits (ws.logits) and per-group log-probabilities (ws.log_probs) of a batch.
  void forward(const std::vector<VlaInput>& batch, VlaWorkspace& ws) const;
  // The same with training augmentation drawn from `rng` (behaviour cloning).
  void forward(const std::vector<VlaInput>& batch, VlaWorkspace& ws, const Augmentation& aug, Rng& rng) const;
  // The fusion MLP and heads only, from fusion inputs saved from an earlier forward (ws.fused rows:
  // keypoints, standardised proprio, instruction embedding). While the adapter lives above them
  // (features_frozen()), they do not change during test-time learning, so a learner keeps one
  // row per transition and recomputes log-probabilities and gradients without the vision trunk.
  void forward_features(const Matrix& fused, VlaWorkspace& ws) const;
  // True when no layer below fc1 carries an adapter (the fusion inputs are adapter-independent).
  bool features_frozen() const;
  int fusion_features() const { return fc1.in_features(); }

  // logp[i] = log pi(tokens_i | o_i) for the batch of the last forward(ws).
  void log_prob(const VlaWorkspace& ws, const TokenMatrix& tokens, Vector& logp) const;
  // Accumulates d(sum_i weight[i] logp[i]) into grad (LoRA parameters; base too if train_base).
  // After forward_features, only layers from fc1 up can receive gradients (asserted).
  // extra_dh1 (optional, batch x hidden): a gradient w.r.t. fc1's activations (after its ReLU)
  // from an auxiliary head on them, added before descending (behaviour cloning's localisation
  // loss); needs a gradient below fc2 (train_base or an adapter there).
  void backward_log_prob(const TokenMatrix& tokens, const Vector& weight, VlaWorkspace& ws, CompactVlaGrad& grad,
                         bool train_base, const Matrix* extra_dh1 = nullptr) const;
  // The same from any dL/dlogits (batch x 7*256), e.g. entropy_backward's for the
  // entropy-minimisation baseline, or a sum of several terms.
  void backward_logits(const Matrix& dlogits, VlaWorkspace& ws, CompactVlaGrad& grad, bool train_base,
                       const Matrix* extra_dh1 = nullptr) const;

  void init_grad(CompactVlaGrad& grad) const;
  // Views for AdamW / clip_grad_norm; `grad` must be sized by init_grad and outlive them.
  std::vector<ParamRef> lora_params(CompactVlaGrad& grad);
  std::vector<ParamRef> base_params(CompactVlaGrad& grad);

  // Layers by name ("conv1".."conv4", "film1".."film3", "fc1", "fc2", "head"); null if unknown.
  LoraLinear* layer(const std::string& name);
  const LoraLinear* layer(const std::string& name) const;
  static const std::vector<std::string>& layer_names();

  // Base weights with metadata: architecture, action_normalization, vocabulary, base_model_id
  // (content_hash of the base tensors). Adapters are not part of the base file.
  Safetensors to_safetensors() const;
  static CompactVla from_safetensors(const Safetensors& st, const std::string& source);
  void save(const std::string& path) const { save_safetensors(path, to_safetensors()); }
  static CompactVla load(const std::string& path) { return from_safetensors(load_safetensors(path), path); }
  std::string base_model_id() const;

  // Adapter: "<layer>.lora_A" / ".lora_B" tensors, metadata base_model_id, rank, alpha, layers.
  // import_adapter validates base model, names, shapes and finiteness, and throws
  // std::invalid_argument naming `source` (the model is unchanged on error).
  Safetensors export_adapter() const { return export_adapter(base_model_id()); }
  void import_adapter(const Safetensors& adapter, const std::string& source) {
    import_adapter(adapter, source, base_model_id());
  }
  // The same with the base model's id known (hashing the base weights costs ~4 ms): for owners
  // whose base weights do not change, such as the actor and the learner, on every update.
  Safetensors export_adapter(const std::string& base_model_id) const;
  void import_adapter(const Safetensors& adapter, const std::string& source, const std::string& base_model_id);

  InstructionTokenizer tokenizer;
  ActionTokenizer actions;
  Vector proprio_mean, proprio_std;  // standardisation of the proprio input
  // Sets proprio_mean / proprio_std from training observations (std floored at 1e-4 so a
  // constant input, e.g. an unused quaternion component, stays finite). Each row has proprio_dims.
  void fit_proprio(const std::vector<std::vector<float>>& proprio);
  Matrix embedding;                  // buckets x embed_dim
  Conv2d conv[4];
  Film film[3];
  LoraLinear fc1, fc2, head;

 private:
  void preprocess(const std::vector<VlaInput>& batch, VlaWorkspace& ws) const;
  void box_downscale(const std::vector<VlaInput>& batch, int factor, VlaWorkspace& ws) const;
  void forward_mlp(VlaWorkspace& ws) const;
  void forward_preprocessed(const std::vector<VlaInput>& batch, VlaWorkspace& ws) const;
  CompactVlaConfig config_;
};

}  // namespace ttvla::policy
