// Kinematics of the WidowX-250S-like arm: joint chain, forward kinematics, geometric Jacobian and
// damped-least-squares inverse kinematics (position + orientation). Private to ttvla_sim.
//
// Joints, in order: waist (z), shoulder (y), elbow (y), forearm roll (x), wrist angle (y), wrist
// rotate (x). At zero angles the upper arm points up and the forearm and gripper point along +x of
// the base; positive shoulder / elbow / wrist-angle angles tip the arm forward and down.
//
// End-effector (grasp-centre) frame: z along the fingers (from the palm towards the tips), y the
// jaw axis (the fingers separate along y), x = y cross z. Top-down with yaw psi it is
// Rz(psi) * diag(1, -1, -1).
#pragma once

#include <Eigen/Geometry>
#include <array>

#include "ttvla/sim/types.h"

namespace ttvla::sim::robot {

using Joints = Eigen::Matrix<double, kJointCount, 1>;

// Distances of the chain (metres), close to the WidowX-250S's.
constexpr double kWaistHeightM = 0.072;       // base plate to waist joint
constexpr double kShoulderAboveWaistM = 0.03865;
constexpr double kUpperArmForwardM = 0.05;    // shoulder -> elbow offset along x
constexpr double kUpperArmUpM = 0.25;         // shoulder -> elbow along z
constexpr double kElbowToRollM = 0.06;
constexpr double kRollToWristM = 0.19;        // elbow -> wrist angle joint = 0.25
constexpr double kWristToRotateM = 0.065;
constexpr double kRotateToGraspM = 0.095;     // wrist angle joint -> grasp centre = 0.16
constexpr double kWristToGraspM = kWristToRotateM + kRotateToGraspM;
// Reach of the wrist-angle joint from the shoulder joint (with a margin to the straight arm).
constexpr double kMaxWristReachM = 0.50;
constexpr double kMinWristReachM = 0.12;

// Finger pads in the grasp-centre frame (z along the fingers, y the jaw axis). The pads run from
// kTipBelowGraspM beyond the grasp centre back to the palm's underside.
constexpr double kPadWidthM = 0.022;       // along ee x
constexpr double kPadThicknessM = 0.01;    // along ee y
constexpr double kPadLengthM = 0.07;       // along ee z
constexpr double kTipBelowGraspM = 0.015;
constexpr double kPalmBehindGraspM = kPadLengthM - kTipBelowGraspM;

// Joint frames in the world (after each joint's rotation) and the grasp-centre frame.
struct ArmFrames {
  std::array<Eigen::Isometry3d, kJointCount> joint;
  Eigen::Isometry3d ee = Eigen::Isometry3d::Identity();
};

// World pose of the robot base (kRobotBaseXY on the table, facing +x).
Eigen::Isometry3d world_from_base();
// Rotation of the grasp-centre frame in the wrist-rotate joint frame.
const Eigen::Matrix3d& link_from_ee_rotation();
// Position of the shoulder joint in the world (constant: the waist turns about it).
Eigen::Vector3d shoulder_position_world();

const Joints& joint_lower_rad();
const Joints& joint_upper_rad();
Joints clamp_to_limits(const Joints& q);

void forward_kinematics(const Joints& q, ArmFrames* frames);
Eigen::Isometry3d ee_pose(const Joints& q);
// 6 x kJointCount geometric Jacobian of the grasp centre: rows [linear; angular], world frame.
Eigen::Matrix<double, 6, kJointCount> jacobian(const ArmFrames& frames);

// The rotation vector (axis * angle, angle in [0, pi]) of R.
Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& rotation);
// The top-down grasp rotation with yaw psi: Rz(psi) * diag(1, -1, -1).
Eigen::Matrix3d top_down_rotation(double yaw_rad);

struct IkOptions {
  int max_iterations = 60;
  double damping = 0.01;                // DLS lambda
  double position_tolerance_m = 1e-5;
  double rotation_tolerance_rad = 1e-4;
  double max_step_position_m = 0.05;    // error clamped per iteration for robustness far away
  double max_step_rotation_rad = 0.3;
};

struct IkResult {
  Joints q = Joints::Zero();
  double position_error_m = 0.0;
  double rotation_error_rad = 0.0;
  int iterations = 0;
  bool converged = false;
};

// Damped least squares from `seed`, joint limits enforced each iteration. Deterministic.
IkResult solve_ik(const Eigen::Isometry3d& target, const Joints& seed, const IkOptions& options = {});

// Home pose: grasp centre top-down above the robot side of the work area (kHomeEePosition).
const Eigen::Vector3d& home_ee_position();
const Joints& home_joints();

}  // namespace ttvla::sim::robot
