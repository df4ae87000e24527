// ttvla-sim: the simulated cell as a DDS participant: one episode per EpisodeCommand, lockstep or
// realtime (the protocol: ttvla/sim_node/node.h). This file parses the options and wires the
// node to a participant.
#include <CLI/CLI.hpp>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/task_suite.h"
#include "ttvla/sim_node/node.h"

int main(int argc, char** argv) {
  ttvla::init_logging("ttvla-sim");
  ttvla::nodes::SimOptions options;
  std::string catalog_path = ttvla::sim::default_catalog_path(), tasks_path = ttvla::sim::TaskSuite::default_path();
  CLI::App app{"ttvla-sim: the simulated pick-and-place cell as a DDS participant"};
  app.add_option("--catalog", catalog_path, "asset catalog (YAML)")->capture_default_str();
  app.add_option("--tasks", tasks_path, "task suite (YAML)")->capture_default_str();
  app.add_option("--action-timeout", options.action_timeout_s, "lockstep: seconds to wait for an action")
      ->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--join-timeout", options.join_timeout_s,
                 "seconds an episode waits for its policy (lockstep) and --observers to match")
      ->capture_default_str()->check(CLI::PositiveNumber);
  app.add_option("--observers", options.observers,
                 "readers of ttvla/observation an episode waits for (a recorder, a test), a policy's included")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  CLI11_PARSE(app, argc, argv);
  ttvla::install_shutdown_handlers();
  try {
    const auto catalog = ttvla::sim::load_catalog(catalog_path);
    const auto suite = ttvla::sim::TaskSuite::load(tasks_path);
    ttvla::dds::Participant participant({.name = "ttvla-sim"});
    ttvla::nodes::SimNode node(participant, catalog, suite, options);
    ttvla::ShutdownWatch watch([&] { node.stop(); });
    node.run();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
}
