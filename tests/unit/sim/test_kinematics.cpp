// Unit tests of the arm's kinematics: forward kinematics conventions, the Jacobian, and the
// damped-least-squares IK over the work area.
#include <gtest/gtest.h>

#include <cmath>

#include "../../../sim/src/robot_kinematics.h"
#include "ttvla/common/rng.h"

namespace ttvla::sim::robot {
namespace {

TEST(Kinematics, HomePoseIsTopDownAtTheHomePosition) {
  const Eigen::Isometry3d ee = ee_pose(home_joints());
  EXPECT_NEAR((ee.translation() - home_ee_position()).norm(), 0.0, 1e-4);
  EXPECT_NEAR((ee.linear() - top_down_rotation(0.0)).norm(), 0.0, 1e-3);
  // ee z along the fingers points down.
  EXPECT_LT(ee.linear()(2, 2), -0.999);
}

TEST(Kinematics, ZeroPoseMatchesTheLinkLengths) {
  const Eigen::Isometry3d ee = ee_pose(Joints::Zero());
  const double reach_x = kUpperArmForwardM + kElbowToRollM + kRollToWristM + kWristToGraspM;
  const double height = kWaistHeightM + kShoulderAboveWaistM + kUpperArmUpM;
  EXPECT_NEAR(ee.translation().x(), kRobotBaseXY.x() + reach_x, 1e-12);
  EXPECT_NEAR(ee.translation().y(), kRobotBaseXY.y(), 1e-12);
  EXPECT_NEAR(ee.translation().z(), height, 1e-12);
  // Fingers point forward (+x) in the zero pose.
  EXPECT_NEAR(ee.linear()(0, 2), 1.0, 1e-12);
}

TEST(Kinematics, JacobianMatchesFiniteDifferences) {
  Rng rng(3);
  for (int trial = 0; trial < 10; ++trial) {
    Joints q = home_joints();
    for (int i = 0; i < kJointCount; ++i) q[i] += rng.uniform(-0.3, 0.3);
    ArmFrames frames;
    forward_kinematics(q, &frames);
    const auto j = jacobian(frames);
    const double h = 1e-6;
    for (int i = 0; i < kJointCount; ++i) {
      Joints qp = q;
      qp[i] += h;
      const Eigen::Isometry3d ep = ee_pose(qp);
      const Eigen::Vector3d dv = (ep.translation() - frames.ee.translation()) / h;
      const Eigen::Vector3d dw = rotation_vector(ep.linear() * frames.ee.linear().transpose()) / h;
      EXPECT_NEAR((dv - j.block<3, 1>(0, i)).norm(), 0.0, 1e-5);
      EXPECT_NEAR((dw - j.block<3, 1>(3, i)).norm(), 0.0, 1e-5);
    }
  }
}

TEST(Kinematics, IkReachesTargetsInWorkspace) {
  // Top-down targets over the whole work area (grid, ring and teleport area), grasp to carry
  // heights, any grasp yaw; solved from the home seed as the cell's first step would.
  Rng rng(7);
  int solved = 0;
  const int trials = 300;
  for (int trial = 0; trial < trials; ++trial) {
    const double x = rng.uniform(-0.12, 0.12), y = rng.uniform(-0.15, 0.15), z = rng.uniform(0.017, 0.15);
    const double radial = std::atan2(y - kRobotBaseXY.y(), x - kRobotBaseXY.x());
    const double yaw = radial + rng.uniform(-M_PI / 2, M_PI / 2);
    Eigen::Isometry3d target = Eigen::Isometry3d::Identity();
    target.translation() = Eigen::Vector3d(x, y, z);
    target.linear() = top_down_rotation(yaw);
    IkOptions options;
    options.max_iterations = 200;
    const IkResult r = solve_ik(target, home_joints(), options);
    const Eigen::Isometry3d reached = ee_pose(r.q);
    if ((reached.translation() - target.translation()).norm() < 1e-4 &&
        rotation_vector(reached.linear() * target.linear().transpose()).norm() < 1e-3)
      ++solved;
    for (int i = 0; i < kJointCount; ++i) {
      EXPECT_GE(r.q[i], joint_lower_rad()[i]);
      EXPECT_LE(r.q[i], joint_upper_rad()[i]);
    }
  }
  EXPECT_EQ(solved, trials);
}

TEST(Kinematics, IkTracksSmallStepsFromThePreviousSolution) {
  // The cell re-solves from the previous goal after each action (<= 5 cm, <= 0.5 rad).
  Joints q = home_joints();
  Eigen::Isometry3d target = ee_pose(q);
  Rng rng(11);
  for (int step = 0; step < 60; ++step) {
    Eigen::Vector3d p = target.translation() + Eigen::Vector3d(rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03),
                                                               rng.uniform(-0.03, 0.03));
    p = p.cwiseMax(Eigen::Vector3d(-0.1, -0.12, 0.03)).cwiseMin(Eigen::Vector3d(0.1, 0.12, 0.2));
    target.translation() = p;
    target.linear() = Eigen::AngleAxisd(rng.uniform(-0.2, 0.2), Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                      target.linear();
    const IkResult r = solve_ik(target, q);
    ASSERT_TRUE(r.converged) << "step " << step;
    // Continuity: no jump to another IK branch.
    EXPECT_LT((r.q - q).cwiseAbs().maxCoeff(), 1.0);
    q = r.q;
  }
}

TEST(Kinematics, IkIsDeterministic) {
  Eigen::Isometry3d target = Eigen::Isometry3d::Identity();
  target.translation() = Eigen::Vector3d(0.05, -0.06, 0.04);
  target.linear() = top_down_rotation(0.7);
  const IkResult a = solve_ik(target, home_joints());
  const IkResult b = solve_ik(target, home_joints());
  for (int i = 0; i < kJointCount; ++i) EXPECT_EQ(a.q[i], b.q[i]);
}

}  // namespace
}  // namespace ttvla::sim::robot
