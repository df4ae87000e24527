// Basic types and constants of the simulated cell: rates, the action layout and frames.
//
// World frame: z up, metres; the table top is the plane z = 0; the work area is centred on the
// origin; the robot base stands at kRobotBaseXY facing +x.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <string>

namespace ttvla::sim {

constexpr double kPhysicsDtS = 1.0 / 500.0;  // physics at 500 Hz
constexpr double kControlDtS = 1.0 / 5.0;    // control at 5 Hz
constexpr int kSubstepsPerControl = 100;     // kControlDtS / kPhysicsDtS
constexpr int kDefaultHorizonSteps = 160;    // TT-VLA episode horizon (truncation only)

constexpr int kActionDims = 7;
constexpr int kProprioDims = 8;
constexpr int kJointCount = 6;

// Per-step limits of the end-effector-delta action; larger requests are clamped (not rejected),
// as a real controller would saturate.
constexpr double kMaxTranslationPerStepM = 0.05;
constexpr double kMaxRotationPerStepRad = 0.5;

const Eigen::Vector2d kRobotBaseXY(-0.32, 0.0);

// The 7-D action of the cell: [dx, dy, dz] in metres and [rx, ry, rz] an axis-angle in radians,
// both world frame and applied to the previous end-effector *target* (not the measured pose);
// gripper: >= 0 opens, < 0 closes (binarised).
struct Action {
  std::array<double, kActionDims> values{};
  Eigen::Vector3d translation_m() const { return {values[0], values[1], values[2]}; }
  Eigen::Vector3d rotation_axis_angle_rad() const { return {values[3], values[4], values[5]}; }
  bool close_gripper() const { return values[6] < 0.0; }
};

// Proprioception published with each observation:
// [ee_x, ee_y, ee_z (m), ee_qw, ee_qx, ee_qy, ee_qz, gripper_opening (m)].
using Proprio = std::array<float, kProprioDims>;

}  // namespace ttvla::sim
