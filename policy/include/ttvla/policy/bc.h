// Behaviour cloning of CompactVla from demonstrations: the training core behind
// `ttvla train policy` (the CLI only loads files and prints progress).
//
// Loss: mean over the batch of -log pi(a*|o), a* = the expert's label tokens (7 bins), with the
// model's augmentation (random shift, colour jitter), plus (aux_weight > 0) a localisation loss:
// a linear head on fc1's activations regresses the target object's offset from the gripper
// (object - end effector, in units of kAuxScaleM), aux_weight * mean squared error summed over
// x, y, z. The expert's actions are a function of that offset; regressing it directly teaches the
// vision trunk where the object is. The head exists only during training (not in the weights).
// AdamW with linear warm-up and cosine decay, global-norm gradient clipping, data-parallel over `threads` (each thread runs a slice of the
// batch on its own workspace; gradients are summed in a fixed order, so a run is deterministic
// for a given thread count).
// Determinism and resume: the sample order of epoch e is a permutation drawn from
// Rng(seed).fork(1000 + e) and the augmentation of step s from Rng(seed).fork(s), so a run
// resumed from a checkpoint at step s continues exactly as the uninterrupted run would.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "ttvla/policy/model.h"
#include "ttvla/policy/optim.h"

namespace ttvla::policy {

// Demonstration samples in memory. Frames are frame_w x frame_h RGB8 (any size the model accepts).
struct BcData {
  int frame_w = 0, frame_h = 0;
  std::vector<uint8_t> frames;                         // samples x frame_h x frame_w x 3
  std::vector<std::array<float, 8>> proprio;           // per sample
  std::vector<ActionTokenizer::Action> labels;         // per sample, continuous expert actions
  std::vector<int32_t> instruction;                    // per sample, index into instructions
  std::vector<std::string> instructions;
  std::vector<int32_t> episode;                        // per sample, episode index (for the split)
  std::vector<std::array<float, 3>> object_offset_m;   // per sample, object - end effector (aux target)
  size_t size() const { return labels.size(); }
  const uint8_t* frame(size_t i) const { return frames.data() + i * size_t(frame_w) * frame_h * 3; }
};

struct BcConfig {
  int epochs = 8;
  int batch = 64;
  float lr = 1e-3f;
  float min_lr_fraction = 0.05f;  // cosine decay to lr * this at the last step
  int warmup_steps = 200;
  float weight_decay = 1e-4f;
  float max_grad_norm = 1.0f;
  double val_fraction = 0.05;  // whole episodes, drawn with the seed
  int threads = 2;
  uint64_t seed = 0;
  Augmentation augmentation;
  float aux_weight = 0.0f;  // localisation loss weight (0: pure behaviour cloning)
  // Weight of the gripper dimension's loss on samples labelled "open" (1: plain cloning). Above 1
  // it lowers the probability of closing wherever the demonstrations are ambiguous (sampled at
  // temperature 1, a close far from the object ends the episode). Measured at 4, it cut the
  // right closes too and lost success (docs/notes/2026-12-results-history.md); no shipped
  // weights use it.
  float gripper_open_weight = 1.0f;
};

constexpr float kAuxScaleM = 0.1f;  // the localisation target's unit (offsets are ~0.1 m)

struct BcMetrics {
  double loss = 0;            // mean -log pi(a*|o) (nats, summed over the 7 dimensions)
  double token_accuracy = 0;  // argmax == label, mean over the 7 dimensions
  double gripper_accuracy = 0;
  double within_2_bins = 0;   // |argmax - label| <= 2 over the 6 continuous dimensions
  double object_offset_rmse_m = 0;  // the localisation head's error (0 without aux_weight)
  // Field by field: summing per-slice sums, or per-step means into a window.
  BcMetrics& operator+=(const BcMetrics& o);
  BcMetrics& operator/=(double n);
};

class BcTrainer {
 public:
  // Fits the model's action tokenizer (1st/99th percentiles of the training labels), proprio
  // standardisation and known words on the training split, unless `fit_statistics` is false
  // (resume: the model carries them already). `data` and `model` must outlive the trainer.
  BcTrainer(const BcData& data, CompactVla& model, const BcConfig& config, bool fit_statistics = true);

  int total_steps() const { return total_steps_; }
  int steps_per_epoch() const { return steps_per_epoch_; }
  int step_index() const { return step_; }
  size_t train_samples() const { return train_.size(); }
  size_t val_samples() const { return val_.size(); }
  float current_lr() const;

  // One optimiser step on the next batch; returns the batch's metrics and the pre-clip grad norm.
  BcMetrics step(float* grad_norm = nullptr);
  // Metrics over the whole validation split (no augmentation).
  BcMetrics validate();

  // Checkpoint: the model's file plus "<path>.optim" (AdamW moments, step) and, with the
  // localisation loss, "<path>.aux" (its head). resume() restores them and checks that the data
  // and configuration agree (std::invalid_argument otherwise).
  void save_checkpoint(const std::string& path) const;
  void resume(const std::string& path);

 private:
  struct Slot {
    VlaWorkspace ws;
    CompactVlaGrad grad;
    std::vector<VlaInput> inputs;
    TokenMatrix tokens;
    Vector weight, logp;
    BcMetrics sums;
    Matrix aux_pred, aux_dh1;  // localisation head: its output (then error), dL/dh1
    Matrix aux_xa;             // stays empty: the head has no adapter
    LoraLinearGrad aux_grad;
  };
  bool has_aux() const { return config_.aux_weight > 0.0f; }
  void rebuild_params();
  void run_slice(Slot& slot, const std::vector<size_t>& indices, size_t begin, size_t end, bool train,
                 uint64_t aug_seed, int slice);
  void order_for_epoch(int epoch);

  const BcData& data_;
  CompactVla& model_;
  BcConfig config_;
  std::vector<size_t> train_, val_, order_;
  int order_epoch_ = -1;
  std::vector<std::vector<int32_t>> instruction_tokens_;
  std::vector<ActionTokenizer::Tokens> label_tokens_;
  std::vector<Slot> slots_;
  CompactVlaGrad total_grad_;
  LoraLinear aux_;  // the localisation head, hidden -> 3 (no adapter)
  LoraLinearGrad aux_grad_;
  std::vector<ParamRef> params_;
  AdamW optimizer_;
  int step_ = 0, steps_per_epoch_ = 0, total_steps_ = 0;
};

// Reads the metrics of one batch of a forward pass (argmax vs label).
void accumulate_bc_metrics(const Matrix& log_probs, const TokenMatrix& tokens, BcMetrics& sums);
// Turns log_prob_backward's dL/dlogits of the plain loss into that of the weighted one: scales the
// gripper dimension's columns of each sample labelled open by gripper_open_weight.
void weight_open_gripper(const TokenMatrix& tokens, float gripper_open_weight, Matrix& dlogits);

}  // namespace ttvla::policy
