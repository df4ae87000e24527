// The learned progress estimator: p_t = Phi(o_0, o_t, l) in [0, 1] from pixels and the
// instruction only (no simulator state, no proprioception), O(1) work per new frame.
//
//   frame (RGB8, any size >= the model's) --area resize--> image_h x image_w x 3 in [-1, 1]
//   conv1 5x5/2 -> ReLU -> conv2 3x3/2 -> FiLM1 -> ReLU -> conv3 3x3 -> FiLM2 -> ReLU
//        -> [spatial-softmax keypoints (2 c3), channel means (c3)] = f(o)        (the trunk)
//   instruction tokens -> embedding bag (mean) -> e (the FiLM conditioning and a head input)
//   [f(o_t), f(o_0), e] -> fc1 -> ReLU -> fc2 -> logit z;  p = sigmoid(z)       (the head)
//
// f(o_0), the episode's first frame, lets the head judge the current scene against the start
// (the staged label measures distances relative to the initial ones). The estimator computes it
// once per episode, so each new frame costs one trunk pass and one head pass.
// Trained by `ttvla train progress` on demonstrations and failed rollouts with the simulator's
// staged progress as soft labels: binary cross-entropy, exact backward, AdamW.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "ttvla/policy/augmentation.h"
#include "ttvla/policy/layers.h"
#include "ttvla/policy/safetensors.h"
#include "ttvla/policy/tokenizer.h"

namespace ttvla::progress {

using policy::ImageShape;
using policy::LoraLinear;
using policy::LoraLinearGrad;
using policy::Matrix;
using policy::ParamRef;
using policy::Vector;

struct ProgressNetConfig {
  int image_w = 128;  // 640x480 / 5
  int image_h = 96;
  std::array<int, 3> channels = {16, 32, 32};
  int embed_dim = 32;
  int hidden = 128;
  float keypoint_temperature = 1.0f;
  policy::InstructionTokenizerConfig tokenizer;  // stored with the vocabulary, not in to_json()

  std::string to_json() const;
  static ProgressNetConfig from_json(const std::string& json, const std::string& source);
};

// Per-sample image augmentation of training (never at inference): the policy's own
// (ttvla/policy/augmentation.h), its settings and its draws.
using ProgressAugmentation = policy::Augmentation;

// One frame of a batch; the pointers must stay valid during the call.
struct FrameInput {
  const uint8_t* rgb = nullptr;  // height x width x 3, top row first
  int width = 0, height = 0;
  const std::vector<int32_t>* instruction = nullptr;  // InstructionTokenizer::encode output
};

// Trunk activations of one batch (and backward scratch). Resized only when the batch changes.
struct TrunkWorkspace {
  int batch = 0;
  std::vector<uint8_t> resized;     // one frame at the model's size (cv::resize target)
  std::vector<float> shifted;       // augmentation scratch
  Matrix image;                     // n*h*w x 3
  ImageShape shape[4];              // image, conv1..conv3 outputs
  Matrix conv_out[3], act[3], film_in[2];
  policy::Conv2d::Workspace conv_ws[3];
  policy::Film::Workspace film_ws[2];
  Matrix keypoints, softmax;
  Matrix embedding;                 // n x embed_dim
  std::vector<std::vector<int32_t>> instruction_tokens;
  Matrix features;                  // n x feature_dim: [keypoints, channel means]
  // backward
  Matrix dkeypoints, dact[3], dpre[3], dfilm_in[2], dcond, dembedding;
};

struct HeadWorkspace {
  Matrix input;   // n x (2 feature_dim + embed_dim)
  Matrix h1, xa1, logit, xa2;
  Matrix dlogit, dh1, dinput;
};

struct ProgressNetGrad {
  LoraLinearGrad conv[3], film[2], fc1, fc2;
  Matrix embedding;
  void set_zero();
  void add(const ProgressNetGrad& other);
};

class ProgressNet {
 public:
  explicit ProgressNet(const ProgressNetConfig& config = {});
  const ProgressNetConfig& config() const { return config_; }
  void init_base(Rng& rng);

  int feature_dim() const { return 3 * config_.channels[2]; }
  int head_inputs() const { return 2 * feature_dim() + config_.embed_dim; }

  // Why `frame` cannot be fed to the trunk ("" if it can): no pixels, a frame smaller than the
  // model's image, an empty instruction or a token out of range.
  std::string check_input(const FrameInput& frame) const;

  // Trunk features (ws.features, n x feature_dim) and instruction embeddings (ws.embedding) of a
  // batch; with `augmentation`, each sample is augmented with draws from `rng`.
  void trunk(const std::vector<FrameInput>& batch, TrunkWorkspace& ws,
             const ProgressAugmentation* augmentation = nullptr, Rng* rng = nullptr) const;
  // Logits (hs.logit, n x 1) from current features, first-frame features and embeddings.
  void head(const Matrix& current, const Matrix& first, const Matrix& embedding, HeadWorkspace& hs) const;

  // Gradient of sum_i dlogit[i] * z_i: through the head into the current frames' trunk (the
  // first frames' features are inputs, not differentiated) and the embedding. Accumulates.
  void backward(const Vector& dlogit, HeadWorkspace& hs, TrunkWorkspace& ws, ProgressNetGrad& grad) const;

  void init_grad(ProgressNetGrad& grad) const;
  std::vector<ParamRef> params(ProgressNetGrad& grad);

  // Weights with metadata: kind "ttvla-progress", architecture, vocabulary, model_id
  // (content hash of the tensors), training summary (free-form JSON, optional).
  policy::Safetensors to_safetensors() const;
  static ProgressNet from_safetensors(const policy::Safetensors& st, const std::string& source);
  void save(const std::string& path) const { policy::save_safetensors(path, to_safetensors()); }
  static ProgressNet load(const std::string& path) { return from_safetensors(policy::load_safetensors(path), path); }
  std::string model_id() const;

  policy::InstructionTokenizer tokenizer;
  std::string training_summary;  // JSON, stored in the weights' metadata
  Matrix embedding;              // buckets x embed_dim
  policy::Conv2d conv[3];
  policy::Film film[2];
  LoraLinear fc1, fc2;

 private:
  void preprocess(const std::vector<FrameInput>& batch, TrunkWorkspace& ws, const ProgressAugmentation* aug,
                  Rng* rng) const;
  ProgressNetConfig config_;
};

inline float sigmoid(float z) { return 1.0f / (1.0f + std::exp(-z)); }

// Per-episode incremental scoring, as the reward service runs it: reset() at the episode start,
// then score() once per new frame (the first frame's features are kept). Allocation-free after
// the first episode.
class ProgressEstimator {
 public:
  explicit ProgressEstimator(const ProgressNet& net) : net_(net) {}
  // Starts an episode. Throws std::invalid_argument for an empty instruction.
  void reset(const std::string& instruction);
  // Progress of the next frame of the episode (the first call takes it as o_0). Throws
  // std::invalid_argument naming what is wrong with the frame; the state is unchanged then.
  float score(const uint8_t* rgb, int width, int height);
  int frames_scored() const { return frames_; }

 private:
  const ProgressNet& net_;
  std::vector<int32_t> tokens_;
  TrunkWorkspace ws_;
  HeadWorkspace hs_;
  Matrix first_;  // f(o_0)
  std::vector<FrameInput> batch_;
  int frames_ = 0;
};

}  // namespace ttvla::progress
