// A linear layer with an optional LoRA adapter: y = W x + b + (alpha / rank) * B (A x).
// W and b are the frozen base (pretraining trains them; test-time learning does not); A and B
// are the adapter (A gaussian, B zero at reset, so a fresh adapter equals the base model).
// Row-major storage; batches are rows (x: batch x in, y: batch x out).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "ttvla/common/rng.h"
#include "ttvla/policy/optim.h"

namespace ttvla::policy {

using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vector = Eigen::VectorXf;

struct LoraConfig {
  int rank = 32;
  float alpha = 16.0f;
  float scale() const { return alpha / static_cast<float>(rank); }
};

// Gradients of one LoraLinear (same shapes as the parameters they belong to).
struct LoraLinearGrad {
  Matrix dW, dA, dB;
  Vector db;
  void set_zero();
  // this += other (same shapes): per-thread gradients of a data-parallel step, summed.
  void add(const LoraLinearGrad& other);
};

class LoraLinear {
 public:
  LoraLinear() = default;
  // W and b zero, no adapter; call init_base() (or load weights) before use.
  LoraLinear(std::string name, int in_features, int out_features);

  const std::string& name() const { return name_; }
  int in_features() const { return static_cast<int>(W.cols()); }
  int out_features() const { return static_cast<int>(W.rows()); }

  // torch.nn.Linear's default: W and b ~ U(-1/sqrt(in), 1/sqrt(in)).
  void init_base(Rng& rng);
  // Adds an adapter of `config` (A ~ N(0, 1/in) from `rng`, B = 0), replacing any previous one.
  void attach_lora(const LoraConfig& config, Rng& rng);
  // B = 0 (A redrawn from rng): back to the base model's function.
  void reset_lora(Rng& rng);
  // W += scale * B A, then the adapter is detached.
  void merge_lora();
  bool has_lora() const { return A.size() > 0; }

  // y = x W^T + b + scale * (x A^T) B^T. `xa` receives x A^T (batch x rank), needed by backward.
  // y and xa are resized only when their shape changes (no allocation in the steady state).
  void forward(const Matrix& x, Matrix& y, Matrix& xa) const;
  // Given dL/dy, accumulates dL/dW, db (if train_base), dA, dB (if has_lora) into `grad`
  // and writes dL/dx into `dx` (if not null). Empty members of `grad` are sized and zeroed first.
  void backward(const Matrix& x, const Matrix& xa, const Matrix& dy, LoraLinearGrad& grad, Matrix* dx,
                bool train_base) const;

  // Sizes `grad` like this layer's parameters (dA/dB empty without an adapter) and zeroes it.
  void init_grad(LoraLinearGrad& grad) const;
  // Parameter/gradient views for an optimiser, named "<name>.lora_A", "<name>.lora_B" and
  // "<name>.weight", "<name>.bias". `grad` must be sized (init_grad) and outlive the refs.
  void append_lora_params(LoraLinearGrad& grad, std::vector<ParamRef>& out);
  void append_base_params(LoraLinearGrad& grad, std::vector<ParamRef>& out);

  // Parameters (public: optimisers, serialisation and tests address them directly).
  Matrix W;  // out x in
  Vector b;  // out
  Matrix A;  // rank x in
  Matrix B;  // out x rank
  LoraConfig lora;

 private:
  std::string name_;
};

}  // namespace ttvla::policy
