// ttvla-inference: the compact VLA as a DDS participant. It answers each Observation with an
// Action and applies the learner's LoRA adapters (the protocol: ttvla/inference/node.h). This
// file parses the options and wires the node to a participant.
#include <CLI/CLI.hpp>

#include <cstdio>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/inference/node.h"

namespace {

using namespace ttvla;

struct Options {
  std::string weights = policy::default_model_path();
  policy::ActorConfig actor;
  nodes::InferenceOptions node;
  std::string frame_size = "640x480";  // the camera's; "any": whatever the model can take
};

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-inference");
  Options o;
  CLI::App app{"ttvla-inference: the compact VLA policy as a DDS participant"};
  app.add_option("--weights", o.weights, "base weights (.safetensors)")->capture_default_str();
  app.add_option("--temperature", o.actor.temperature, "sampling temperature")->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_flag("--greedy", o.actor.greedy, "take the most likely bin instead of sampling");
  app.add_option("--sampling-seed", o.actor.sampling_seed, "mixed with each episode's seed")->capture_default_str();
  app.add_option("--lora-layers", o.node.lora_layers, "adapted layers (must match the learner)")->capture_default_str();
  app.add_option("--lora-rank", o.actor.lora.config.rank, "LoRA rank")->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--lora-alpha", o.actor.lora.config.alpha, "LoRA alpha")->capture_default_str();
  app.add_option("--update-interval", o.node.update_interval, "K: the learner's steps per update (0: never wait)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--adapter-wait-ms", o.node.adapter_wait_ms, "lockstep: longest wait for a due adapter")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  app.add_option("--frame-size", o.frame_size, "expected camera frame WxH, or 'any'")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    if (o.frame_size != "any" &&
        (std::sscanf(o.frame_size.c_str(), "%dx%d", &o.node.frame_w, &o.node.frame_h) != 2 || o.node.frame_w <= 0 ||
         o.node.frame_h <= 0))
      throw std::invalid_argument("--frame-size '" + o.frame_size + "': expected WxH or 'any'");
    o.actor.lora.layers = policy::parse_layer_list(o.node.lora_layers);
    policy::Actor actor(policy::CompactVla::load(o.weights), o.actor);
    dds::Participant participant({.name = "ttvla-inference"});
    nodes::InferenceNode node(participant, std::move(actor), o.node);
    ShutdownWatch watch([&] { node.stop(); });
    node.run();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
}
