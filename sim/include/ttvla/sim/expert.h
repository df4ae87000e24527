// A scripted pick-and-place expert on privileged state, for demonstrations, tests and as a
// reference policy. It reads poses, never pixels; it closes the loop each step (re-plans from the
// measured state), so it recovers from perturbations such as injected noise or a teleported object.
#pragma once

#include <Eigen/Geometry>
#include <string>

#include "ttvla/sim/catalog.h"
#include "ttvla/sim/types.h"

namespace ttvla::sim {

// What the expert sees: everything comes from the simulator's state (the SimState topic).
struct ExpertInput {
  Eigen::Isometry3d ee_pose = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d ee_target = Eigen::Isometry3d::Identity();
  double gripper_opening_m = 0.0;
  bool object_grasped = false;
  Eigen::Isometry3d object_pose = Eigen::Isometry3d::Identity();
  CollisionShape object_shape;
  Eigen::Isometry3d receptacle_pose = Eigen::Isometry3d::Identity();
  CollisionShape receptacle_shape;
};

struct ExpertParams {
  double approach_height_m = 0.08;   // above the grasp point before descending
  double carry_height_m = 0.10;      // lift above the table while carrying
  double max_step_m = 0.04;          // per control step
  double max_rotation_step_rad = 0.4;
  double position_tolerance_m = 0.006;
};

class ScriptedExpert {
 public:
  explicit ScriptedExpert(const ExpertParams& params = {});
  void reset();
  Action act(const ExpertInput& input);
  // Current phase name ("approach", "descend", "close", "lift", "carry", "lower", "release",
  // "retreat", "done"): for logs and tests.
  const std::string& phase() const;

 private:
  ExpertParams params_;
  std::string phase_;
  int phase_steps_ = 0;
};

}  // namespace ttvla::sim
