// The compact VLA's layers with exact backward passes: Conv2d (im2col + GEMM, LoRA-capable),
// ReLU, FiLM, SpatialSoftmax keypoints, and the grouped log-softmax of the action heads with
// log pi(a|o) = sum_d log_softmax(z_d)[a_d] and its (per-sample weighted) gradient.
//
// Feature maps are NHWC, stored as a row-major Matrix with one row per pixel (rows = n*h*w,
// cols = c), so a 1x1 operation is a GEMM and im2col rows are contiguous copies.
// Workspaces are passed in and resized only when a shape changes (no steady-state allocation).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ttvla/policy/lora_linear.h"

namespace ttvla::policy {

using TokenMatrix = Eigen::Matrix<int32_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct ImageShape {
  int n = 0, h = 0, w = 0, c = 0;
  int pixels() const { return h * w; }
  int rows() const { return n * h * w; }
  bool operator==(const ImageShape& o) const { return n == o.n && h == o.h && w == o.w && c == o.c; }
};

struct Conv2dConfig {
  int in_channels = 0;
  int out_channels = 0;
  int kernel = 3;  // square kernel
  int stride = 1;
  int padding = 0;  // zero padding on every side
};

// 2-D convolution as a LoraLinear over im2col patches: the weight is out x (kernel^2 * in) with
// columns ordered (ky, kx, c). LoRA on a conv is then LoRA on that matrix (as PEFT does).
class Conv2d {
 public:
  struct Workspace {
    Matrix col;   // im2col patches: out_rows x (kernel^2 * in)
    Matrix xa;    // LoRA intermediate
    Matrix dcol;  // backward only
  };

  Conv2d() = default;
  Conv2d(std::string name, const Conv2dConfig& config);

  ImageShape output_shape(const ImageShape& in) const;
  // torch.nn.Conv2d's default initialisation (U(-1/sqrt(fan_in), 1/sqrt(fan_in))).
  void init_base(Rng& rng) { linear.init_base(rng); }
  void forward(const Matrix& x, const ImageShape& in, Matrix& y, Workspace& ws) const;
  // Uses ws.col/ws.xa from the forward of the same input x. dx (if not null) receives dL/dx.
  void backward(const Matrix& x, const ImageShape& in, const Matrix& dy, Workspace& ws, LoraLinearGrad& grad, Matrix* dx,
                bool train_base) const;

  const Conv2dConfig& config() const { return config_; }
  LoraLinear linear;

 private:
  bool pointwise() const { return config_.kernel == 1 && config_.stride == 1 && config_.padding == 0; }
  void im2col(const Matrix& x, const ImageShape& in, Matrix& col) const;
  void col2im(const Matrix& dcol, const ImageShape& in, Matrix& dx) const;
  Conv2dConfig config_;
};

// y = max(x, 0); dx = dy where y > 0 (dx may alias dy).
void relu_forward(const Matrix& x, Matrix& y);
void relu_inplace(Matrix& x);
void relu_backward(const Matrix& y, const Matrix& dy, Matrix& dx);

// FiLM (Perez et al.): y[n, p, c] = (1 + gamma[n, c]) x[n, p, c] + beta[n, c] with
// [gamma, beta] = linear(cond[n]); the 1 + gamma form makes a zero-initialised layer the identity.
class Film {
 public:
  struct Workspace {
    Matrix gb;  // n x 2c: gamma then beta
    Matrix xa;
    Matrix dgb;
  };

  Film() = default;
  Film(std::string name, int cond_features, int channels);
  int channels() const { return linear.out_features() / 2; }
  void forward(const Matrix& x, const ImageShape& shape, const Matrix& cond, Matrix& y, Workspace& ws) const;
  void backward(const Matrix& x, const ImageShape& shape, const Matrix& cond, const Matrix& dy, Workspace& ws,
                LoraLinearGrad& grad, Matrix* dx, Matrix* dcond, bool train_base) const;

  LoraLinear linear;  // cond_features -> 2 * channels
};

// Spatial softmax (Levine et al. 2016): per sample and channel, p = softmax over pixels of
// x / temperature, and the keypoint is the expected image coordinate, both axes in [-1, 1]
// (pixel centres at linspace(-1, 1, w) and linspace(-1, 1, h)). Output n x 2c, interleaved
// (x_0, y_0, x_1, y_1, ...).
class SpatialSoftmax {
 public:
  explicit SpatialSoftmax(float temperature = 1.0f) : temperature_(temperature) {}
  float temperature() const { return temperature_; }
  // `softmax` (rows x c, like x) is kept for backward.
  void forward(const Matrix& x, const ImageShape& shape, Matrix& keypoints, Matrix& softmax) const;
  void backward(const ImageShape& shape, const Matrix& softmax, const Matrix& keypoints, const Matrix& dkeypoints,
                Matrix& dx) const;

 private:
  float temperature_;
};

// Embedding bag (mean), the instruction encoder: out row s = the mean of the table rows
// tokens[s] (each non-empty and in range, asserted). backward adds dout row s / |tokens[s]| to
// each of those rows of dtable.
void embedding_bag_forward(const Matrix& table, const std::vector<std::vector<int32_t>>& tokens, Matrix& out);
void embedding_bag_backward(const std::vector<std::vector<int32_t>>& tokens, const Matrix& dout, Matrix& dtable);

// Action heads. logits: n x (groups * bins); group d occupies columns [d * bins, (d + 1) * bins).
void grouped_log_softmax(const Matrix& logits, int groups, Matrix& log_probs);
// logp[i] = sum_d log_probs[i, d * bins + tokens(i, d)]; groups = tokens.cols().
void gather_log_prob(const Matrix& log_probs, const TokenMatrix& tokens, Vector& logp);
// Gradient of sum_i weight[i] * logp[i] with respect to the logits:
// dlogits[i, d, k] = weight[i] * (1[k == tokens(i, d)] - softmax_k).
void log_prob_backward(const Matrix& log_probs, const TokenMatrix& tokens, const Vector& weight, Matrix& dlogits);
// Per-sample entropy of the factorised action distribution, summed over the groups.
void grouped_entropy(const Matrix& log_probs, int groups, Vector& entropy);
// Gradient of sum_i weight[i] * entropy[i]: dlogits[i, d, k] = -weight[i] p_k (log p_k + H_d)
// (for the entropy-minimisation baseline and entropy bonuses).
void entropy_backward(const Matrix& log_probs, int groups, const Vector& weight, Matrix& dlogits);

// Draws one token per group from softmax(logits_d / temperature) (temperature > 0) by inverse
// CDF with one rng.uniform() per group, or takes the argmax when greedy (no draws). logp (if not
// null) receives the chosen tokens' log-probability under softmax(logits / temperature).
// Allocation-free once `tokens` and `logp` have their shapes.
void sample_tokens(const Matrix& logits, int groups, float temperature, bool greedy, Rng& rng, TokenMatrix& tokens,
                   Vector* logp);

}  // namespace ttvla::policy
