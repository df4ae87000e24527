// The sim node: the simulated cell (sim::Env) on a DDS participant. It runs one episode per
// EpisodeCommand, publishes Observation, SimState and EpisodeStatus, and applies the Actions it
// receives.
//
// Lockstep: after publishing observation t the node waits (bounded) for the action answering
// (episode, t); a missing action ends the episode with a stated reason. Realtime: the cell steps
// at the control rate and applies the newest action of the episode (holding the target when none
// has arrived). After the last step it publishes the final observation (step = horizon), so the
// reward service can score the last transition, then the FINISHED status with the success test.
//
//   dds::Participant participant({.name = "ttvla-sim"});
//   nodes::SimNode node(participant, catalog, suite, {});
//   node.run();  // until node.stop() (any thread)
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "ttvla/dds/participant.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/task_suite.h"

namespace ttvla::nodes {

struct SimOptions {
  double action_timeout_s = 10.0;  // lockstep: the longest wait for a step's action
  // Joining takes long under load or with DDS Security's handshakes, and the wait ends as soon
  // as the readers have matched, so this bound is generous.
  double join_timeout_s = 60.0;
  int observers = 0;  // readers of ttvla/observation an episode waits for (a recorder, a test)
  int max_horizon_steps = 1000;
};

// What the node has done so far (a snapshot; any thread).
struct SimCounts {
  uint64_t episodes = 0;       // commands started (each episode id once)
  uint64_t stale_actions = 0;  // answers to another episode or step (late, duplicate, foreign)
  std::map<std::string, uint64_t> actions_rejected;  // at the transport, by reason
};

class SimNode {
 public:
  // Creates the cell and the node's endpoints on `participant`, which must outlive the node.
  SimNode(dds::Participant& participant, const sim::Catalog& catalog, const sim::TaskSuite& suite, SimOptions options);
  ~SimNode();
  SimNode(const SimNode&) = delete;
  SimNode& operator=(const SimNode&) = delete;

  void run();   // serves until stop(); logs a summary when it returns
  void stop();  // thread-safe; an episode running ends FAILED ("stopped at step t")
  SimCounts counts() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::nodes
