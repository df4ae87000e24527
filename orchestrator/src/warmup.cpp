// The warm-up verdict: see warmup.h.
#include "ttvla/orchestrator/warmup.h"

#include <algorithm>

namespace ttvla::orchestrator {

WarmupShortfall warmup_shortfall(const EpisodeRecord& warmup, int horizon, const ActionsSeen& actions,
                                 bool adapter_expected) {
  if (!warmup.finished)
    return {"it did not finish (" + warmup.reason + ")",
            warmup.reason.find("a policy did not join") != std::string::npos ? WarmupSuspect::policy : WarmupSuspect::none};
  const auto scored = std::count_if(warmup.progress.begin(), warmup.progress.end(), [](float p) { return p >= 0; });
  if (scored < horizon + 1)
    return {"progress came for " + std::to_string(scored) + " of its " + std::to_string(horizon + 1) + " observations",
            WarmupSuspect::reward};
  // Actions reach this run over a pair of its own: none at all says that pair has not matched
  // yet, not that the learner's update went astray.
  if (actions.count == 0) return {"this run heard none of its actions yet", WarmupSuspect::none};
  if (adapter_expected && actions.newest_adapter < 1)
    return {"no action carried an adapter (the learner's update did not reach the inference service)",
            WarmupSuspect::learner};
  return {};
}

}  // namespace ttvla::orchestrator
