// Reading `ttvla collect` datasets for the trainers (`ttvla train policy|progress`).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "ttvla/sim/dataset.h"

namespace ttvla::cli {

// Reads every episode of the `ttvla collect` datasets in
// `dirs` with a progress bar, checking that all have one frame size (set in *frame_w, *frame_h);
// `wanted(info)` false skips an episode unread. `visit` gets each episode and the index of its
// instruction in *instructions (appended when new). Frames after the expert is done: at most
// `max_idle_steps` per episode are kept (< 0: all), `*idle_dropped` counts the others, and
// `keep(step)` says for each step whether it is kept.
struct DemoVisit {
  const sim::DemoEpisode& episode;
  const std::string& path;
  int32_t instruction;
  std::vector<bool> keep;
};
void for_each_demo_episode(const std::vector<std::string>& dirs, int max_idle_steps, int* frame_w, int* frame_h,
                           std::vector<std::string>* instructions, size_t* idle_dropped,
                           const std::function<bool(const sim::DemoEpisodeInfo&)>& wanted,
                           const std::function<void(const DemoVisit&)>& visit);
}  // namespace ttvla::cli
