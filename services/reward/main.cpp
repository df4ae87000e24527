// ttvla-reward: the progress service. For every observation step of an episode it publishes one
// Progress (p_t in [0, 1], the estimator's name, latency) on ttvla/progress; the learner turns
// them into rewards r_t = p_(t+1) - p_t. Any other process that publishes ttvla/progress with the
// same contract can replace this one (see docs/PROGRESS.md).
//
// Estimators:
//   oracle  the simulator's staged progress (sim/progress.h) from SimState: privileged ground
//           truth, an upper bound for tests and ablations; every message says "oracle".
#include <CLI/CLI.hpp>

#include <chrono>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/dds/endpoint.h"

namespace {

using namespace ttvla;
using Clock = std::chrono::steady_clock;

int run_oracle() {
  dds::Participant participant({.name = "ttvla-reward"});
  dds::Reader<msg::SimState> states(participant);
  dds::Writer<msg::Progress> progress(participant);
  spdlog::info("ready on domain {}: estimator oracle (privileged simulator state)", participant.domain_id());
  msg::SimState s;
  uint64_t published = 0;
  while (!shutdown_requested()) {
    if (!states.take(s, std::chrono::milliseconds(200))) continue;
    const auto received = Clock::now();
    msg::Progress& p = progress.sample();
    p.episode_id(s.episode_id());
    p.step(s.step());
    p.progress(s.staged_progress());
    p.estimator("oracle");
    p.latency_us(static_cast<uint32_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - received).count()));
    if (progress.write(p)) ++published;
  }
  spdlog::info("shutting down: {} progress messages; {} sim states rejected", published, states.reject_count());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  init_logging("ttvla-reward");
  std::string estimator = "oracle";
  CLI::App app{"ttvla-reward: task progress of each observation, for the learner's rewards"};
  app.add_option("--estimator", estimator, "progress estimator")->capture_default_str()
      ->check(CLI::IsMember({"oracle"}));
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    return run_oracle();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
}
