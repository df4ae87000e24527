// See demo_data.h.
#include "demo_data.h"

#include <algorithm>
#include <iterator>
#include <stdexcept>
#include <string_view>

#include "commands.h"

namespace ttvla::cli {
namespace {

constexpr const char* kExpertPhaseNames[] = {"approach", "descend", "close", "lift", "carry",
                                             "lower",    "release", "retreat", "done"};
static_assert(std::string_view(kExpertPhaseNames[kExpertPhaseDone]) == "done");

}  // namespace

uint8_t expert_phase_index(const std::string& phase) {
  for (uint8_t i = 0; i < std::size(kExpertPhaseNames); ++i)
    if (phase == kExpertPhaseNames[i]) return i;
  return 255;
}

void for_each_demo_episode(const std::vector<std::string>& dirs, int max_idle_steps, int* frame_w, int* frame_h,
                           std::vector<std::string>* instructions, size_t* idle_dropped,
                           const std::function<bool(const sim::DemoEpisodeInfo&)>& wanted,
                           const std::function<void(const DemoVisit&)>& visit) {
  for (const auto& dir : dirs) {
    uint32_t fw = 0, fh = 0;
    const auto infos = sim::read_demo_manifest(dir, &fw, &fh);
    if (*frame_w == 0) *frame_w = static_cast<int>(fw), *frame_h = static_cast<int>(fh);
    if (int(fw) != *frame_w || int(fh) != *frame_h)
      throw std::invalid_argument("--data '" + dir + "': frames are " + std::to_string(fw) + "x" + std::to_string(fh) +
                                  ", the other datasets' are " + std::to_string(*frame_w) + "x" +
                                  std::to_string(*frame_h));
    ProgressBar bar("episodes of " + dir, static_cast<int>(infos.size()));
    int done = 0;
    for (const auto& info : infos) {
      bar.update(done++);
      if (!wanted(info)) continue;
      const std::string path = dir + "/" + info.file;
      const sim::DemoEpisode ep = sim::read_demo_episode(path);
      const auto known = std::find(instructions->begin(), instructions->end(), ep.instruction);
      const int32_t instruction = static_cast<int32_t>(known - instructions->begin());
      if (known == instructions->end()) instructions->push_back(ep.instruction);
      std::vector<bool> keep(ep.steps.size(), true);
      int idle = 0;
      for (size_t t = 0; t < ep.steps.size(); ++t)
        if (ep.steps[t].expert_phase == kExpertPhaseDone && max_idle_steps >= 0 && ++idle > max_idle_steps) {
          keep[t] = false;
          ++*idle_dropped;
        }
      visit({ep, path, instruction, std::move(keep)});
    }
    bar.update(done);
  }
}

}  // namespace ttvla::cli
