// The math of test-time learning pinned to an independent implementation: solves the problems of
// a `ttvla-ppo-reference/1` file (tests/data/ppo_lora_reference.json, made with PyTorch autograd in
// float64; format in its README) with the project's own code (ttvla_policy's LoraLinear, AdamW and
// clip_grad_norm, this library's PPO and GAE), and compares answers with the file's expected values.
// Shared by the reference unit test and `ttvla verify-reference`.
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
  double max_abs_error = 0.0;
  double max_rel_error = 0.0;  // over numbers with |expected| >= abs_tol
  double max_tolerance_used = 0.0;  // max |error| / max(rel_tol |expected|, abs_tol): <= 1 agrees
  bool ok() const { return failures == 0; }
};

// Walks every expected value of `in` (cases[i].expected.*, gae[i].expected_advantage; problems
// without one are skipped) and compares the answer at the same key: a number agrees when
// |answer - expected| <= max(rel_tol * |expected|, abs_tol). A missing or mis-shaped answer is a
// failure of its key.
std::vector<ReferenceAgreement> compare_reference(const nlohmann::json& in, const nlohmann::json& answers,
                                                  double rel_tol = 1e-4, double abs_tol = 1e-6);

}  // namespace ttvla::learner
