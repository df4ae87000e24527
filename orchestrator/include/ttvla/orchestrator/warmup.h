// The warm-up check of a learning arm: an unrecorded episode of K + 1 steps before the arm's
// first recorded one shows whether the whole loop answers (every observation scored, an action
// carrying the learner's adapter), and if not, which service is the suspect.
#pragma once

#include <cstdint>
#include <string>

#include "ttvla/orchestrator/ledger.h"

namespace ttvla::orchestrator {

// What the run's own reader saw of an episode's actions.
struct ActionsSeen {
  uint32_t count = 0;
  uint32_t newest_adapter = 0;  // the newest adapter version they carried
  int64_t last_step = -1;       // the latest step they were for
};

// Why a warm-up episode shows the loop incomplete, and the service that points at: the policy
// when the sim gave up waiting for it, the reward service when observations went unscored, the
// learner when no action carried an adapter. `why` is empty when the loop is complete.
enum class WarmupSuspect { none, policy, reward, learner };
struct WarmupShortfall {
  std::string why;
  WarmupSuspect suspect = WarmupSuspect::none;
};

// The verdict on a warm-up episode of `horizon` steps. `adapter_expected`: this run's learner
// adapts the policy, so an action must carry its adapter (a policy that adapts itself, behind
// `ttvla-policy-bridge`, keeps its own schedule).
WarmupShortfall warmup_shortfall(const EpisodeRecord& warmup, int horizon, const ActionsSeen& actions,
                                 bool adapter_expected = true);

}  // namespace ttvla::orchestrator
