// ttvla-learner: TT-VLA's learner as a DDS participant: one value-free PPO update of the LoRA
// adapter per K joined transitions, published on ttvla/lora_delta (the protocol:
// ttvla/learner_node/node.h). --mode deploy: the deployment-time learner (docs/ADAPTATION.md).
// --diagnostics FILE: one JSON line per update (how far it moved the policy), which `ttvla eval`
// attaches to its episodes. This file parses the options and wires the node to a participant.
#include <CLI/CLI.hpp>

#include <algorithm>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/learner_node/node.h"
#include "ttvla/policy/actor.h"

namespace {

using namespace ttvla;

struct Options {
  std::string weights = policy::default_model_path();
  nodes::LearnerOptions node;
  std::string lora_layers = "fc1,fc2,head";
  std::string mode = "ttvla";
  std::string credit = learner::credit_name(learner::DeployConfig{}.credit);
};

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-learner");
  Options o;
  auto& L = o.node.learner;
  int k = 8;
  CLI::App app{"ttvla-learner: test-time PPO on the policy's LoRA adapter, as a DDS participant"};
  app.add_option("--weights", o.weights, "base weights (.safetensors), the inference service's")->capture_default_str();
  app.add_option("--update-interval", k, "K: transitions per update")->capture_default_str()->check(CLI::Range(1, 1024));
  float lr = 0;
  app.add_option("--lr", lr, "AdamW learning rate (default 1e-4; --mode deploy: 3e-4)")->check(CLI::PositiveNumber);
  app.add_option("--clip-eps", L.ppo.clip_eps, "PPO ratio clip")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--epochs", L.ppo.epochs, "gradient steps per update")->capture_default_str()->check(CLI::Range(1, 64));
  app.add_option("--max-grad-norm", L.ppo.max_grad_norm, "global-norm gradient clip (<= 0: none)")->capture_default_str();
  app.add_option("--advantage", o.node.advantage,
                  "progress (adv = r_t), centered (r_t minus the update's mean), gae, random-sign (+-r_t: a "
                  "control), ttrl (the TTRL baseline: majority-vote pseudo-labels, no progress), or entropy (the Tent-style "
                  "baseline: minimise the action distributions' entropy, no progress)")
      ->capture_default_str()
      ->check(CLI::IsMember(learner::advantage_option_names()));
  int ttrl_candidates = 8;
  app.add_option("--ttrl-candidates", ttrl_candidates, "--advantage ttrl: actions sampled per step for the vote")
      ->capture_default_str()
      ->check(CLI::Range(2, 64));
  app.add_option("--gamma", L.ppo.gae.gamma, "GAE discount")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--lambda", L.ppo.gae.lambda, "GAE lambda")->capture_default_str()->check(CLI::Range(0.0, 1.0));
  app.add_option("--gae-horizon", L.ppo.gae.horizon, "GAE truncation (steps)")->capture_default_str();
  app.add_option("--mode", o.mode, "ttvla: the paper's per-episode learner; deploy: the deployment-time learner "
                                  "(replay of the task's finished episodes, group baseline, KL penalty, guard)")
      ->capture_default_str()
      ->check(CLI::IsMember({"ttvla", "deploy"}));
  auto& D = L.deploy;
  app.add_option("--credit", o.credit, "deploy: advantage of a step, to-go (progress still to come), episode (the episode's return) "
                                      "or step (r_t), each against the replay's mean at that step")
      ->capture_default_str()
      ->check(CLI::IsMember(learner::credit_names()));
  app.add_option("--replay-episodes", D.replay_episodes, "deploy: finished episodes kept")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--minibatch", D.minibatch, "deploy: transitions per gradient step")->capture_default_str()->check(CLI::Range(1, 4096));
  app.add_option("--kl-coef", D.kl_coef, "deploy: beta of the KL(adapted || base) penalty")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--kl-max", D.kl_max, "deploy: a step that takes KL to the base beyond this (nats) is undone")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--warmup-episodes", D.warmup_episodes, "deploy: episodes with the base policy that measure its return")->capture_default_str()->check(CLI::Range(0, 1000));
  app.add_option("--guard-window", D.guard_window, "deploy: episodes in the guard's rolling window")->capture_default_str()->check(CLI::Range(1, 1000));
  app.add_option("--guard-z", D.guard_z, "deploy: the rollback margin in standard errors of the difference of the two means, where larger than --guard-margin")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--guard-margin", D.guard_margin, "deploy: roll back when the window's mean progress return is this far below the base's")->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--command-wait-ms", o.node.command_wait_ms, "longest wait for a new episode's EpisodeCommand")
      ->capture_default_str()
      ->check(CLI::Range(0, 60000));
  app.add_option("--diagnostics", o.node.diagnostics, "append one JSON line per update (statistics, KL to the base, entropy) to this file");
  app.add_option("--lora-layers", o.lora_layers, "adapted layers (must match the inference service)")->capture_default_str();
  app.add_option("--lora-rank", L.lora.config.rank, "LoRA rank")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--lora-alpha", L.lora.config.alpha, "LoRA alpha")->capture_default_str();
  app.add_option("--lora-seed", L.lora_seed, "seed of the initial A")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    L.buffer.batch_size = static_cast<size_t>(k);
    L.buffer.max_lag = std::max<uint32_t>(16, 2 * k);
    // TTRL keeps the plain reward advantage: its pseudo-labels are the reward.
    if (o.node.advantage == "ttrl")
      L.ttrl_candidates = ttrl_candidates;
    else if (o.node.advantage == "entropy")
      L.entropy_minimisation = true;
    else
      L.ppo.advantage = learner::advantage_mode_from_name(o.node.advantage);
    L.lora.layers = policy::parse_layer_list(o.lora_layers);
    L.mode = learner::learner_mode_from_name(o.mode);
    if (lr > 0) (L.mode == learner::LearnerMode::deploy ? L.deploy.lr : L.ppo.adam.lr) = lr;
    D.credit = learner::credit_from_name(o.credit);
    policy::CompactVla base = policy::CompactVla::load(o.weights);
    dds::Participant participant({.name = "ttvla-learner"});
    nodes::LearnerNode node(participant, std::move(base), o.node);
    ShutdownWatch watch([&] { node.stop(); });
    node.run();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
}
