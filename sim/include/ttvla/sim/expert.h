// A scripted pick-and-place expert on privileged state, for demonstrations, tests and as a
// reference policy. It reads poses, never pixels; it closes the loop each step (re-plans from the
// measured state), so it recovers from perturbations such as injected noise or a teleported object.
#pragma once

#include <Eigen/Geometry>
#include <cstddef>
#include <string>
#include <vector>

#include "ttvla/sim/catalog.h"
#include "ttvla/sim/types.h"

namespace ttvla::sim {

class PhysicsWorld;

// Another object on the table, which the expert keeps its fingers away from and carries over.
struct ExpertObstacle {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  CollisionShape shape;
};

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
  std::vector<ExpertObstacle> obstacles;  // optional: the other objects
};

// What the expert sees of a world: target object 0 on receptacle 0; with_obstacles adds the
// other objects and receptacles. The one construction used by Env, the tests and the trials.
ExpertInput observe_world(const PhysicsWorld& world, bool with_obstacles = true);

struct ExpertParams {
  double approach_height_m = 0.06;   // above the grasp point before descending
  double carry_height_m = 0.04;      // object bottom above the receptacle top / obstacles while carrying
  double place_height_m = 0.006;     // object bottom above the receptacle top when released
  double max_step_m = 0.04;          // per control step (the cell clamps at kMaxTranslationPerStepM)
  double max_rotation_step_rad = 0.4;
  double position_tolerance_m = 0.004;
  double rotation_tolerance_rad = 0.05;
  // Share of the remaining xy error the approach above the object closes per step (then clamped
  // to max_step_m). 1 closes it at once; below 1 the approach slows as it nears the grasp point,
  // so a demonstration holds several frames of fine alignment whose labels are proportional to
  // the error, instead of one exact final step (a learner that misjudges the error by a
  // centimetre then moves by half a centimetre too much, not by a full step).
  double approach_gain = 1.0;
  // When another policy acts and the expert only labels (DAgger), the state can contradict the
  // phase: the policy grasped the object during the approach, or still holds it after the
  // expert's release. On: each step first re-derives the phase from such states (a grasp means
  // lift, unless the object already rests on the receptacle; retreat or done with the object
  // off the receptacle means approach). Off, the expert's own rollouts never meet them except
  // through injected perturbations, and its demonstrations stay as they were.
  bool replan_from_state = false;
  // Labelling another policy, too: it cannot reach millimetre alignment above the object, and a
  // label that keeps saying "align first" teaches it never to descend. On: descend from any
  // height once the open jaw's slack covers the xy error (as the expert always does when already
  // low) and the yaw is within twice rotation_tolerance_rad.
  bool descend_within_jaw_slack = false;
  double close_tolerance_m = 0.002;  // target this close to the grasp point (ee within 2.5x): close
};

// The expert as the labeller of another policy's rollouts (DAgger): replanning from the state, and
// the tolerances of a grasp (the open jaw is 7.5 cm, the objects 2-5 cm across it).
ExpertParams labelling_expert_params();

class ScriptedExpert {
 public:
  explicit ScriptedExpert(const ExpertParams& params = {}) : ScriptedExpert(params, alignof(Eigen::Isometry3d)) {}
  void reset();
  Action act(const ExpertInput& input);
  // Current phase name ("approach", "descend", "close", "lift", "carry", "lower", "release",
  // "retreat", "done"): for logs and tests.
  const std::string& phase() const;

 private:
  // See PhysicsWorld: throws std::logic_error when the caller's Eigen alignment (SIMD flags)
  // differs from ttvla_sim's, since ExpertInput would be read with the wrong layout.
  ScriptedExpert(const ExpertParams& params, std::size_t caller_eigen_alignment);
  void set_phase(const char* phase);

  ExpertParams params_;
  std::string phase_;
  int phase_steps_ = 0;   // steps spent in the current phase
  int lost_steps_ = 0;    // consecutive steps without a grasp while carrying
  // The jaw can aim at yaw or yaw + pi: the one committed to (see act()).
  double committed_grasp_yaw_rad_ = 0.0;
  int stalled_steps_ = 0;
  double last_target_yaw_rad_ = 0.0;
};

}  // namespace ttvla::sim
