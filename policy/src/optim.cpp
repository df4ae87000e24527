// AdamW and clip_grad_norm, following torch.optim.AdamW and torch.nn.utils.clip_grad_norm_
// operation by operation (float arithmetic, same order) so that a PyTorch reference matches.
#include "ttvla/policy/optim.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <stdexcept>

namespace ttvla::policy {

AdamW::AdamW(const AdamWConfig& config, std::vector<ParamRef> params) : config_(config), params_(std::move(params)) {
  m_.resize(params_.size());
  v_.resize(params_.size());
  for (size_t i = 0; i < params_.size(); ++i) {
    assert(params_[i].value && params_[i].grad);
    m_[i].assign(params_[i].size, 0.0f);
    v_[i].assign(params_[i].size, 0.0f);
  }
}

void AdamW::step() {
  ++t_;
  const AdamWConfig& c = config_;
  // torch: bias_correction1 = 1 - beta1**step, step_size = lr / bias_correction1,
  // denom = sqrt(v) / sqrt(bias_correction2) + eps (the corrections are Python floats: double).
  const double bias_correction1 = 1.0 - std::pow(static_cast<double>(c.beta1), t_);
  const double bias_correction2 = 1.0 - std::pow(static_cast<double>(c.beta2), t_);
  const float step_size = static_cast<float>(c.lr / bias_correction1);
  const float bias_correction2_sqrt = static_cast<float>(std::sqrt(bias_correction2));
  const float decay = static_cast<float>(1.0 - static_cast<double>(c.lr) * c.weight_decay);
  for (size_t i = 0; i < params_.size(); ++i) {
    float* p = params_[i].value;
    const float* g = params_[i].grad;
    float* m = m_[i].data();
    float* v = v_[i].data();
    for (size_t j = 0; j < params_[i].size; ++j) {
      p[j] *= decay;
      m[j] = m[j] * c.beta1 + (1.0f - c.beta1) * g[j];  // torch 1.13: exp_avg.mul_(b1).add_(g, 1 - b1)
      v[j] = v[j] * c.beta2 + (1.0f - c.beta2) * g[j] * g[j];
      const float denom = std::sqrt(v[j]) / bias_correction2_sqrt + c.eps;
      p[j] += -step_size * (m[j] / denom);
    }
  }
}

void AdamW::reset() {
  t_ = 0;
  for (auto& m : m_) std::fill(m.begin(), m.end(), 0.0f);
  for (auto& v : v_) std::fill(v.begin(), v.end(), 0.0f);
}

Safetensors AdamW::state() const {
  Safetensors st;
  for (size_t i = 0; i < params_.size(); ++i) {
    const int64_t n = static_cast<int64_t>(params_[i].size);
    st.tensors[params_[i].name + ".exp_avg"] = {{n}, m_[i]};
    st.tensors[params_[i].name + ".exp_avg_sq"] = {{n}, v_[i]};
  }
  st.metadata["optimizer"] = "adamw";
  st.metadata["step"] = std::to_string(t_);
  return st;
}

void AdamW::load_state(const Safetensors& state, const std::string& source) {
  if (state.tensors.size() != 2 * params_.size())
    throw std::invalid_argument(source + ": optimiser state has " + std::to_string(state.tensors.size()) +
                                " tensors, expected " + std::to_string(2 * params_.size()));
  const auto step = state.metadata.find("step");
  int t = 0;
  try {
    if (step == state.metadata.end()) throw std::invalid_argument("missing");
    t = std::stoi(step->second);
  } catch (const std::logic_error&) {
    throw std::invalid_argument(source + ": optimiser state has no valid 'step'");
  }
  for (size_t i = 0; i < params_.size(); ++i)
    for (const char* suffix : {".exp_avg", ".exp_avg_sq"}) {
      const auto it = state.tensors.find(params_[i].name + suffix);
      if (it == state.tensors.end() || it->second.data.size() != params_[i].size)
        throw std::invalid_argument(source + ": optimiser state lacks '" + params_[i].name + suffix + "' of " +
                                    std::to_string(params_[i].size) + " values");
    }
  for (size_t i = 0; i < params_.size(); ++i) {
    m_[i] = state.tensors.at(params_[i].name + ".exp_avg").data;
    v_[i] = state.tensors.at(params_[i].name + ".exp_avg_sq").data;
  }
  t_ = t;
}

float clip_grad_norm(const std::vector<ParamRef>& params, float max_norm) {
  double sum_sq = 0.0;
  for (const ParamRef& p : params)
    for (size_t j = 0; j < p.size; ++j) sum_sq += static_cast<double>(p.grad[j]) * p.grad[j];
  const float total_norm = static_cast<float>(std::sqrt(sum_sq));
  const float clip_coef = max_norm / (total_norm + 1e-6f);
  if (clip_coef < 1.0f) {
    for (const ParamRef& p : params)
      for (size_t j = 0; j < p.size; ++j) p.grad[j] *= clip_coef;
  }
  return total_norm;
}

float warmup_cosine_lr(int step, int total_steps, int warmup_steps, float lr, float min_lr_fraction) {
  if (step < warmup_steps) return lr * float(step + 1) / float(warmup_steps);
  const double progress = double(step - warmup_steps) / std::max(1, total_steps - warmup_steps);
  const double cosine = 0.5 * (1.0 + std::cos(3.14159265358979323846 * std::min(1.0, progress)));
  return lr * float(min_lr_fraction + (1.0 - min_lr_fraction) * cosine);
}

}  // namespace ttvla::policy
