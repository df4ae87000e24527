// The task suite as data: the training setting and the 15 unseen tasks of TT-VLA / RL4VLA
// (sim/README.md), loaded from sim/tasks.yaml, and the seeded sampling of one episode's
// scene from a task. Nothing here simulates or renders; env.h does.
#pragma once

#include <array>
#include <map>
#include <cstdint>
#include <string>
#include <vector>

#include "ttvla/sim/catalog.h"
#include "ttvla/sim/types.h"

namespace ttvla::sim {

enum class OverlayMode { None, Texture, Noise };
enum class InstructionSet { Training, Unseen };

// One task: the training setting plus the randomisations that make it unseen.
struct TaskSpec {
  std::string id;     // "obj_pos"
  std::string label;  // "Obj. Pos." (the paper's column name)
  std::string group;  // "training", "execution", "vision", "semantics"

  AssetSet object_set = AssetSet::Training;
  int object_count = 1;  // > 1: the instruction names one of them (M-Obj.)
  AssetSet receptacle_set = AssetSet::Training;  // training = the yellow plate
  int receptacle_count = 1;                      // > 1: M Recep. (instruction names one)
  bool distractor_receptacle = false;            // Dist Recep.: an unseen receptacle not used
  AssetSet table_set = AssetSet::Training;
  InstructionSet instructions = InstructionSet::Training;

  // Layout: positions on a square grid of `grid_points` per side centred on the work area;
  // `ring_only` keeps only the border points (Obj. Pos.).
  double grid_half_extent_m = 0.075;
  int grid_points = 6;
  bool ring_only = false;
  std::vector<double> object_yaws_deg{0, 45, 90, 135};

  // Robot Pose: each arm joint gets an offset drawn from these values (wrist joints from
  // wrist_offsets_rad); empty means the fixed home pose.
  std::vector<double> joint_offsets_rad;
  std::vector<double> wrist_offsets_rad;

  // Obj. Rep.: at this step the object is teleported (-1: never).
  int reposition_step = -1;
  double reposition_min_distance_m = 0.15;
  double reposition_min_receptacle_distance_m = 0.07;

  OverlayMode overlay = OverlayMode::None;
  double overlay_alpha = 0.0;

  // Calib. Shift: the cell executes the commanded xy translation rotated by this angle about the
  // world z axis (a miscalibrated camera-to-arm transform); 0 = as commanded.
  double action_rotation_deg = 0.0;
};

struct PlacedAsset {
  std::string id;
  double x_m = 0, y_m = 0, yaw_rad = 0;
};

// Everything random about one episode, drawn from (task, seed) alone.
struct EpisodeSetup {
  std::string task_id;
  uint64_t seed = 0;
  std::string table_id;
  std::vector<PlacedAsset> objects;      // objects[0] is the one the instruction names
  std::vector<PlacedAsset> receptacles;  // receptacles[0] is the target
  std::string instruction;
  std::array<double, kJointCount> joint_offsets_rad{};
  int reposition_step = -1;
  PlacedAsset reposition_to;  // objects[0]'s new place at reposition_step
  OverlayMode overlay = OverlayMode::None;
  double overlay_alpha = 0.0;
  std::string overlay_texture_id;
};

class TaskSuite {
 public:
  // Loads tasks and instruction templates; errors name the file, the task and the key.
  static TaskSuite load(const std::string& path);
  // sim/tasks.yaml of the source tree, or $TTVLA_TASKS.
  static std::string default_path();

  const std::vector<TaskSpec>& tasks() const { return tasks_; }
  const TaskSpec& task(const std::string& id) const;  // throws naming the known ids
  // A suite name (training, execution, vision, semantics, unseen) or one task id -> task ids.
  std::vector<std::string> resolve_suite(const std::string& suite) const;

  const std::vector<std::string>& training_templates() const { return training_templates_; }
  const std::vector<std::string>& unseen_templates() const { return unseen_templates_; }

  // Draws one episode's scene. Deterministic in (task, seed, catalog).
  EpisodeSetup sample(const TaskSpec& task, const Catalog& catalog, uint64_t seed) const;

 private:
  std::string path_;
  std::vector<TaskSpec> tasks_;
  std::map<std::string, std::vector<std::string>> suites_;
  std::vector<std::string> training_templates_;
  std::vector<std::string> unseen_templates_;
};

// "put $O on $R" with $O, $R substituted.
std::string fill_template(const std::string& templ, const std::string& object_name,
                          const std::string& receptacle_name);

}  // namespace ttvla::sim
