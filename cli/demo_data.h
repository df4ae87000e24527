// `ttvla collect` datasets as the command line uses them: the expert phase index stored per step,
// and the walk over datasets that both trainers (`ttvla train policy|progress`) read through.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "ttvla/sim/dataset.h"

namespace ttvla::cli {

// DemoStep::expert_phase: the index of ScriptedExpert::phase() in this list (255: unknown).
uint8_t expert_phase_index(const std::string& phase);
constexpr uint8_t kExpertPhaseDone = 8;  // "done": the expert holds still

struct DemoVisit {
  const sim::DemoEpisode& episode;
  const std::string& path;
  int32_t instruction;     // index into *instructions
  std::vector<bool> keep;  // per step: kept (false for idle frames beyond max_idle_steps)
};

// Reads every episode of the datasets in `dirs` with a progress bar, checking that all have one
// frame size (set in *frame_w, *frame_h); `wanted(info)` false skips an episode unread. `visit`
// gets each episode and the index of its instruction in *instructions (appended when new).
// Frames after the expert is done: at most `max_idle_steps` per episode are kept (< 0: all), and
// `*idle_dropped` counts the others.
void for_each_demo_episode(const std::vector<std::string>& dirs, int max_idle_steps, int* frame_w, int* frame_h,
                           std::vector<std::string>* instructions, size_t* idle_dropped,
                           const std::function<bool(const sim::DemoEpisodeInfo&)>& wanted,
                           const std::function<void(const DemoVisit&)>& visit);

}  // namespace ttvla::cli
