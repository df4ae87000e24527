// Behaviour cloning of CompactVla (see bc.h).
#include "ttvla/policy/bc.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <numeric>
#include <set>
#include <stdexcept>
#include <thread>

namespace ttvla::policy {
namespace {

std::vector<ActionTokenizer::Action> labels_of(const BcData& data, const std::vector<size_t>& indices) {
  std::vector<ActionTokenizer::Action> out;
  out.reserve(indices.size());
  for (size_t i : indices) out.push_back(data.labels[i]);
  return out;
}

}  // namespace

BcMetrics& BcMetrics::operator+=(const BcMetrics& o) {
  loss += o.loss;
  token_accuracy += o.token_accuracy;
  gripper_accuracy += o.gripper_accuracy;
  within_2_bins += o.within_2_bins;
  object_offset_rmse_m += o.object_offset_rmse_m;
  return *this;
}

BcMetrics& BcMetrics::operator/=(double n) {
  loss /= n;
  token_accuracy /= n;
  gripper_accuracy /= n;
  within_2_bins /= n;
  object_offset_rmse_m /= n;
  return *this;
}

void accumulate_bc_metrics(const Matrix& log_probs, const TokenMatrix& tokens, BcMetrics& sums) {
  const int bins = ActionTokenizer::kBins;
  for (Eigen::Index i = 0; i < log_probs.rows(); ++i) {
    for (int d = 0; d < ActionTokenizer::kDims; ++d) {
      Eigen::Index best = 0;
      log_probs.row(i).segment(d * bins, bins).maxCoeff(&best);
      const int label = tokens(i, d);
      sums.loss -= log_probs(i, d * bins + label);
      const bool hit = best == label;
      sums.token_accuracy += hit;
      if (d == ActionTokenizer::kGripperDim)
        sums.gripper_accuracy += hit;
      else
        sums.within_2_bins += std::abs(static_cast<int>(best) - label) <= 2;
    }
  }
}

void weight_open_gripper(const TokenMatrix& tokens, float gripper_open_weight, Matrix& dlogits) {
  constexpr int bins = ActionTokenizer::kBins, g = ActionTokenizer::kGripperDim;
  constexpr int open = bins - 1;  // the gripper's "open" token (tokenizer.cpp)
  for (Eigen::Index i = 0; i < tokens.rows(); ++i)
    if (tokens(i, g) == open) dlogits.row(i).segment(g * bins, bins) *= gripper_open_weight;
}

BcTrainer::BcTrainer(const BcData& data, CompactVla& model, const BcConfig& config, bool fit_statistics)
    : data_(data), model_(model), config_(config), optimizer_({}, {}) {
  if (data.size() == 0) throw std::invalid_argument("behaviour cloning: the dataset has no samples");
  if (config.batch < config.threads || config.threads < 1 || config.epochs < 1)
    throw std::invalid_argument("behaviour cloning: need epochs >= 1, threads >= 1 and batch >= threads");
  if (!(config.val_fraction >= 0 && config.val_fraction < 0.5))
    throw std::invalid_argument("behaviour cloning: val_fraction must be in [0, 0.5)");
  if (model.has_lora()) throw std::invalid_argument("behaviour cloning trains the base model: detach LoRA first");

  // Split by whole episodes so validation frames are not neighbours of training frames.
  const int episodes = *std::max_element(data.episode.begin(), data.episode.end()) + 1;
  std::vector<int> ids(episodes);
  std::iota(ids.begin(), ids.end(), 0);
  Rng split_rng = Rng(config.seed).fork(999);
  for (int i = episodes - 1; i > 0; --i) std::swap(ids[i], ids[split_rng.below(static_cast<uint32_t>(i + 1))]);
  const int val_episodes = config.val_fraction > 0 ? std::max(1, int(std::lround(episodes * config.val_fraction))) : 0;
  std::set<int> val_set(ids.begin(), ids.begin() + std::min(val_episodes, episodes - 1));
  for (size_t i = 0; i < data.size(); ++i) (val_set.count(data.episode[i]) ? val_ : train_).push_back(i);

  if (fit_statistics) {
    model.actions = ActionTokenizer::fit(labels_of(data, train_));
    std::vector<std::vector<float>> proprio;
    proprio.reserve(train_.size());
    for (size_t i : train_) proprio.emplace_back(data.proprio[i].begin(), data.proprio[i].end());
    model.fit_proprio(proprio);
    for (const auto& text : data.instructions) model.tokenizer.add_known_words(text);
  }
  for (const auto& text : data.instructions) instruction_tokens_.push_back(model.tokenizer.encode(text));
  label_tokens_.reserve(data.size());
  for (const auto& a : data.labels) label_tokens_.push_back(model.actions.encode(a));

  steps_per_epoch_ = static_cast<int>(train_.size() / config.batch);
  if (steps_per_epoch_ == 0) throw std::invalid_argument("behaviour cloning: fewer training samples than one batch");
  total_steps_ = steps_per_epoch_ * config.epochs;

  if (has_aux()) {
    if (data.object_offset_m.size() != data.size())
      throw std::invalid_argument("behaviour cloning: the localisation loss needs object offsets for every sample");
    // torch.nn.Linear's default weights from the head's own stream, bias zero.
    aux_ = LoraLinear("aux", model.config().hidden, 3);
    Rng aux_rng = Rng(config.seed).fork(998);
    aux_.init_base(aux_rng);
    aux_.b.setZero();
    aux_.init_grad(aux_grad_);
  }

  slots_.resize(config.threads);
  for (Slot& s : slots_) {
    model.init_grad(s.grad);
    if (has_aux()) aux_.init_grad(s.aux_grad);
  }
  model.init_grad(total_grad_);
  rebuild_params();
  AdamWConfig adam;
  adam.lr = config.lr;
  adam.weight_decay = config.weight_decay;
  optimizer_ = AdamW(adam, params_);
}

void BcTrainer::rebuild_params() {
  params_ = model_.base_params(total_grad_);
  if (has_aux()) aux_.append_base_params(aux_grad_, params_);
}

float BcTrainer::current_lr() const {
  return warmup_cosine_lr(step_, total_steps_, config_.warmup_steps, config_.lr, config_.min_lr_fraction);
}

void BcTrainer::order_for_epoch(int epoch) {
  if (order_epoch_ == epoch) return;
  order_ = train_;
  Rng rng = Rng(config_.seed).fork(1000 + static_cast<uint64_t>(epoch));
  for (size_t i = order_.size() - 1; i > 0; --i) std::swap(order_[i], order_[rng.below(static_cast<uint32_t>(i + 1))]);
  order_epoch_ = epoch;
}

void BcTrainer::run_slice(Slot& slot, const std::vector<size_t>& indices, size_t begin, size_t end, bool train,
                          uint64_t aug_seed, int slice) {
  const int n = static_cast<int>(end - begin);
  slot.sums = {};
  if (n <= 0) return;
  slot.inputs.resize(n);
  slot.tokens.resize(n, ActionTokenizer::kDims);
  for (int k = 0; k < n; ++k) {
    const size_t i = indices[begin + k];
    slot.inputs[k] = {data_.frame(i), data_.frame_w, data_.frame_h, data_.proprio[i].data(),
                      &instruction_tokens_[data_.instruction[i]]};
    for (int d = 0; d < ActionTokenizer::kDims; ++d) slot.tokens(k, d) = label_tokens_[i][d];
  }
  if (train) {
    Rng rng = Rng(aug_seed).fork(static_cast<uint64_t>(slice));
    model_.forward(slot.inputs, slot.ws, config_.augmentation, rng);
  } else {
    model_.forward(slot.inputs, slot.ws);
  }
  if (has_aux()) {
    // pred = h1 W^T + b against (object - ee) / kAuxScaleM; loss aux_weight * mean_i |pred_i - t_i|^2.
    // One product, not aux_.forward's row-chunked one: that rounds differently, and the shipped
    // weights were trained with this (their base_model_id reproduces).
    slot.aux_pred = slot.ws.h1 * aux_.W.transpose();
    slot.aux_pred.rowwise() += aux_.b.transpose();
    for (int k = 0; k < n; ++k) {
      const auto& offset = data_.object_offset_m[indices[begin + k]];
      for (int d = 0; d < 3; ++d) slot.aux_pred(k, d) -= offset[d] / kAuxScaleM;  // now the error
    }
    slot.sums.object_offset_rmse_m += slot.aux_pred.squaredNorm() * kAuxScaleM * kAuxScaleM;
  }
  if (train) {
    slot.grad.set_zero();
    slot.weight.setConstant(n, -1.0f / static_cast<float>(config_.batch));  // d(mean -logp)
    const Matrix* extra_dh1 = nullptr;
    if (has_aux()) {
      slot.aux_pred *= 2.0f * config_.aux_weight / static_cast<float>(config_.batch);  // dL/dpred
      slot.aux_grad.set_zero();
      aux_.backward(slot.ws.h1, slot.aux_xa, slot.aux_pred, slot.aux_grad, &slot.aux_dh1, /*train_base=*/true);
      extra_dh1 = &slot.aux_dh1;
    }
    // backward_log_prob's two steps, with the gripper's weight between them (at 1 nothing changes,
    // so earlier weights reproduce bit for bit).
    log_prob_backward(slot.ws.log_probs, slot.tokens, slot.weight, slot.ws.dlogits);
    if (config_.gripper_open_weight != 1.0f) weight_open_gripper(slot.tokens, config_.gripper_open_weight, slot.ws.dlogits);
    model_.backward_logits(slot.ws.dlogits, slot.ws, slot.grad, /*train_base=*/true, extra_dh1);
  }
  accumulate_bc_metrics(slot.ws.log_probs, slot.tokens, slot.sums);
}

namespace {

BcMetrics finish(const std::vector<BcMetrics>& parts, size_t samples) {
  BcMetrics m;
  for (const auto& p : parts) m += p;
  const double n = std::max<size_t>(1, samples);
  m.loss /= n;
  m.token_accuracy /= n * ActionTokenizer::kDims;
  m.gripper_accuracy /= n;
  m.within_2_bins /= n * (ActionTokenizer::kDims - 1);
  m.object_offset_rmse_m = std::sqrt(m.object_offset_rmse_m / n);
  return m;
}

// Runs fn(slice, begin, end) for `threads` contiguous slices of [0, n), slice 0 on this thread.
template <typename Fn>
void parallel_slices(int threads, size_t n, Fn fn) {
  std::vector<std::thread> pool;
  const size_t per = (n + threads - 1) / threads;
  for (int t = 1; t < threads; ++t) {
    const size_t b = std::min(n, t * per), e = std::min(n, (t + 1) * per);
    pool.emplace_back([&fn, t, b, e] { fn(t, b, e); });
  }
  fn(0, 0, std::min(n, per));
  for (auto& th : pool) th.join();
}

}  // namespace

BcMetrics BcTrainer::step(float* grad_norm) {
  assert(step_ < total_steps_);
  const int epoch = step_ / steps_per_epoch_;
  order_for_epoch(epoch);
  const size_t first = static_cast<size_t>(step_ % steps_per_epoch_) * config_.batch;
  const uint64_t aug_seed = Rng(config_.seed).fork(static_cast<uint64_t>(step_)).next_u64();
  parallel_slices(config_.threads, config_.batch, [&](int t, size_t b, size_t e) {
    run_slice(slots_[t], order_, first + b, first + e, true, aug_seed, t);
  });
  total_grad_.set_zero();
  if (has_aux()) aux_grad_.set_zero();
  std::vector<BcMetrics> parts;
  for (Slot& s : slots_) {
    total_grad_.add(s.grad);
    if (has_aux()) {
      aux_grad_.dW += s.aux_grad.dW;
      aux_grad_.db += s.aux_grad.db;
    }
    parts.push_back(s.sums);
  }
  const float norm = clip_grad_norm(params_, config_.max_grad_norm);
  if (grad_norm) *grad_norm = norm;
  optimizer_.set_lr(current_lr());
  optimizer_.step();
  ++step_;
  return finish(parts, config_.batch);
}

BcMetrics BcTrainer::validate() {
  std::vector<BcMetrics> parts;
  const size_t chunk = static_cast<size_t>(config_.batch);
  for (size_t first = 0; first < val_.size(); first += chunk) {
    const size_t n = std::min(chunk, val_.size() - first);
    parallel_slices(config_.threads, n, [&](int t, size_t b, size_t e) {
      run_slice(slots_[t], val_, first + b, first + e, false, 0, t);
    });
    for (const Slot& s : slots_) parts.push_back(s.sums);
  }
  return finish(parts, val_.size());
}

void BcTrainer::save_checkpoint(const std::string& path) const {
  Safetensors st = model_.to_safetensors();
  st.metadata["bc.step"] = std::to_string(step_);
  st.metadata["bc.seed"] = std::to_string(config_.seed);
  st.metadata["bc.train_samples"] = std::to_string(train_.size());
  st.metadata["bc.total_steps"] = std::to_string(total_steps_);
  save_safetensors(path, st);
  save_safetensors(path + ".optim", optimizer_.state());
  if (has_aux()) {
    Safetensors aux;
    aux.tensors["aux.weight"] = {{aux_.W.rows(), aux_.W.cols()}, std::vector<float>(aux_.W.data(), aux_.W.data() + aux_.W.size())};
    aux.tensors["aux.bias"] = {{aux_.b.size()}, std::vector<float>(aux_.b.data(), aux_.b.data() + aux_.b.size())};
    save_safetensors(path + ".aux", aux);
  }
}

void BcTrainer::resume(const std::string& path) {
  const Safetensors st = load_safetensors(path);
  auto meta = [&](const std::string& key) -> std::string {
    auto it = st.metadata.find(key);
    if (it == st.metadata.end()) throw std::invalid_argument(path + ": not a training checkpoint (no " + key + ")");
    return it->second;
  };
  if (meta("bc.seed") != std::to_string(config_.seed) || meta("bc.train_samples") != std::to_string(train_.size()) ||
      meta("bc.total_steps") != std::to_string(total_steps_))
    throw std::invalid_argument(path + ": checkpoint was made with another seed, dataset or schedule (seed " +
                                meta("bc.seed") + ", " + meta("bc.train_samples") + " training samples, " +
                                meta("bc.total_steps") + " steps)");
  const int step = std::stoi(meta("bc.step"));
  CompactVla loaded = CompactVla::from_safetensors(st, path);
  if (loaded.config().to_json() != model_.config().to_json())
    throw std::invalid_argument(path + ": checkpoint of another architecture");
  // Weights and statistics together; the parameter views and the optimiser are rebuilt below.
  model_ = std::move(loaded);
  if (has_aux()) {
    const Safetensors aux = load_safetensors(path + ".aux");
    const auto w = aux.tensors.find("aux.weight"), b = aux.tensors.find("aux.bias");
    if (w == aux.tensors.end() || b == aux.tensors.end() || w->second.data.size() != size_t(aux_.W.size()) ||
        b->second.data.size() != size_t(aux_.b.size()))
      throw std::invalid_argument(path + ".aux: not this trainer's localisation head");
    std::copy(w->second.data.begin(), w->second.data.end(), aux_.W.data());
    std::copy(b->second.data.begin(), b->second.data.end(), aux_.b.data());
  }
  rebuild_params();
  AdamWConfig adam = optimizer_.config();
  optimizer_ = AdamW(adam, params_);
  optimizer_.load_state(load_safetensors(path + ".optim"), path + ".optim");
  label_tokens_.clear();
  for (const auto& a : data_.labels) label_tokens_.push_back(model_.actions.encode(a));
  step_ = step;
}

}  // namespace ttvla::policy
