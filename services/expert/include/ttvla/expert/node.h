// The expert node: the scripted expert (sim::ScriptedExpert) as a policy on a DDS participant.
// It answers each SimState (the privileged state the sim publishes with every observation) with
// an Action for the same (episode, step), so `ttvla eval --policy expert` runs the whole
// protocol through DDS with the same timing as a learned policy. It reads poses, never pixels.
//
//   dds::Participant participant({.name = "ttvla-expert"});
//   nodes::ExpertNode node(participant, catalog);
//   node.run();  // until node.stop() (any thread)
#pragma once

#include <cstdint>
#include <memory>

#include "ttvla/dds/participant.h"
#include "ttvla/sim/catalog.h"

namespace ttvla::nodes {

struct ExpertCounts {
  uint64_t actions = 0;
  uint64_t states_refused = 0;  // states the expert cannot act on (no target, an unknown id)
};

class ExpertNode {
 public:
  // `participant` and `catalog` must outlive the node.
  ExpertNode(dds::Participant& participant, const sim::Catalog& catalog);
  ~ExpertNode();
  ExpertNode(const ExpertNode&) = delete;
  ExpertNode& operator=(const ExpertNode&) = delete;

  void run();   // serves until stop(); logs a summary when it returns
  void stop();  // thread-safe
  ExpertCounts counts() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::nodes
