// `ttvla bench policy`: the compact VLA's speed on one core next to the same architecture in
// PyTorch (policy/bench/torch_compact_vla.py, Debian's python3-torch, same thread count), in one run.
//   forward_ms_p50           batch 1 from a 640x480 frame, downscale included
//   lora_backward_k8_ms_p50  d(sum_i w_i log pi(a_i|o_i)) / d(LoRA) over K = 8 transitions from
//                            cached fusion inputs (what the learner runs at each update)
//   bc_samples_per_s_1core   behaviour-cloning throughput (augmented forward + full backward, batch 32)
//   torch_forward_ms_p50, torch_lora_backward_k8_ms_p50 (PyTorch at its best malloc settings, and
//   with glibc defaults), and the speed-ups (torch at its best / ours)
#include <nlohmann/json.hpp>

#include <Eigen/Core>

#include <array>
#include <chrono>
#include <cstdio>
#include <fstream>

#include "commands.h"
#include "ttvla/policy/model.h"

namespace ttvla::cli {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// glibc settings that keep PyTorch's large per-call tensors out of mmap/munmap (and their page
// faults): its forward from a 640x480 frame is ~7x faster with them here. The peer gets them.
constexpr const char* kTorchMallocEnv = "MALLOC_MMAP_THRESHOLD_=1073741824 MALLOC_TRIM_THRESHOLD_=1073741824";

// Runs the PyTorch twin; its JSON, or an "error" entry saying why there is none.
nlohmann::json run_torch_twin(int iterations, const std::string& env) {
  const std::string script = std::string(TTVLA_SOURCE_DIR) + "/policy/bench/torch_compact_vla.py";
  const std::string command = "env " + env + " /usr/bin/python3 " + script + " --threads 1 --iterations " +
                              std::to_string(iterations) + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return {{"torch_error", "cannot run " + command}};
  std::string out;
  std::array<char, 4096> buf;
  while (size_t n = fread(buf.data(), 1, buf.size(), pipe)) out.append(buf.data(), n);
  const int status = pclose(pipe);
  const size_t brace = out.rfind("\n{");
  const std::string last = brace == std::string::npos ? out : out.substr(brace + 1);
  if (status != 0 || !nlohmann::json::accept(last))
    return {{"torch_error", "the PyTorch twin failed (is python3-torch installed? `deploy/install-deps.sh --bench`): " +
                                out.substr(0, 400)}};
  return nlohmann::json::parse(last);
}

}  // namespace

