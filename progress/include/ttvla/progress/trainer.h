// Offline training of the learned progress estimator (the core behind `ttvla train progress`;
// the CLI only loads datasets and prints progress).
//
// Samples are frames with the simulator's staged progress as soft labels y in [0, 1]; the loss
// is binary cross-entropy with the logit, -[y log p + (1 - y) log(1 - p)], mean over the batch.
// Each sample is fed with its episode's first frame (o_0, not augmented, not differentiated).
// AdamW with warm-up and cosine decay, global-norm clipping, data-parallel over `threads` with
// gradients summed in a fixed order (a run is deterministic for a seed and thread count).
// The split holds out whole episodes; validation scores them frame by frame as the reward
// service does and reports what matters for rewards: how well the estimated per-step and
// per-update (K-step) progress differences follow the label's.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ttvla/policy/optim.h"
#include "ttvla/progress/progress_net.h"

namespace ttvla::progress {

struct ProgressData {
  int frame_w = 0, frame_h = 0;
  std::vector<uint8_t> frames;        // samples x frame_h x frame_w x 3, episodes contiguous, in step order
  std::vector<float> labels;          // per sample, staged progress in [0, 1]
  std::vector<int32_t> episode;       // per sample
  std::vector<size_t> episode_first;  // per episode, its first sample
  std::vector<int32_t> instruction;   // per episode, index into instructions
  std::vector<std::string> instructions;
  size_t size() const { return labels.size(); }
  size_t episodes() const { return episode_first.size(); }
  const uint8_t* frame(size_t i) const { return frames.data() + i * size_t(frame_w) * frame_h * 3; }
};

struct ProgressTrainConfig {
  int epochs = 6;
  int batch = 64;
  float lr = 1e-3f;
  float min_lr_fraction = 0.05f;
  int warmup_steps = 200;
  float weight_decay = 1e-4f;
  float max_grad_norm = 1.0f;
  double val_fraction = 0.1;  // whole episodes, drawn with the seed
  int threads = 2;
  uint64_t seed = 0;
  int reward_interval = 8;  // K of the learner: validation also correlates K-step differences
  ProgressAugmentation augmentation;
};

struct ProgressMetrics {
  double loss = 0;  // binary cross-entropy (nats)
  double mae = 0;   // mean |p - y|
  // Validation only: Pearson correlation of estimated and labelled progress differences,
  // per step (p_t - p_(t-1), the learner's reward) and per K steps (one update's reward sum).
  double step_diff_correlation = 0, interval_diff_correlation = 0;
  double final_mae_success = 0, final_mae_failure = 0;  // |p - y| at the last frame, by outcome
};

class ProgressTrainer {
 public:
  // `data` and `net` must outlive the trainer. Known words are added to the net's tokenizer.
  ProgressTrainer(const ProgressData& data, ProgressNet& net, const ProgressTrainConfig& config);

  int total_steps() const { return total_steps_; }
  int steps_per_epoch() const { return steps_per_epoch_; }
  int step_index() const { return step_; }
  size_t train_samples() const { return train_.size(); }
  size_t val_episodes() const { return val_episodes_.size(); }
  float current_lr() const;

  ProgressMetrics step(float* grad_norm = nullptr);
  ProgressMetrics validate();

 private:
  struct Slot {
    TrunkWorkspace current_ws, first_ws;
    HeadWorkspace hs;
    ProgressNetGrad grad;
    std::vector<FrameInput> current, first;
    Vector dlogit;
    double loss = 0, abs_err = 0;
  };
  void run_slice(Slot& slot, size_t begin, size_t end, uint64_t aug_seed, int total);

  const ProgressData& data_;
  ProgressNet& net_;
  ProgressTrainConfig config_;
  std::vector<std::vector<int32_t>> tokens_;  // per instruction
  std::vector<size_t> train_, order_;
  std::vector<int32_t> val_episodes_;
  std::vector<Slot> slots_;
  ProgressNetGrad total_grad_;
  std::vector<ParamRef> params_;
  policy::AdamW optimizer_;
  int step_ = 0, steps_per_epoch_ = 0, total_steps_ = 0, order_epoch_ = -1;
};

// Pearson correlation of two equally long series (0 if either is constant or empty).
double pearson(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace ttvla::progress
