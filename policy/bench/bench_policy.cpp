// ttvla_policy_bench: CompactVla timings on this machine, single-threaded: forward at batch 1
// from a 640x480 frame (downscale included) and the LoRA log-likelihood gradient over K = 8
// transitions (from cached fusion inputs: forward of the MLP and heads + backward; default
// targets fc1, fc2, head), and a behaviour-cloning step (augmented forward + full backward,
// batch 32). Prints p50/p90 in ms as JSON. Usage: ttvla_policy_bench [iterations]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include "ttvla/policy/model.h"

using namespace ttvla;
using namespace ttvla::policy;

namespace {
double percentile_ms(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * (v.size() - 1))];
}
}  // namespace

int main(int argc, char** argv) {
  const int iterations = argc > 1 ? std::atoi(argv[1]) : 200;
  Eigen::setNbThreads(1);
  Rng rng(1);
  CompactVla model;
  model.init_base(rng);
  model.attach_lora(LoraTargets{}, rng);
  for (const std::string& name : model.lora_layers())
    for (Eigen::Index i = 0; i < model.layer(name)->B.size(); ++i) model.layer(name)->B.data()[i] = 0.01f;

  const int k = 8;
  std::vector<std::vector<uint8_t>> frames(k, std::vector<uint8_t>(640 * 480 * 3));
  std::vector<std::array<float, 8>> proprio(k);
  const std::vector<int32_t> tokens = model.tokenizer.encode("put the red cube on the plate");
  std::vector<VlaInput> batch;
  for (int i = 0; i < k; ++i) {
    for (auto& v : frames[i]) v = static_cast<uint8_t>(rng.below(256));
    for (auto& p : proprio[i]) p = static_cast<float>(rng.normal());
    batch.push_back({frames[i].data(), 640, 480, proprio[i].data(), &tokens});
  }
  const std::vector<VlaInput> one(batch.begin(), batch.begin() + 1);
  TokenMatrix actions(k, ActionTokenizer::kDims);
  for (Eigen::Index i = 0; i < actions.size(); ++i) actions.data()[i] = static_cast<int32_t>(rng.below(256));
  const Vector weight = Vector::Ones(k);

  using clock = std::chrono::steady_clock;
  VlaWorkspace ws1, ws8;
  CompactVlaGrad grad;
  model.init_grad(grad);
  std::vector<double> fwd, bwd;
  model.forward(batch, ws8);
  const Matrix features = ws8.fused;
  for (int it = 0; it < iterations + 10; ++it) {
    const auto t0 = clock::now();
    model.forward(one, ws1);
    const auto t1 = clock::now();
    // The learner's path: fusion inputs cached at rollout time (the adapter is above them).
    model.forward_features(features, ws8);
    model.backward_log_prob(actions, weight, ws8, grad, false);
    const auto t2 = clock::now();
    if (it >= 10) {
      fwd.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
      bwd.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    }
  }
  // Behaviour cloning: forward with augmentation + full backward (base weights), batch 32.
  const int bc = 32;
  std::vector<VlaInput> bc_batch;
  for (int i = 0; i < bc; ++i) bc_batch.push_back(batch[i % k]);
  TokenMatrix bc_actions(bc, ActionTokenizer::kDims);
  for (Eigen::Index i = 0; i < bc_actions.size(); ++i) bc_actions.data()[i] = static_cast<int32_t>(rng.below(256));
  const Vector bc_weight = Vector::Constant(bc, -1.0f / bc);  // minimise the mean negative log-likelihood
  VlaWorkspace ws_bc;
  std::vector<double> bc_ms;
  for (int it = 0; it < std::max(5, iterations / 20) + 2; ++it) {
    const auto t0 = clock::now();
    model.forward(bc_batch, ws_bc, Augmentation{}, rng);
    model.backward_log_prob(bc_actions, bc_weight, ws_bc, grad, true);
    if (it >= 2) bc_ms.push_back(std::chrono::duration<double, std::milli>(clock::now() - t0).count());
  }
  std::printf("{\"forward_ms_p50\": %.3f, \"forward_ms_p90\": %.3f, \"lora_backward_k8_ms_p50\": %.3f, "
              "\"lora_backward_k8_ms_p90\": %.3f, \"bc_step_b32_ms_p50\": %.3f, \"iterations\": %d}\n",
              percentile_ms(fwd, 0.5), percentile_ms(fwd, 0.9), percentile_ms(bwd, 0.5), percentile_ms(bwd, 0.9),
              percentile_ms(bc_ms, 0.5), iterations);
  return 0;
}