void run_bench_policy(const std::string& json_path, int iterations) {
  Eigen::setNbThreads(1);
  Rng rng(1);
  policy::CompactVla model;
  model.init_base(rng);
  model.attach_lora(policy::LoraTargets{}, rng);
  for (const std::string& name : model.lora_layers()) model.layer(name)->B.setConstant(0.01f);

  const int k = 8;
  std::vector<std::vector<uint8_t>> frames(k, std::vector<uint8_t>(640 * 480 * 3));
  std::vector<std::array<float, 8>> proprio(k);
  const std::vector<int32_t> tokens = model.tokenizer.encode("put the red cube on the plate");
  std::vector<policy::VlaInput> batch;
  for (int i = 0; i < k; ++i) {
    for (auto& v : frames[i]) v = static_cast<uint8_t>(rng.below(256));
    for (auto& p : proprio[i]) p = static_cast<float>(rng.normal());
    batch.push_back({frames[i].data(), 640, 480, proprio[i].data(), &tokens});
  }
  const std::vector<policy::VlaInput> one(batch.begin(), batch.begin() + 1);
  policy::TokenMatrix actions(k, policy::ActionTokenizer::kDims);
  for (Eigen::Index i = 0; i < actions.size(); ++i) actions.data()[i] = static_cast<int32_t>(rng.below(256));
  const policy::Vector weight = policy::Vector::Ones(k);

  policy::VlaWorkspace ws1, ws8;
  policy::CompactVlaGrad grad;
  model.init_grad(grad);
  model.forward(batch, ws8);
  const policy::Matrix features = ws8.fused;
  std::vector<double> forward_ms, backward_ms;
  for (int it = 0; it < iterations + 10; ++it) {
    const auto t0 = Clock::now();
    model.forward(one, ws1);
    const double f = ms_since(t0);
    const auto t1 = Clock::now();
    model.forward_features(features, ws8);
    model.backward_log_prob(actions, weight, ws8, grad, false);
    const double b = ms_since(t1);
    if (it >= 10) forward_ms.push_back(f), backward_ms.push_back(b);
  }
  // Behaviour cloning throughput on one core (the trainer runs one such slice per core).
  policy::CompactVla base;
  base.init_base(rng);
  const int bc = 32;
  std::vector<policy::VlaInput> bc_batch;
  std::vector<std::vector<uint8_t>> small(bc, std::vector<uint8_t>(128 * 96 * 3));
  for (int i = 0; i < bc; ++i) {
    for (auto& v : small[i]) v = static_cast<uint8_t>(rng.below(256));
    bc_batch.push_back({small[i].data(), 128, 96, proprio[i % k].data(), &tokens});
  }
  policy::TokenMatrix bc_actions(bc, policy::ActionTokenizer::kDims);
  for (Eigen::Index i = 0; i < bc_actions.size(); ++i) bc_actions.data()[i] = static_cast<int32_t>(rng.below(256));
  const policy::Vector bc_weight = policy::Vector::Constant(bc, -1.0f / bc);
  policy::VlaWorkspace ws_bc;
  policy::CompactVlaGrad bc_grad;
  base.init_grad(bc_grad);
  std::vector<double> bc_ms;
  for (int it = 0; it < std::max(5, iterations / 20) + 2; ++it) {
    const auto t0 = Clock::now();
    base.forward(bc_batch, ws_bc, policy::Augmentation{}, rng);
    base.backward_log_prob(bc_actions, bc_weight, ws_bc, bc_grad, true);
    if (it >= 2) bc_ms.push_back(ms_since(t0));
  }

  nlohmann::json j;
  j["threads"] = 1;
  j["simd"] = TTVLA_SIMD_LEVEL;
  j["iterations"] = iterations;
  j["forward_ms_p50"] = percentile(forward_ms, 0.5);
  j["forward_ms_p90"] = percentile(forward_ms, 0.9);
  j["lora_backward_k8_ms_p50"] = percentile(backward_ms, 0.5);
  j["lora_backward_k8_ms_p90"] = percentile(backward_ms, 0.9);
  j["bc_samples_per_s_1core"] = bc * 1000.0 / percentile(bc_ms, 0.5);
  j.update(run_torch_twin(iterations, kTorchMallocEnv));
  j["torch_malloc"] = kTorchMallocEnv;
  const nlohmann::json plain = run_torch_twin(iterations, "-u MALLOC_MMAP_THRESHOLD_");
  if (plain.contains("torch_forward_ms_p50")) {
    j["torch_forward_default_malloc_ms_p50"] = plain["torch_forward_ms_p50"];
    j["torch_lora_backward_k8_default_malloc_ms_p50"] = plain["torch_lora_backward_k8_ms_p50"];
  }
  if (j.contains("torch_forward_ms_p50")) {
    j["forward_speedup_vs_torch"] = j["torch_forward_ms_p50"].get<double>() / j["forward_ms_p50"].get<double>();
    j["lora_backward_speedup_vs_torch"] =
        j["torch_lora_backward_k8_ms_p50"].get<double>() / j["lora_backward_k8_ms_p50"].get<double>();
  }
  j["targets"] = {{"forward_ms_p50", 5.0}, {"lora_backward_k8_ms_p50", 5.0}, {"speedup_vs_torch", 1.5}};
  std::printf("%s\n", j.dump(2).c_str());
  if (!json_path.empty()) std::ofstream(json_path) << j.dump(2) << "\n";
}

}  // namespace ttvla::cli
