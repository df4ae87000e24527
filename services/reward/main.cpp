// ttvla-reward: the progress service as a DDS participant: one Progress per observation step,
// from the learned estimator or the simulator's oracle (the protocol: ttvla/reward/node.h).
// This file parses the options and wires the node to a participant.
#include <CLI/CLI.hpp>

#include <optional>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/policy/actor.h"
#include "ttvla/reward/node.h"

int main(int argc, char** argv) {
  using namespace ttvla;
  init_logging("ttvla-reward");
  std::string estimator = "learned", weights = policy::default_model_path("progress.safetensors");
  CLI::App app{"ttvla-reward: task progress of each observation, for the learner's rewards"};
  app.add_option("--estimator", estimator, "progress estimator: learned (pixels + instruction) or oracle (sim state)")
      ->capture_default_str()
      ->check(CLI::IsMember({"learned", "oracle"}));
  app.add_option("--weights", weights, "--estimator learned: weights (.safetensors)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    std::optional<progress::ProgressNet> net;
    if (estimator == "learned") {
      net.emplace(progress::ProgressNet::load(weights));
      spdlog::info("estimator learned: {}", weights);
    }
    dds::Participant participant({.name = "ttvla-reward"});
    std::optional<nodes::RewardNode> node;
    if (net)
      node.emplace(participant, std::move(*net));
    else
      node.emplace(participant);
    ShutdownWatch watch([&] { node->stop(); });
    node->run();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
}
