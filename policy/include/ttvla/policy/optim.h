// Optimisation: AdamW (decoupled weight decay, as torch.optim.AdamW) and global-norm gradient
// clipping (as torch.nn.utils.clip_grad_norm_), over a list of parameter/gradient buffers.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "ttvla/policy/safetensors.h"

namespace ttvla::policy {

// One parameter tensor and its gradient, both `size` floats (the optimiser does not own them).
struct ParamRef {
  std::string name;
  float* value = nullptr;
  float* grad = nullptr;
  size_t size = 0;
};

struct AdamWConfig {
  float lr = 1e-4f;
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-8f;
  float weight_decay = 0.0f;
};

class AdamW {
 public:
  AdamW(const AdamWConfig& config, std::vector<ParamRef> params);
  // One step: p -= lr * wd * p; m, v updated; p -= lr * m_hat / (sqrt(v_hat) + eps).
  void step();
  // Zeroes the moments and the step count (per-episode reset of test-time learning).
  void reset();
  int steps_taken() const { return t_; }
  const AdamWConfig& config() const { return config_; }
  // Learning-rate schedules change it between steps.
  void set_lr(float lr) { config_.lr = lr; }

  // Checkpoint/resume: tensors "<param>.exp_avg", "<param>.exp_avg_sq" and metadata "step".
  // load_state throws std::invalid_argument naming `source` if names or sizes differ.
  Safetensors state() const;
  void load_state(const Safetensors& state, const std::string& source);

 private:
  AdamWConfig config_;
  std::vector<ParamRef> params_;
  std::vector<std::vector<float>> m_, v_;
  int t_ = 0;
};

// Linear warm-up over `warmup_steps` to `lr`, then cosine decay to lr * min_lr_fraction at
// `total_steps` (the schedule of both trainers).
float warmup_cosine_lr(int step, int total_steps, int warmup_steps, float lr, float min_lr_fraction);

// Scales all gradients so that their global L2 norm is at most max_norm; returns the norm
// before clipping (torch: clip_coef = max_norm / (norm + 1e-6), applied when < 1).
float clip_grad_norm(const std::vector<ParamRef>& params, float max_norm);

}  // namespace ttvla::policy
