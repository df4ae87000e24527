// The math of test-time learning pinned to an independent implementation: solves the problems of
// a `ttvla-ppo-reference/1` file (tests/data/ppo_lora_reference.json, made with PyTorch autograd in
// float64) with the project's own code (ttvla_policy's LoraLinear, AdamW and clip_grad_norm, this
// library's PPO and GAE), and compares answers with the file's expected values. Shared by the
// reference unit test and `ttvla verify-reference`.
//
// The format (JSON; matrices are flat row-major arrays of numbers):
//   {"format": "ttvla-ppo-reference/1", "seed": N, "made_with": "...",
//    "cases": [{
//      "mode": "ratio_one" | "clipped",      (logp_old equal to the policy's, or apart from it)
//      "shapes": {d_in, d_hidden, dims, bins, rank, batch},
//      "hyper": {alpha, clip_eps, lr, weight_decay, betas: [b1, b2], adam_eps, max_grad_norm},
//      "inputs": {W1 (d_hidden x d_in), b1, W2 (dims*bins x d_hidden), b2,
//                 A1 (rank x d_in), B1 (d_hidden x rank), A2 (rank x d_hidden), B2 (dims*bins x rank),
//                 x (batch x d_in), actions (batch x dims, bin indices), advantage (batch), logp_old (batch)},
//      "expected": {logp, ratio, clipped_fraction, loss, grad: {A1, B1, A2, B2},
//                   grad_norm_before_clip, after_adamw: {A1, B1, A2, B2}}}, ...],   (optional)
//    "gae": [{T, gamma, lambda, horizon, rewards (T), values (T + 1), expected_advantage (T)}, ...]}
// The network is h = relu(fc1(x)), z = fc2(h), logp = sum_d log_softmax(z_d)[a_d], with LoRA
// W' = W + (alpha / rank) B A on fc1 and fc2; one clipped-PPO step (value-free), gradient norm
// clipping, then one AdamW step.
#pragma once

#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace ttvla::learner {

// Answers for every problem of `in`, under the keys of the file's expected values:
//   {"format": "ttvla-ppo-reference-answers/1", "cases": [{logp, ratio, clipped_fraction, loss,
//    grad: {A1, B1, A2, B2}, grad_norm_before_clip, after_adamw: {A1, B1, A2, B2}}, ...],
//    "gae": [{expected_advantage}, ...]}
// Throws std::invalid_argument naming the problem and key (e.g. "cases[2].inputs.W1: ...") when
// the input is malformed.
nlohmann::json solve_reference(const nlohmann::json& in);

// Agreement of one answered quantity (a number or an array) with its expected value.
struct ReferenceAgreement {
  std::string key;            // e.g. "cases[1].grad.B2", "gae[0].expected_advantage"
  size_t count = 0;           // numbers compared
  size_t failures = 0;        // numbers outside the tolerance (or missing / mis-shaped answers)
  bool step = false;          // compared by its AdamW step (after_adamw), see compare_reference
  double scale = 0.0;         // max |expected| over the quantity; of the step for after_adamw
  double max_abs_error = 0.0;  // max |answer - expected|
  double max_rel_error = 0.0;  // max judged error (|answer - expected| but for after_adamw) / scale
  double max_tolerance_used = 0.0;  // max judged error / its tolerance: <= 1 agrees
  bool ok() const { return failures == 0; }
};

// Walks every expected value of `in` (cases[i].expected.*, gae[i].expected_advantage; problems
// without one are skipped) and compares the answer at the same key, normwise: every number of a
// quantity agrees when |answer - expected| <= max(rel_tol * max|expected of the quantity|,
// abs_tol), so float32 rounding of elements far below their tensor's largest passes and an
// error on the tensor's scale does not. A missing or mis-shaped answer is a failure of its key.
//
// after_adamw is judged by the step it takes, s = expected - input (about lr per element), as
// against the input's scale (~1) the step is at the tolerance: on ppo_lora_reference_large.json
// no step at all agreed for B2, half a step for every tensor. An element agrees when
//   |answer - expected| - lr |f(g_answer) - f(g_expected)| <= rel_tol * max|s| + 4 ulp_f32(expected)
// (the left side is the judged error):
// 4 float32 ulps of the parameter cover rounding its input, the decay factor, the decay and the
// update (half an ulp each); f(g) = g / (|g| + adam_eps) is AdamW's first step for the clipped
// gradient g, and the last term what the answer's gradient error can move it by (large only
// where |g| is near adam_eps; that error is the gradient's own to answer for).
std::vector<ReferenceAgreement> compare_reference(const nlohmann::json& in, const nlohmann::json& answers,
                                                  double rel_tol = 1e-4, double abs_tol = 1e-6);

}  // namespace ttvla::learner
