// The episode client of `ttvla eval`: the evaluator's side of the episode protocol
// (docs/ARCHITECTURE.md). It publishes an EpisodeCommand START, waits for the sim's final
// EpisodeStatus, and keeps what it hears of the episode's progress and actions; a disruption
// (a service that died and was restarted) ends the episode with a STOP. A participant that joins
// the loop during an episode is one too: services that others run (--services external) are
// restarted where the evaluator cannot see it, and a restarted sim would run the episode again
// from its command, a restarted learner from an empty adapter.
#pragma once

#include <cstdint>
#include <functional>
#include <set>
#include <string>

#include "ttvla/dds/endpoint.h"
#include "ttvla/dds/participant.h"
#include "ttvla/msg/ttvla.h"
#include "ttvla/orchestrator/ledger.h"
#include "ttvla/orchestrator/warmup.h"

namespace ttvla::orchestrator {

struct EpisodeSpec {
  std::string suite, task, arm, policy;
  uint64_t seed = 0;
  int horizon_steps = 160;
  bool continual = false;   // the learner and the policy keep the adapter of the task's last episode
  bool realtime = false;    // else lockstep
  double timeout_s = 300;   // without a final status by then, the episode is given up
};

struct EpisodeOutcome {
  EpisodeRecord record;
  std::string disruption;  // why the episode does not count (a service died during it), else empty
  ActionsSeen actions;     // what this client heard of its actions
};

class EpisodeClient {
 public:
  // A participant named "ttvla-eval" on `domain`.
  explicit EpisodeClient(uint32_t domain);

  // Matched peers: readers of commands (sim, inference, learner), writers of statuses (the sim),
  // of progress (a reward service) and of actions (the policy).
  size_t command_readers() const { return commands_.matched(); }
  size_t status_writers() const { return statuses_.matched(); }
  size_t progress_writers() const { return progress_.matched(); }
  size_t action_writers() const { return actions_.matched(); }

  // The participants across this client's endpoints: readers of its commands, writers of what it
  // reads. A recorder reading the commands counts too (joining mid-episode, it costs a retry).
  std::set<dds::GuidPrefix> peers() const;

  // Runs one episode. `check_services` is called while it waits; a non-empty answer (the names of
  // services it restarted) ends the episode as disrupted, as does a peer that was not there when
  // the episode began. Throws std::runtime_error when the command cannot be published or a
  // shutdown was requested.
  EpisodeOutcome run(const EpisodeSpec& spec, const std::function<std::string()>& check_services);

 private:
  dds::Participant participant_;
  dds::Writer<msg::EpisodeCommand> commands_;
  dds::Reader<msg::EpisodeStatus> statuses_;
  dds::Reader<msg::Progress> progress_;  // shows that a reward service is on the graph
  dds::Reader<msg::Action> actions_;     // their adapter versions show that the learner's updates arrive
  uint64_t next_id_;
};

}  // namespace ttvla::orchestrator
