// The reward node: the progress service on a DDS participant. For every observation step of an
// episode it publishes one Progress (p_t in [0, 1], the estimator's name, latency) on
// ttvla/progress; the learner turns them into rewards r_t = p_(t+1) - p_t. Any other participant
// that publishes ttvla/progress with the same contract can replace it (docs/PROGRESS.md).
//
// Estimators:
//   learned  progress::ProgressNet on the observation's pixels and instruction only, frozen; one
//            trunk pass per new frame (the episode's first frame is kept). Says "learned".
//            One episode at a time: a new episode id resets the estimator, and the first
//            observation that arrives for it is its o_0 (in lockstep that is step 0).
//            Observations of an episode that ended, repeated or older steps are rejected with
//            a reason and counted: memory stays one episode.
//   oracle   the simulator's staged progress (sim/progress.h) from SimState: privileged ground
//            truth, an upper bound for tests and ablations; every message says "oracle".
//
//   dds::Participant participant({.name = "ttvla-reward"});
//   nodes::RewardNode node(participant, progress::ProgressNet::load(file));  // or (participant): oracle
//   node.run();  // until node.stop() (any thread)
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "ttvla/dds/participant.h"
#include "ttvla/progress/progress_net.h"

namespace ttvla::nodes {

// What the node has done so far (a snapshot; any thread).
struct RewardCounts {
  uint64_t published = 0;
  std::map<std::string, uint64_t> rejected;  // by reason, the transport's as "transport:<reason>"
};

class RewardNode {
 public:
  // The oracle estimator. `participant` must outlive the node.
  explicit RewardNode(dds::Participant& participant);
  // The learned estimator.
  RewardNode(dds::Participant& participant, progress::ProgressNet net);
  ~RewardNode();
  RewardNode(const RewardNode&) = delete;
  RewardNode& operator=(const RewardNode&) = delete;

  void run();   // serves until stop(); logs a summary when it returns
  void stop();  // thread-safe
  RewardCounts counts() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::nodes
