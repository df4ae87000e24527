// ttvla-expert: the scripted expert as a policy participant, answering each SimState with an
// Action (the protocol: ttvla/expert/node.h). This file parses the options and wires the node
// to a participant.
#include <CLI/CLI.hpp>

#include "ttvla/common/log.h"
#include "ttvla/common/shutdown.h"
#include "ttvla/expert/node.h"

int main(int argc, char** argv) {
  using namespace ttvla;
  init_logging("ttvla-expert");
  std::string catalog_path = sim::default_catalog_path();
  CLI::App app{"ttvla-expert: the scripted expert policy as a DDS participant"};
  app.add_option("--catalog", catalog_path, "asset catalog (YAML)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  install_shutdown_handlers();
  try {
    const sim::Catalog catalog = sim::load_catalog(catalog_path);
    dds::Participant participant({.name = "ttvla-expert"});
    nodes::ExpertNode node(participant, catalog);
    ShutdownWatch watch([&] { node.stop(); });
    node.run();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  return ttvla::exit_status();  // 0, or a fault only a new process mends (common/shutdown.h)
}
