// Forward / inverse kinematics of the WidowX-250S-like arm (see robot_kinematics.h).
#include "robot_kinematics.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cassert>
#include <cmath>

namespace ttvla::sim::robot {
namespace {

enum class Axis { X, Y, Z };

struct JointDef {
  Eigen::Vector3d offset_in_parent;  // joint origin in the previous joint's frame
  Axis axis;
};

const std::array<JointDef, kJointCount>& chain() {
  static const std::array<JointDef, kJointCount> joints = {{
      {{0.0, 0.0, kWaistHeightM}, Axis::Z},
      {{0.0, 0.0, kShoulderAboveWaistM}, Axis::Y},
      {{kUpperArmForwardM, 0.0, kUpperArmUpM}, Axis::Y},
      {{kElbowToRollM, 0.0, 0.0}, Axis::X},
      {{kRollToWristM, 0.0, 0.0}, Axis::Y},
      {{kWristToRotateM, 0.0, 0.0}, Axis::X},
  }};
  return joints;
}

Eigen::Vector3d unit(Axis axis) {
  switch (axis) {
    case Axis::X: return Eigen::Vector3d::UnitX();
    case Axis::Y: return Eigen::Vector3d::UnitY();
    case Axis::Z: return Eigen::Vector3d::UnitZ();
  }
  return Eigen::Vector3d::UnitZ();
}

}  // namespace

Eigen::Isometry3d world_from_base() {
  Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
  base.translation() = Eigen::Vector3d(kRobotBaseXY.x(), kRobotBaseXY.y(), 0.0);
  return base;
}

const Eigen::Matrix3d& link_from_ee_rotation() {
  // Columns: ee x = link z, ee y = -link y, ee z = link x.
  static const Eigen::Matrix3d r = (Eigen::Matrix3d() << 0, 0, 1, 0, -1, 0, 1, 0, 0).finished();
  return r;
}

Eigen::Vector3d shoulder_position_world() {
  return world_from_base() * Eigen::Vector3d(0.0, 0.0, kWaistHeightM + kShoulderAboveWaistM);
}

const Joints& joint_lower_rad() {
  static const Joints lo = (Joints() << -M_PI, -1.88, -2.15, -M_PI, -1.75, -M_PI).finished();
  return lo;
}

const Joints& joint_upper_rad() {
  static const Joints hi = (Joints() << M_PI, 1.99, 1.60, M_PI, 2.15, M_PI).finished();
  return hi;
}

Joints clamp_to_limits(const Joints& q) {
  return q.cwiseMax(joint_lower_rad()).cwiseMin(joint_upper_rad());
}

void forward_kinematics(const Joints& q, ArmFrames* frames) {
  assert(frames != nullptr);
  Eigen::Isometry3d pose = world_from_base();
  for (int i = 0; i < kJointCount; ++i) {
    const JointDef& joint = chain()[i];
    pose.translate(joint.offset_in_parent);
    pose.rotate(Eigen::AngleAxisd(q[i], unit(joint.axis)));
    frames->joint[i] = pose;
  }
  Eigen::Isometry3d ee = pose;
  ee.translate(Eigen::Vector3d(kRotateToGraspM, 0.0, 0.0));
  ee.linear() = ee.linear() * link_from_ee_rotation();
  frames->ee = ee;
}

Eigen::Isometry3d ee_pose(const Joints& q) {
  ArmFrames frames;
  forward_kinematics(q, &frames);
  return frames.ee;
}

Eigen::Matrix<double, 6, kJointCount> jacobian(const ArmFrames& frames) {
  Eigen::Matrix<double, 6, kJointCount> j;
  const Eigen::Vector3d p = frames.ee.translation();
  for (int i = 0; i < kJointCount; ++i) {
    const Eigen::Vector3d axis = frames.joint[i].linear() * unit(chain()[i].axis);
    j.block<3, 1>(0, i) = axis.cross(p - frames.joint[i].translation());
    j.block<3, 1>(3, i) = axis;
  }
  return j;
}

Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& rotation) {
  const Eigen::AngleAxisd aa(rotation);
  return aa.axis() * aa.angle();
}

Eigen::Matrix3d top_down_rotation(double yaw_rad) {
  return Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
         Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
}

IkResult solve_ik(const Eigen::Isometry3d& target, const Joints& seed, const IkOptions& options) {
  IkResult result;
  Joints q = clamp_to_limits(seed);
  ArmFrames frames;
  for (int it = 0; it <= options.max_iterations; ++it) {
    forward_kinematics(q, &frames);
    Eigen::Vector3d e_p = target.translation() - frames.ee.translation();
    Eigen::Vector3d e_r = rotation_vector(target.linear() * frames.ee.linear().transpose());
    result.position_error_m = e_p.norm();
    result.rotation_error_rad = e_r.norm();
    result.iterations = it;
    if (result.position_error_m < options.position_tolerance_m &&
        result.rotation_error_rad < options.rotation_tolerance_rad) {
      result.converged = true;
      break;
    }
    if (it == options.max_iterations) break;
    if (result.position_error_m > options.max_step_position_m)
      e_p *= options.max_step_position_m / result.position_error_m;
    if (result.rotation_error_rad > options.max_step_rotation_rad)
      e_r *= options.max_step_rotation_rad / result.rotation_error_rad;
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() = e_p;
    e.tail<3>() = e_r;
    const Eigen::Matrix<double, 6, kJointCount> j = jacobian(frames);
    Eigen::Matrix<double, 6, 6> jjt = j * j.transpose();
    jjt.diagonal().array() += options.damping * options.damping;
    const Joints dq = j.transpose() * jjt.ldlt().solve(e);
    q = clamp_to_limits(q + dq);
  }
  result.q = q;
  return result;
}

const Eigen::Vector3d& home_ee_position() {
  static const Eigen::Vector3d home(-0.13, 0.0, 0.19);
  return home;
}

const Joints& home_joints() {
  // Solved once from a seed in the elbow-up, wrist-down family; deterministic.
  static const Joints home = [] {
    Eigen::Isometry3d target = Eigen::Isometry3d::Identity();
    target.translation() = home_ee_position();
    target.linear() = top_down_rotation(0.0);
    const Joints seed = (Joints() << 0.0, -0.2, 0.6, 0.0, 1.1, 0.0).finished();
    IkOptions options;
    options.max_iterations = 200;
    const IkResult r = solve_ik(target, seed, options);
    assert(r.converged);
    return r.q;
  }();
  return home;
}

}  // namespace ttvla::sim::robot
