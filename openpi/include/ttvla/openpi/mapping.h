// How the cell's observations become an openpi request and a server's action chunk becomes the
// cell's actions: the mapping file (deploy/openpi/libero.yaml documents every key; its values
// are openpi's LIBERO example's) and the conversions it configures. No DDS, no sockets.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <map>
#include <string>
#include <vector>

#include "ttvla/openpi/codec.h"

namespace ttvla::openpi {

// The parts of the state vector, in the order the mapping lists them.
enum class StateField {
  ee_position,         // 3: x, y, z (m), world frame
  ee_quaternion_wxyz,  // 4
  ee_axis_angle,       // 3: the orientation as an axis-angle (rad), as LIBERO's quat2axisangle
  gripper_opening,     // 1: finger gap (m)
  gripper_fingers,     // 2: each finger's position, +gap/2 and -gap/2 (m), as a two-finger gripper's qpos
};

struct Mapping {
  std::string image_key = "observation/image";
  std::string wrist_image_key = "observation/wrist_image";  // "" = not sent; else the one camera again
  int image_height = 224, image_width = 224;                 // after resize with padding
  std::string state_key = "observation/state";
  std::vector<StateField> state_layout = {StateField::ee_position, StateField::ee_axis_angle,
                                          StateField::gripper_fingers};
  std::string prompt_key = "prompt";
  // A server action row: [dx, dy, dz, rx, ry, rz, gripper, ...] scaled as below; columns past
  // the seventh are ignored.
  double translation_scale_m = 0.05;  // a server value of 1 is this many metres per step
  double rotation_scale_rad = 0.5;    // ... and this many radians per step
  double gripper_open_sign = -1;      // the sign of the server's gripper value that opens (LIBERO: -1)
  int replan_steps = 5;               // actions executed from each chunk before asking again
  bool forward_progress = false;      // add the ttvla/* progress fields to each request

  // Reads a mapping file; every error names the file and the key. Keys left out keep the
  // defaults above (openpi's LIBERO example).
  static Mapping load(const std::string& path);
  size_t state_size() const;
};

// openpi's image_tools.resize_with_pad: scales an RGB8 frame (row-major, top row first) to fit
// height x width keeping its aspect ratio, centred on black. Shrinking averages the source
// pixels, as PIL's bilinear filter does when it reduces (the sizes and padding are openpi's
// exactly; pixel values agree to the filters' difference).
void resize_with_pad(const uint8_t* rgb, int width, int height, int out_width, int out_height,
                     std::vector<uint8_t>& out);

// The state vector of `proprio` ([ee_x, ee_y, ee_z, qw, qx, qy, qz, gripper_opening]).
std::vector<double> state_of(const Mapping& m, const float* proprio);

// One server action row (at least 7 values) as the cell's control (docs/POLICY.md).
std::array<float, 7> control_of(const Mapping& m, const double* row);

// Progress to forward: what arrived for one episode since the previous request.
struct ProgressSince {
  uint64_t episode_id = 0;
  std::vector<int64_t> steps;
  std::vector<double> progress;
  std::vector<int64_t> reward_steps;  // the forwarded steps t > 0 whose p(t - 1) is known
  std::vector<double> reward;         // p(t) - p(t - 1) for each of them
  bool empty() const { return steps.empty(); }
};

// The progress of the current and the previous episode, and what of it the server has not been
// sent: the previous episode's last values (its final observation's among them) arrive after its
// last request and go with the next episode's first.
class ProgressLog {
 public:
  void add(uint64_t episode_id, uint32_t step, float progress);
  // What of `episode_id` has not been sent yet; marks it sent.
  ProgressSince take_unsent(uint64_t episode_id);
  // The unsent rest of the latest episode before `episode_id` (empty if none).
  ProgressSince take_unsent_before(uint64_t episode_id);

 private:
  struct Episode {
    std::map<int64_t, double> by_step;
    int64_t sent_through = -1;
  };
  std::map<uint64_t, Episode> episodes_;  // at most two: episode ids of a run increase
};

// The request for one observation; its image stays in `scratch`, which must outlive encoding.
struct Frame {
  const uint8_t* rgb;
  int width, height;
  const float* proprio;
  std::string instruction;
  uint64_t episode_id;
  uint32_t step;
  bool continual = false;  // the episode keeps the previous one's adaptation (EpisodeCommand.continual)
};
// The ttvla/* fields (docs/POLICY.md) are added when `progress` is given: the current episode's,
// and `previous` when it holds the unsent rest of the episode before.
void make_request(const Mapping& m, const Frame& frame, const ProgressSince* progress, const ProgressSince* previous,
                  std::vector<uint8_t>& scratch, Request& out);

// The queue of one episode's actions: the first replan_steps rows of each chunk.
class ActionQueue {
 public:
  explicit ActionQueue(int replan_steps) : replan_steps_(replan_steps) {}
  void reset() { rows_.clear(); }
  bool empty() const { return rows_.empty(); }
  void push_chunk(const Reply& reply);
  std::array<double, 7> pop();

 private:
  int replan_steps_;
  std::deque<std::array<double, 7>> rows_;
};

}  // namespace ttvla::openpi
