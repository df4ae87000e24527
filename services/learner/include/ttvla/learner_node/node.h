// The learner node: TT-VLA's learner (learner::TestTimeLearner) on a DDS participant. It joins
// Observation, Action and Progress by (episode, step), runs one value-free PPO update on the
// LoRA adapter per K transitions, and publishes each adapter on ttvla/lora_delta (sealed; version
// v after v updates of the episode, after_step = the last step learned from). Episodes begin with
// their first message and reset the adapter unless the EpisodeCommand says continual; an episode
// ends when the next one begins (not at the sim's final status, which can overtake the last
// action and progress on their topics). Invalid or misplaced messages are counted by reason.
// mode deploy: the deployment-time learner (docs/ADAPTATION.md), same topics and cadence.
//
//   dds::Participant participant({.name = "ttvla-learner"});
//   nodes::LearnerNode node(participant, std::move(base_model), options);
//   node.run();  // until node.stop() (any thread)
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "ttvla/dds/participant.h"
#include "ttvla/learner/test_time_learner.h"
#include "ttvla/policy/model.h"

namespace ttvla::nodes {

struct LearnerOptions {
  learner::TestTimeLearnerConfig learner;
  std::string diagnostics;     // JSON lines file, one line per update; empty: none
  int command_wait_ms = 2000;  // the longest wait for a new episode's EpisodeCommand
  double ready_wait_s = 60;    // the longest wait for the whole loop to be on the graph
  std::string advantage = "progress";  // the ready line's name of the advantage (--advantage)
};

// What the node has done so far (a snapshot; any thread).
struct LearnerCounts {
  uint64_t adapters_published = 0;
  uint64_t episodes = 0;
  std::map<std::string, uint64_t> rejected;  // "<part>:<reason>", the transport's as "transport:<reason>"
};

class LearnerNode {
 public:
  // Creates the learner and the node's endpoints on `participant`, which must outlive the node.
  // Throws std::runtime_error when the diagnostics file cannot be opened.
  LearnerNode(dds::Participant& participant, policy::CompactVla base, LearnerOptions options);
  ~LearnerNode();
  LearnerNode(const LearnerNode&) = delete;
  LearnerNode& operator=(const LearnerNode&) = delete;

  // Waits (bounded) for the loop's other services, says "ready", then learns until stop(); the
  // episode in progress is finished and a summary logged when it returns.
  void run();
  void stop();  // thread-safe
  LearnerCounts counts() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::nodes
