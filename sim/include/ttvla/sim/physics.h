// The ODE world of the cell: table, a WidowX-250S-like 6-DOF arm with a coupled parallel-jaw
// gripper, objects and receptacles. No rendering and no DDS here.
//
// The arm's joints track the inverse kinematics (Eigen, damped least squares) of the end-effector
// target that actions move; grasping is by contact and friction only (no welding, no attach).
// One PhysicsWorld is created at start-up and reset per episode (immutable parameters, mutable
// episode state).
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "ttvla/sim/catalog.h"
#include "ttvla/sim/types.h"

namespace ttvla::sim {

struct PhysicsParams {
  double gravity_mps2 = -9.81;
  double grip_force_n = 40.0;        // jaw closing motor force
  double contact_mu = 1.5;           // finger pads and arm links; with dContactApprox1 (a coefficient)
  double table_friction = 1.0;       // pairs use mu = sqrt(friction_a * friction_b)
  double soft_cfm = 1e-4;
  double soft_erp = 0.2;
  double rolling_friction = 0.002;   // (m) on object-support contacts, so round objects stay put
  int max_contacts = 8;              // asked from the collider per geom pair
  int kept_contacts = 4;             // kept per pair (the most spread-out ones)
  double joint_speed_limit_radps = 3.0;  // joint controllers' velocity limit
  double motion_time_s = 0.16;       // a joint move towards a new IK goal takes at least this
  double jaw_speed_mps = 0.25;       // closing / opening speed of the jaw motor
  double jaw_open_force_n = 20.0;
  double jaw_centering_force_n = 30.0;  // finger A's servo to the palm centre
  double max_opening_m = 0.075;
};

// One robot link as the renderer draws it: a primitive and its world pose.
struct LinkVisual {
  CollisionShape shape;
  Eigen::Isometry3d world_from_link = Eigen::Isometry3d::Identity();
  Eigen::Vector3f color_rgb = Eigen::Vector3f(0.15f, 0.15f, 0.17f);
};

// The success test of the cell: the object's centre within the receptacle's largest horizontal
// half-extent + 1 cm of its centre (xy), the object's lowest point at most 5 cm above the
// receptacle's top surface, touching it, and released (gripper commanded open and not touching
// the object). Measured from the lowest point, so tall objects standing on it pass.
struct SuccessCheck {
  bool success = false;
  double xy_distance_m = 0;       // object centre to receptacle centre
  double xy_limit_m = 0;          // receptacle's largest half-extent + 1 cm
  double height_above_top_m = 0;  // object's lowest point above the receptacle's top surface
  bool in_contact = false;        // object touches the receptacle
  bool released = false;          // gripper open and not touching the object
  std::string reason;             // why it failed ("" on success)
};

class PhysicsWorld {
 public:
  explicit PhysicsWorld(const PhysicsParams& params = {}) : PhysicsWorld(params, alignof(Eigen::Isometry3d)) {}
  ~PhysicsWorld();
  PhysicsWorld(const PhysicsWorld&) = delete;
  PhysicsWorld& operator=(const PhysicsWorld&) = delete;

  const PhysicsParams& params() const;

  // Starts an episode: removes all objects and receptacles, puts the arm in its home pose plus
  // `joint_offsets_rad` (Robot Pose task), opens the gripper and sets the EE target to the EE pose.
  void reset(const std::array<double, kJointCount>& joint_offsets_rad = {});

  // Adds assets resting on the table at (x, y) with yaw about z. Return handles 0, 1, ...
  int add_object(const ObjectSpec& spec, double x_m, double y_m, double yaw_rad);
  int add_receptacle(const ReceptacleSpec& spec, double x_m, double y_m, double yaw_rad);

  // Lets things come to rest after placement (no action applied).
  void settle(int substeps);

  // Applies one control action: moves the EE target (clamped per step and to the workspace) and
  // sets the gripper command. Call step_control() afterwards. Translation is clamped to
  // kMaxTranslationPerStepM (norm), rotation to kMaxRotationPerStepRad (angle); the target is kept
  // in the reachable workspace (wrist within reach, tilt from top-down <= ~69 deg, bounded yaw).
  void apply_action(const Action& action);
  // kSubstepsPerControl physics substeps of kPhysicsDtS.
  void step_control();

  // Mid-episode teleport (Obj. Rep. task): the object is placed resting at (x, y, yaw), at rest.
  void teleport_object(int object, double x_m, double y_m, double yaw_rad);

  // --- state ---
  // Measured grasp-centre frame: z along the fingers (down when top-down), y the jaw axis.
  Eigen::Isometry3d ee_pose() const;
  Eigen::Isometry3d ee_target() const;  // the target that actions move
  std::array<double, kJointCount> joint_positions_rad() const;
  double gripper_opening_m() const;     // distance between the finger pads
  bool gripper_close_commanded() const;
  // Quaternion sign chosen in the hemisphere of the home orientation (qx >= 0 when top-down),
  // so top-down poses do not flip sign.
  Proprio proprio() const;

  int object_count() const;
  int receptacle_count() const;
  Eigen::Isometry3d object_pose(int object) const;
  Eigen::Vector3d object_linear_velocity(int object) const;
  Eigen::Isometry3d receptacle_pose(int receptacle) const;
  const ObjectSpec& object_spec(int object) const;
  const ReceptacleSpec& receptacle_spec(int receptacle) const;

  // Contacts found in the last substep.
  bool object_touches_receptacle(int object, int receptacle) const;
  bool object_touches_gripper(int object) const;
  // Both fingers touch the object and the jaw is closed on it (contact force measured).
  bool object_grasped(int object) const;
  // Smaller of the two fingers' normal contact forces on the object in the last substep.
  double object_grip_force_n(int object) const;
  // The cell's success test (sim/README.md, "Success"), with the measured quantities.
  SuccessCheck check_placement(int object, int receptacle) const;
  bool object_placed_on(int object, int receptacle) const { return check_placement(object, receptacle).success; }
  // Top surface height of a receptacle (its placing surface).
  double receptacle_top_z_m(int receptacle) const;

  // Substeps run since construction (for benchmarks).
  long long substeps_run() const;

  // The home pose of the arm (before Robot Pose offsets) and its grasp-centre pose.
  static std::array<double, kJointCount> home_joint_positions_rad();
  static Eigen::Isometry3d home_ee_pose();

  std::vector<LinkVisual> robot_visuals() const;

 private:
  // Eigen's fixed-size alignment depends on the SIMD flags (-march): a caller compiled with other
  // flags than ttvla_sim lays out every Isometry3d differently and corrupts memory silently. The
  // inline constructor passes the caller's alignment; a mismatch throws std::logic_error.
  PhysicsWorld(const PhysicsParams& params, std::size_t caller_eigen_alignment);

  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::sim
