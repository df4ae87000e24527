// ProgressTrainer: binary cross-entropy on staged progress labels (see trainer.h).
#include "ttvla/progress/trainer.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <stdexcept>
#include <thread>

namespace ttvla::progress {

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  assert(a.size() == b.size());
  const size_t n = a.size();
  if (n < 2) return 0;
  double ma = 0, mb = 0;
  for (size_t i = 0; i < n; ++i) ma += a[i], mb += b[i];
  ma /= double(n), mb /= double(n);
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < n; ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0;
}

namespace {

// BCE with logit z and soft label y, computed stably: max(z, 0) - z y + log(1 + exp(-|z|)).
double bce(float z, float y) { return std::max(z, 0.0f) - z * y + std::log1p(std::exp(-std::fabs(z))); }

policy::AdamWConfig adamw_config(const ProgressTrainConfig& c) {
  policy::AdamWConfig a;
  a.lr = c.lr;
  a.weight_decay = c.weight_decay;
  return a;
}

}  // namespace

ProgressTrainer::ProgressTrainer(const ProgressData& data, ProgressNet& net, const ProgressTrainConfig& config)
    : data_(data),
      net_(net),
      config_(config),
      params_((net.init_grad(total_grad_), net.params(total_grad_))),
      optimizer_(adamw_config(config), params_) {
  if (data.size() == 0 || data.episodes() == 0) throw std::invalid_argument("progress training: no samples");
  if (data.frame_w < net.config().image_w || data.frame_h < net.config().image_h)
    throw std::invalid_argument("progress training: frames are smaller than the model's input");
  if (!(config.val_fraction >= 0 && config.val_fraction < 0.5))
    throw std::invalid_argument("progress training: val_fraction must be in [0, 0.5)");
  if (config.batch < 1 || config.epochs < 1 || config.threads < 1 || config.reward_interval < 1)
    throw std::invalid_argument("progress training: batch, epochs, threads and reward_interval must be >= 1");
  for (float y : data.labels)
    if (!(y >= 0.0f && y <= 1.0f)) throw std::invalid_argument("progress training: a label outside [0, 1]");
  for (const std::string& text : data.instructions) {
    net_.tokenizer.add_known_words(text);
    tokens_.push_back(net_.tokenizer.encode(text));
  }

  // Split whole episodes.
  const int episodes = static_cast<int>(data.episodes());
  std::vector<int32_t> ids(episodes);
  for (int i = 0; i < episodes; ++i) ids[i] = i;
  Rng split_rng = Rng(config.seed).fork(999);
  split_rng.shuffle(ids);
  const int val = config.val_fraction > 0 ? std::max(1, int(std::lround(episodes * config.val_fraction))) : 0;
  if (val >= episodes) throw std::invalid_argument("progress training: no training episodes left after the split");
  val_episodes_.assign(ids.begin(), ids.begin() + val);
  std::sort(val_episodes_.begin(), val_episodes_.end());
  std::vector<bool> is_val(episodes, false);
  for (int32_t e : val_episodes_) is_val[e] = true;
  for (size_t i = 0; i < data.size(); ++i)
    if (!is_val[data.episode[i]]) train_.push_back(i);

  steps_per_epoch_ = static_cast<int>((train_.size() + config.batch - 1) / config.batch);
  total_steps_ = steps_per_epoch_ * config.epochs;
  slots_.resize(config.threads);
  for (Slot& s : slots_) net_.init_grad(s.grad);
}

float ProgressTrainer::current_lr() const {
  return policy::warmup_cosine_lr(step_, total_steps_, config_.warmup_steps, config_.lr, config_.min_lr_fraction);
}

void ProgressTrainer::run_slice(Slot& slot, size_t begin, size_t end, uint64_t aug_seed, int total) {
  slot.grad.set_zero();
  slot.loss = slot.abs_err = 0;
  if (begin >= end) return;
  slot.current.clear();
  slot.first.clear();
  const int w = data_.frame_w, h = data_.frame_h;
  for (size_t k = begin; k < end; ++k) {
    const size_t i = order_[k];
    const int32_t e = data_.episode[i];
    const std::vector<int32_t>* tokens = &tokens_[data_.instruction[e]];
    slot.current.push_back({data_.frame(i), w, h, tokens});
    slot.first.push_back({data_.frame(data_.episode_first[e]), w, h, tokens});
  }
  Rng rng(aug_seed);
  net_.trunk(slot.first, slot.first_ws);
  net_.trunk(slot.current, slot.current_ws, &config_.augmentation, &rng);
  net_.head(slot.current_ws.features, slot.first_ws.features, slot.current_ws.embedding, slot.hs);
  const int n = static_cast<int>(end - begin);
  slot.dlogit.resize(n);
  for (int s = 0; s < n; ++s) {
    const float z = slot.hs.logit(s, 0), y = data_.labels[order_[begin + s]];
    slot.loss += bce(z, y);
    slot.abs_err += std::fabs(sigmoid(z) - y);
    slot.dlogit[s] = (sigmoid(z) - y) / static_cast<float>(total);
  }
  net_.backward(slot.dlogit, slot.hs, slot.current_ws, slot.grad);
}

