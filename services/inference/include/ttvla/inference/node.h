// The inference node: the compact VLA (policy::Actor) on a DDS participant. It answers each
// Observation with an Action (tokens, continuous action, logp, adapter_version, latency_us) and
// applies the LoRA adapters the learner publishes on ttvla/lora_delta.
//
// Adapters. A LoraDelta is accepted only if it passed transport validation (sizes, finite values,
// checksum), is for this base model, belongs to the current episode (any episode in continual
// mode), is newer than the current adapter and fits the model's layers and shapes; otherwise the
// reason is logged and counted and the current adapter stays. Versions count updates within an
// episode (1, 2, ...); at each episode start the actor returns to the base adapter (version 0),
// except in continual mode.
// Lockstep. While a learner is on the graph (a LoraDelta writer is matched), the action for step
// t must use adapter version floor(t / K): the node waits for it, bounded by adapter_wait_ms,
// and then acts with what it has (logged and counted). In a continual episode the count starts
// after the previous episode's last update (floor(horizon / K) of them), which step 0 waits for.
// In realtime mode it never waits.
//
//   dds::Participant participant({.name = "ttvla-inference"});
//   nodes::InferenceNode node(participant, std::move(actor), {});
//   node.run();  // until node.stop() (any thread)
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "ttvla/dds/participant.h"
#include "ttvla/policy/actor.h"

namespace ttvla::nodes {

struct InferenceOptions {
  int update_interval = 8;      // K: the learner's steps per update (0: never wait for one)
  int adapter_wait_ms = 5000;   // lockstep: the longest wait for a due adapter
  int command_wait_ms = 2000;   // the longest wait for a new episode's EpisodeCommand
  int frame_w = 0, frame_h = 0; // the camera frame expected; 0 x 0: whatever the model can take
  std::string lora_layers = "fc1,fc2,head";  // for the ready line
};

// What the node has done so far (a snapshot; any thread).
struct InferenceCounts {
  uint64_t actions = 0;
  uint64_t adapters_applied = 0;
  uint64_t adapter_timeouts = 0;  // due adapters that had not come within adapter_wait_ms
  std::map<std::string, uint64_t> observations_rejected, adapters_rejected;  // by reason, transport's included
};

class InferenceNode {
 public:
  // Creates the node's endpoints on `participant`, which must outlive the node.
  InferenceNode(dds::Participant& participant, policy::Actor actor, InferenceOptions options);
  ~InferenceNode();
  InferenceNode(const InferenceNode&) = delete;
  InferenceNode& operator=(const InferenceNode&) = delete;

  void run();   // serves until stop(); logs a summary when it returns
  void stop();  // thread-safe; run() returns within one action
  InferenceCounts counts() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::nodes
