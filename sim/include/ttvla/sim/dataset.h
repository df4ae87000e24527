// The demonstration dataset written by `ttvla collect` and read by `ttvla train`.
//
// A dataset is a folder:
//   manifest.json            {"format": "ttvla-demos/1", "frame_width", "frame_height",
//                             "episodes": [{"file", "task", "seed", "instruction", "steps",
//                                           "success", "object", "receptacle"}, ...]}
//   episode_000000.ttvd.zst  one episode, a zstd stream (one frame) of the bytes below.
//
// Episode file, little-endian, after zstd decompression:
//   offset 0   char[4]   magic "TTVD"
//          4   u32       version: 2 (1: the same without the progress field; still read)
//          8   u32       frame_width  W
//         12   u32       frame_height H
//         16   u32       steps T (transitions)
//         20   u32       instruction length L, then L bytes UTF-8 (no terminator)
//   then T records, one per control step t = 0..T-1:
//              u8[W*H*3] observation o_t, RGB8, top row first (resized from 640x480, INTER_AREA)
//              f32[8]    proprio at o_t  [ee_x, ee_y, ee_z, qw, qx, qy, qz, gripper_opening_m]
//              f32[7]    action a_t taken after o_t (the executed one, noise included)
//              f32[7]    expert action (the label: what the expert wanted before noise)
//              f32[3]    target object position (m, world) at o_t
//              u8        stage at o_t: 0 reach, 1 grasped, 2 over receptacle, 3 placed (released on it)
//              u8        expert phase at o_t: 0 approach, 1 descend, 2 close, 3 lift, 4 carry,
//                        5 lower, 6 release, 7 retreat, 8 done (ScriptedExpert::phase); 255 other
//              f32       staged progress at o_t in [0, 1] (StagedProgress, sim/progress.h)
//                        (version 2 only: the learned progress estimator's label)
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace ttvla::sim {

struct DemoStep {
  std::vector<uint8_t> rgb;  // W*H*3
  std::array<float, 8> proprio{};
  std::array<float, 7> action{};
  std::array<float, 7> expert_action{};
  std::array<float, 3> object_position_m{};
  uint8_t stage = 0;
  uint8_t expert_phase = 0;
  float progress = 0;  // staged progress at o_t (NaN when read from a version 1 file)
};

struct DemoEpisode {
  uint32_t frame_width = 0, frame_height = 0;
  std::string instruction;
  std::vector<DemoStep> steps;
  bool has_progress = true;  // false for version 1 files (no progress labels)
};

struct DemoEpisodeInfo {
  std::string file, task, instruction, object, receptacle;
  uint64_t seed = 0;
  int steps = 0;
  bool success = false;
};

// Writes one episode file (zstd level 3). Throws naming the path on I/O errors.
void write_demo_episode(const std::string& path, const DemoEpisode& episode);
// Reads and validates one episode file; errors name the path and the byte offset.
DemoEpisode read_demo_episode(const std::string& path);

void write_demo_manifest(const std::string& dir, uint32_t frame_width, uint32_t frame_height,
                         const std::vector<DemoEpisodeInfo>& episodes);
std::vector<DemoEpisodeInfo> read_demo_manifest(const std::string& dir, uint32_t* frame_width,
                                                uint32_t* frame_height);

}  // namespace ttvla::sim
