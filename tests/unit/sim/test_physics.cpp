// Unit tests of the ODE cell: resting objects, friction grasps (no attachment), action clamping,
// workspace limits, determinism across resets, contact reporting and speed.
#include <gtest/gtest.h>

#include <algorithm>
#include <ctime>
#include <cmath>
#include <cstring>
#include <vector>

#include "ttvla/sim/physics.h"

namespace ttvla::sim {
namespace {

ObjectSpec box_object(double x, double y, double z, double mass = 0.1) {
  ObjectSpec o;
  o.id = "box";
  o.mass_kg = mass;
  o.shape.kind = CollisionShape::Kind::Box;
  o.shape.box_size_m = Eigen::Vector3d(x, y, z);
  return o;
}

ObjectSpec round_object(CollisionShape::Kind kind, double r, double length, char axis, double mass = 0.1) {
  ObjectSpec o;
  o.id = "round";
  o.mass_kg = mass;
  o.shape.kind = kind;
  o.shape.radius_m = r;
  o.shape.length_m = length;
  o.shape.axis = axis;
  return o;
}

ReceptacleSpec plate() {
  ReceptacleSpec r;
  r.id = "plate";
  r.shape.kind = CollisionShape::Kind::Cylinder;
  r.shape.radius_m = 0.085;
  r.shape.length_m = 0.02;
  r.shape.axis = 'z';
  return r;
}

Eigen::Matrix3d top_down(double yaw) {
  return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
         Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();
}

// Steps the cell towards a top-down grasp-centre pose with per-step limited actions.
void move_to(PhysicsWorld& w, const Eigen::Vector3d& p, double yaw, bool close, int steps) {
  for (int s = 0; s < steps; ++s) {
    Eigen::Vector3d d = p - w.ee_target().translation();
    if (d.norm() > 0.04) d *= 0.04 / d.norm();
    const Eigen::AngleAxisd aa(top_down(yaw) * w.ee_target().linear().transpose());
    Eigen::Vector3d rv = aa.axis() * aa.angle();
    if (rv.norm() > 0.4) rv *= 0.4 / rv.norm();
    Action a;
    a.values = {d.x(), d.y(), d.z(), rv.x(), rv.y(), rv.z(), close ? -1.0 : 1.0};
    w.apply_action(a);
    w.step_control();
  }
}

// The ee yaw whose jaw (ee y) lies along world angle a.
double yaw_for_jaw_along(double a) { return a + M_PI / 2; }
const double kJawAlongX = yaw_for_jaw_along(0.0);  // for boxes whose 4 cm side is local x at yaw 0

// Grasps an object lying at (x, y) with grasp-centre height z and lifts it by 0.1 m.
void grasp_and_lift(PhysicsWorld& w, double x, double y, double z, double yaw) {
  move_to(w, {x, y, z + 0.08}, yaw, false, 8);
  move_to(w, {x, y, z}, yaw, false, 3);
  move_to(w, {x, y, z}, yaw, true, 2);
  move_to(w, {x, y, z + 0.1}, yaw, true, 4);
}

TEST(Physics, ObjectsRestOnTheTableAtTheirHalfHeight) {
  PhysicsWorld w;
  w.reset();
  w.add_object(box_object(0.04, 0.08, 0.05), -0.07, -0.07, 0.3);
  w.add_object(round_object(CollisionShape::Kind::Cylinder, 0.02, 0.1, 'x'), 0.07, -0.07, 0.0);
  w.add_object(round_object(CollisionShape::Kind::Cylinder, 0.025, 0.08, 'z'), -0.07, 0.07, 0.0);
  w.add_object(round_object(CollisionShape::Kind::Sphere, 0.025, 0.0, 'z'), 0.07, 0.07, 0.0);
  w.add_object(round_object(CollisionShape::Kind::Capsule, 0.018, 0.06, 'x'), 0.0, 0.0, 0.8);
  const Eigen::Vector3d start = w.object_pose(4).translation();
  w.settle(500);
  const double expected_z[] = {0.025, 0.02, 0.04, 0.025, 0.018};
  for (int o = 0; o < w.object_count(); ++o) {
    EXPECT_NEAR(w.object_pose(o).translation().z(), expected_z[o], 1e-3) << "object " << o;
    EXPECT_LT(w.object_linear_velocity(o).norm(), 1e-3) << "object " << o;
  }
  EXPECT_LT((w.object_pose(4).translation() - start).head<2>().norm(), 1e-3);  // the capsule stays put
}

TEST(Physics, GraspHoldsObjectWhileLifting) {
  PhysicsWorld w;
  w.reset();
  w.add_object(box_object(0.04, 0.08, 0.05, 0.3), 0.02, 0.03, 0.0);
  w.settle(50);
  grasp_and_lift(w, 0.02, 0.03, 0.025, kJawAlongX);
  ASSERT_TRUE(w.object_grasped(0));
  EXPECT_NEAR(w.object_grip_force_n(0), w.params().grip_force_n, 0.25 * w.params().grip_force_n);
  EXPECT_NEAR(w.gripper_opening_m(), 0.04, 0.003);  // jaw on the box's 4 cm side
  // Carry sideways and hold: the box follows the grasp centre (friction only).
  move_to(w, {-0.06, -0.04, 0.125}, kJawAlongX, true, 4);
  move_to(w, {-0.06, -0.04, 0.125}, kJawAlongX, true, 3);
  const Eigen::Vector3d offset = w.object_pose(0).translation() - w.ee_pose().translation();
  EXPECT_LT(offset.norm(), 0.01);
  EXPECT_TRUE(w.object_grasped(0));
  EXPECT_TRUE(w.object_touches_gripper(0));
  EXPECT_GT(w.object_pose(0).translation().z(), 0.1);
}

TEST(Physics, GraspHoldsRoundObjects) {
  struct Case {
    ObjectSpec spec;
    double grasp_z;
    double yaw;
  };
  const std::vector<Case> cases = {
      {round_object(CollisionShape::Kind::Cylinder, 0.02, 0.12, 'x', 0.3), 0.02, 0.0},
      {round_object(CollisionShape::Kind::Cylinder, 0.027, 0.1, 'z', 0.3), 0.06, 0.0},
      {round_object(CollisionShape::Kind::Sphere, 0.027, 0.0, 'z', 0.2), 0.027, 0.0},
      {round_object(CollisionShape::Kind::Capsule, 0.018, 0.08, 'x', 0.2), 0.018, 0.0},
  };
  PhysicsWorld w;
  for (const Case& c : cases) {
    w.reset();
    w.add_object(c.spec, 0.0, 0.0, 0.0);
    w.settle(50);
    grasp_and_lift(w, 0.0, 0.0, c.grasp_z, c.yaw);
    move_to(w, {0.06, 0.06, c.grasp_z + 0.1}, c.yaw, true, 4);
    EXPECT_TRUE(w.object_grasped(0)) << static_cast<int>(c.spec.shape.kind);
    EXPECT_GT(w.object_pose(0).translation().z(), c.grasp_z + 0.08) << static_cast<int>(c.spec.shape.kind);
  }
}

TEST(Physics, OpenGripperDropsObject) {
  PhysicsWorld w;
  w.reset();
  w.add_object(box_object(0.04, 0.08, 0.05), 0.0, 0.0, 0.0);
  w.settle(50);
  grasp_and_lift(w, 0.0, 0.0, 0.025, kJawAlongX);
  ASSERT_TRUE(w.object_grasped(0));
  move_to(w, w.ee_target().translation(), kJawAlongX, false, 3);
  EXPECT_FALSE(w.object_grasped(0));
  EXPECT_FALSE(w.object_touches_gripper(0));
  EXPECT_NEAR(w.object_pose(0).translation().z(), 0.025, 2e-3);  // back on the table
  EXPECT_NEAR(w.gripper_opening_m(), w.params().max_opening_m, 1e-3);
}

TEST(Physics, ClosingOnNothingIsNotAGrasp) {
  PhysicsWorld w;
  w.reset();
  w.add_object(box_object(0.04, 0.08, 0.05), 0.05, 0.05, 0.0);
  move_to(w, w.ee_target().translation(), 0.0, true, 3);
  EXPECT_TRUE(w.gripper_close_commanded());
  EXPECT_LT(w.gripper_opening_m(), 0.002);
  EXPECT_FALSE(w.object_grasped(0));
}

TEST(Physics, ActionIsClampedPerStep) {
  PhysicsWorld w;
  w.reset();
  const Eigen::Isometry3d before = w.ee_target();
  Action a;
  a.values = {1.0, 0.0, 0.0, 0.0, 0.0, 3.0, 1.0};
  w.apply_action(a);
  const Eigen::Isometry3d after = w.ee_target();
  EXPECT_NEAR((after.translation() - before.translation()).norm(), kMaxTranslationPerStepM, 1e-9);
  EXPECT_NEAR(Eigen::AngleAxisd(after.linear() * before.linear().transpose()).angle(), kMaxRotationPerStepRad, 1e-9);
  // Non-finite actions are ignored rather than propagated.
  a.values = {NAN, 0.0, 0.0, 0.0, INFINITY, 0.0, 1.0};
  w.apply_action(a);
  EXPECT_TRUE(w.ee_target().matrix().allFinite());
  EXPECT_NEAR((w.ee_target().translation() - after.translation()).norm(), 0.0, 1e-12);
}

TEST(Physics, ArmReachesTheTargetWithinAControlStep) {
  PhysicsWorld w;
  w.reset();
  Action a;
  a.values = {0.04, 0.02, -0.03, 0.0, 0.0, 0.3, 1.0};
  for (int s = 0; s < 3; ++s) {
    w.apply_action(a);
    w.step_control();
    EXPECT_LT((w.ee_pose().translation() - w.ee_target().translation()).norm(), 5e-4);
    EXPECT_LT(Eigen::AngleAxisd(w.ee_pose().linear() * w.ee_target().linear().transpose()).angle(), 2e-3);
  }
}

TEST(Physics, TargetIsKeptInTheWorkspace) {
  PhysicsWorld w;
  w.reset();
  Action a;
  a.values = {0.05, 0.0, -0.05, 0.0, 0.0, 0.0, 1.0};
  for (int s = 0; s < 20; ++s) {
    w.apply_action(a);
    w.step_control();
  }
  // Pushed far forward and down: the target stops where the arm still reaches it, above the table.
  EXPECT_GT(w.ee_target().translation().z(), 0.015);
  EXPECT_LT((w.ee_pose().translation() - w.ee_target().translation()).norm(), 1e-3);
  a.values = {0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 1.0};  // keep tilting
  for (int s = 0; s < 10; ++s) w.apply_action(a);
  const double tilt = std::acos(-w.ee_target().linear()(2, 2));
  EXPECT_LE(tilt, 1.2 + 1e-6);
}

TEST(Physics, ResetAppliesRobotPoseOffsets) {
  PhysicsWorld w;
  std::array<double, kJointCount> offsets = {0.15, -0.08, 0.08, -0.15, 0.15, 0.6};
  w.reset(offsets);
  const auto q = w.joint_positions_rad();
  const auto home = PhysicsWorld::home_joint_positions_rad();
  for (int i = 0; i < kJointCount; ++i) EXPECT_NEAR(q[i], home[i] + offsets[i], 1e-12);
  EXPECT_TRUE(w.ee_target().isApprox(w.ee_pose()));
  EXPECT_FALSE(w.ee_pose().isApprox(PhysicsWorld::home_ee_pose(), 1e-3));
  w.reset();
  EXPECT_TRUE(w.ee_pose().isApprox(PhysicsWorld::home_ee_pose()));
}

// Everything an episode's outcome depends on, as bytes.
std::vector<double> state_of(const PhysicsWorld& w) {
  std::vector<double> s;
  for (double q : w.joint_positions_rad()) s.push_back(q);
  s.push_back(w.gripper_opening_m());
  for (int o = 0; o < w.object_count(); ++o) {
    const Eigen::Isometry3d p = w.object_pose(o);
    s.insert(s.end(), p.matrix().data(), p.matrix().data() + 16);
    const Eigen::Vector3d v = w.object_linear_velocity(o);
    s.insert(s.end(), v.data(), v.data() + 3);
  }
  return s;
}

std::vector<double> run_scripted_episode(PhysicsWorld& w) {
  w.reset({0.08, 0.0, -0.08, 0.0, 0.0, 0.3});
  w.add_receptacle(plate(), -0.06, 0.06, 0.0);
  w.add_object(box_object(0.04, 0.08, 0.05), 0.05, -0.04, M_PI / 4);
  w.add_object(round_object(CollisionShape::Kind::Sphere, 0.025, 0.0, 'z'), 0.05, 0.06, 0.0);
  w.settle(50);
  const double yaw = yaw_for_jaw_along(M_PI / 4);
  grasp_and_lift(w, 0.05, -0.04, 0.025, yaw);
  move_to(w, {-0.06, 0.06, 0.1}, yaw, true, 5);
  move_to(w, {-0.06, 0.06, 0.1}, yaw, false, 2);
  return state_of(w);
}

TEST(Physics, ResetIsDeterministic) {
  PhysicsWorld w;
  const std::vector<double> first = run_scripted_episode(w);
  const std::vector<double> second = run_scripted_episode(w);
  ASSERT_EQ(first.size(), second.size());
  EXPECT_EQ(std::memcmp(first.data(), second.data(), first.size() * sizeof(double)), 0);
  PhysicsWorld other;
  const std::vector<double> third = run_scripted_episode(other);
  EXPECT_EQ(std::memcmp(first.data(), third.data(), first.size() * sizeof(double)), 0);
}

TEST(Physics, ReleasedObjectOnPlateCountsAsPlaced) {
  PhysicsWorld w;
  w.reset();
  const int rec = w.add_receptacle(plate(), -0.05, 0.05, 0.0);
  w.add_object(box_object(0.04, 0.08, 0.05), 0.06, -0.05, 0.0);
  w.settle(50);
  EXPECT_FALSE(w.object_placed_on(0, rec));
  EXPECT_FALSE(w.object_touches_receptacle(0, rec));
  grasp_and_lift(w, 0.06, -0.05, 0.025, kJawAlongX);
  move_to(w, {-0.05, 0.05, 0.1}, kJawAlongX, true, 5);
  move_to(w, {-0.05, 0.05, 0.02 + 0.025 + 0.006}, kJawAlongX, true, 3);
  EXPECT_TRUE(w.object_grasped(0));
  EXPECT_FALSE(w.object_placed_on(0, rec));  // still held
  move_to(w, w.ee_target().translation(), kJawAlongX, false, 2);
  move_to(w, w.ee_target().translation() + Eigen::Vector3d(0, 0, 0.06), kJawAlongX, false, 2);
  EXPECT_TRUE(w.object_touches_receptacle(0, rec));
  EXPECT_NEAR(w.receptacle_top_z_m(rec), 0.02, 1e-12);
  EXPECT_NEAR(w.object_pose(0).translation().z(), 0.02 + 0.025, 2e-3);
  EXPECT_TRUE(w.object_placed_on(0, rec));
}

TEST(Physics, TeleportPlacesObjectAtRest) {
  PhysicsWorld w;
  w.reset();
  w.add_object(round_object(CollisionShape::Kind::Cylinder, 0.02, 0.1, 'x'), 0.0, 0.0, 0.0);
  w.settle(20);
  w.teleport_object(0, 0.09, -0.1, M_PI / 2);
  const Eigen::Isometry3d p = w.object_pose(0);
  EXPECT_NEAR(p.translation().x(), 0.09, 1e-12);
  EXPECT_NEAR(p.translation().z(), 0.02, 1e-12);
  EXPECT_NEAR(std::atan2(p.linear()(1, 0), p.linear()(0, 0)), M_PI / 2, 1e-12);
  w.settle(200);
  EXPECT_LT(w.object_linear_velocity(0).norm(), 1e-3);
  EXPECT_NEAR(w.object_pose(0).translation().x(), 0.09, 1e-3);
}

TEST(Physics, RobotVisualsCoverArmPalmAndFingers) {
  PhysicsWorld w;
  w.reset();
  const auto visuals = w.robot_visuals();
  ASSERT_GE(visuals.size(), 8u);
  // The last two are the fingers, lighter than the links, either side of the grasp centre.
  const auto& a = visuals[visuals.size() - 2];
  const auto& b = visuals[visuals.size() - 1];
  EXPECT_GT(a.color_rgb.x(), visuals[0].color_rgb.x());
  const Eigen::Vector3d mid = 0.5 * (a.world_from_link.translation() + b.world_from_link.translation());
  const Eigen::Vector3d grasp = w.ee_pose().translation();
  EXPECT_NEAR((mid - grasp).head<2>().norm(), 0.0, 1e-3);
  EXPECT_NEAR((a.world_from_link.translation() - b.world_from_link.translation()).norm(),
              w.gripper_opening_m() + 0.01, 1e-3);
}

TEST(Physics, ProprioIsEePoseAndOpening) {
  PhysicsWorld w;
  w.reset();
  const Proprio p = w.proprio();
  const Eigen::Isometry3d ee = w.ee_pose();
  EXPECT_NEAR(p[0], ee.translation().x(), 1e-6);
  EXPECT_NEAR(p[2], ee.translation().z(), 1e-6);
  const Eigen::Quaternionf q(p[3], p[4], p[5], p[6]);
  EXPECT_NEAR(q.norm(), 1.0f, 1e-5f);
  EXPECT_GE(p[4], 0.0f);  // top-down: qx >= 0 by the sign convention
  EXPECT_NEAR(p[7], w.params().max_opening_m, 1e-4);
}

// The substep rate is a benchmark figure (`ttvla bench sim`: physics_substeps_per_s), not a test.

}  // namespace
}  // namespace ttvla::sim