ProgressMetrics ProgressTrainer::step(float* grad_norm) {
  const int epoch = step_ / steps_per_epoch_;
  if (order_epoch_ != epoch) {
    order_ = train_;
    Rng rng = Rng(config_.seed).fork(1000 + static_cast<uint64_t>(epoch));
    rng.shuffle(order_);
    order_epoch_ = epoch;
  }
  const size_t begin = static_cast<size_t>(step_ % steps_per_epoch_) * config_.batch;
  const size_t end = std::min(order_.size(), begin + static_cast<size_t>(config_.batch));
  const int total = static_cast<int>(end - begin), threads = static_cast<int>(slots_.size());
  const size_t per = (end - begin + threads - 1) / threads;
  Rng step_rng = Rng(config_.seed).fork(static_cast<uint64_t>(step_) + 1);
  std::vector<uint64_t> seeds(threads);
  for (auto& s : seeds) s = step_rng.next_u64();
  std::vector<std::thread> workers;
  for (int t = 1; t < threads; ++t)
    workers.emplace_back([&, t] {
      run_slice(slots_[t], std::min(end, begin + t * per), std::min(end, begin + (t + 1) * per), seeds[t], total);
    });
  run_slice(slots_[0], begin, std::min(end, begin + per), seeds[0], total);
  for (auto& w : workers) w.join();

  ProgressMetrics m;
  total_grad_.set_zero();
  for (const Slot& s : slots_) {  // fixed order: deterministic sums
    total_grad_.add(s.grad);
    m.loss += s.loss;
    m.mae += s.abs_err;
  }
  m.loss /= total;
  m.mae /= total;
  const float norm = policy::clip_grad_norm(params_, config_.max_grad_norm);
  if (grad_norm) *grad_norm = norm;
  optimizer_.set_lr(current_lr());
  optimizer_.step();
  ++step_;
  return m;
}

ProgressMetrics ProgressTrainer::validate() {
  ProgressMetrics m;
  std::vector<double> est_step, lab_step, est_k, lab_k;
  double final_err[2] = {0, 0};
  int finals[2] = {0, 0};
  size_t frames = 0;
  Slot& slot = slots_[0];
  const int w = data_.frame_w, h = data_.frame_h, k = config_.reward_interval;
  std::vector<float> p;
  for (int32_t e : val_episodes_) {
    const size_t first = data_.episode_first[e];
    const size_t last = e + 1 < static_cast<int32_t>(data_.episodes()) ? data_.episode_first[e + 1] : data_.size();
    const std::vector<int32_t>* tokens = &tokens_[data_.instruction[e]];
    p.clear();
    slot.first.assign(1, {data_.frame(first), w, h, tokens});
    net_.trunk(slot.first, slot.first_ws);
    for (size_t b = first; b < last; b += static_cast<size_t>(config_.batch)) {
      const size_t bend = std::min(last, b + static_cast<size_t>(config_.batch));
      slot.current.clear();
      for (size_t i = b; i < bend; ++i) slot.current.push_back({data_.frame(i), w, h, tokens});
      net_.trunk(slot.current, slot.current_ws);
      const Matrix first_rows = slot.first_ws.features.row(0).replicate(static_cast<Eigen::Index>(bend - b), 1);
      net_.head(slot.current_ws.features, first_rows, slot.current_ws.embedding, slot.hs);
      for (size_t i = b; i < bend; ++i) {
        const float z = slot.hs.logit(static_cast<Eigen::Index>(i - b), 0), y = data_.labels[i];
        m.loss += bce(z, y);
        m.mae += std::fabs(sigmoid(z) - y);
        p.push_back(sigmoid(z));
      }
    }
    frames += last - first;
    for (size_t t = 1; t < p.size(); ++t) {
      est_step.push_back(p[t] - p[t - 1]);
      lab_step.push_back(data_.labels[first + t] - data_.labels[first + t - 1]);
    }
    for (size_t t = static_cast<size_t>(k); t < p.size(); t += static_cast<size_t>(k)) {
      est_k.push_back(p[t] - p[t - k]);
      lab_k.push_back(data_.labels[first + t] - data_.labels[first + t - k]);
    }
    const int success = data_.labels[last - 1] >= 1.0f ? 1 : 0;
    final_err[success] += std::fabs(p.back() - data_.labels[last - 1]);
    ++finals[success];
  }
  if (frames > 0) {
    m.loss /= double(frames);
    m.mae /= double(frames);
  }
  m.step_diff_correlation = pearson(est_step, lab_step);
  m.interval_diff_correlation = pearson(est_k, lab_k);
  m.final_mae_failure = finals[0] ? final_err[0] / finals[0] : 0;
  m.final_mae_success = finals[1] ? final_err[1] / finals[1] : 0;
  return m;
}

}  // namespace ttvla::progress
