// Unit tests of the scripted expert on the physics cell: pick-and-place per shape, recovery from a
// teleported or dropped object and from Robot Pose offsets, grasp-yaw choice and action limits,
// and labelling another policy's states (DAgger).
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "ttvla/sim/expert.h"
#include "ttvla/sim/physics.h"

namespace ttvla::sim {
namespace {

ObjectSpec make_object(CollisionShape::Kind kind, double a, double b, double c, char axis = 'x', double mass = 0.15) {
  ObjectSpec o;
  o.id = "object";
  o.mass_kg = mass;
  o.friction = 1.2;
  o.shape.kind = kind;
  if (kind == CollisionShape::Kind::Box) {
    o.shape.box_size_m = Eigen::Vector3d(a, b, c);
  } else {
    o.shape.radius_m = a;
    o.shape.length_m = b;
    o.shape.axis = axis;
  }
  return o;
}

ReceptacleSpec make_plate() {
  ReceptacleSpec r;
  r.id = "plate";
  r.shape.kind = CollisionShape::Kind::Cylinder;
  r.shape.radius_m = 0.085;
  r.shape.length_m = 0.02;
  r.shape.axis = 'z';
  return r;
}


struct Result {
  bool placed = false;
  int steps_to_done = -1;
  double max_translation_m = 0.0;
  double max_rotation_rad = 0.0;
};

// Runs the expert; `on_step(step)` may perturb the world before the expert looks.
template <typename F>
Result run(PhysicsWorld& w, ScriptedExpert& expert, int horizon, F on_step) {
  Result r;
  for (int step = 0; step < horizon; ++step) {
    on_step(step);
    const Action a = expert.act(observe_world(w));
    r.max_translation_m = std::max(r.max_translation_m, a.translation_m().norm());
    r.max_rotation_rad = std::max(r.max_rotation_rad, a.rotation_axis_angle_rad().norm());
    w.apply_action(a);
    w.step_control();
    if (r.steps_to_done < 0 && expert.phase() == "done" && w.object_placed_on(0, 0)) r.steps_to_done = step + 1;
  }
  r.placed = w.object_placed_on(0, 0);
  return r;
}

Result run(PhysicsWorld& w, ScriptedExpert& expert, int horizon) {
  return run(w, expert, horizon, [](int) {});
}

void set_up(PhysicsWorld& w, const ObjectSpec& object, double ox, double oy, double yaw,
            const std::array<double, kJointCount>& offsets = {}) {
  w.reset(offsets);
  w.add_receptacle(make_plate(), -0.06, 0.06, 0.0);
  w.add_object(object, ox, oy, yaw);
  w.settle(50);
}

TEST(Expert, PicksAndPlacesBox) {
  PhysicsWorld w;
  ScriptedExpert expert;
  set_up(w, make_object(CollisionShape::Kind::Box, 0.04, 0.1, 0.05), 0.075, -0.045, M_PI / 4);
  const Result r = run(w, expert, 60);
  EXPECT_TRUE(r.placed);
  EXPECT_EQ(expert.phase(), "done");
  EXPECT_GT(r.steps_to_done, 0);
  EXPECT_LT(r.steps_to_done, 40);
}

TEST(Expert, PicksAndPlacesEachShape) {
  struct Case {
    const char* name;
    ObjectSpec spec;
  };
  const Case cases[] = {
      {"cylinder lying", make_object(CollisionShape::Kind::Cylinder, 0.02, 0.12, 0.0, 'x', 0.3)},
      {"cylinder standing", make_object(CollisionShape::Kind::Cylinder, 0.0275, 0.1, 0.0, 'z', 0.3)},
      {"sphere", make_object(CollisionShape::Kind::Sphere, 0.027, 0.0, 0.0, 'z', 0.05)},
      {"capsule lying", make_object(CollisionShape::Kind::Capsule, 0.017, 0.08, 0.0, 'x', 0.1)},
      {"box tall", make_object(CollisionShape::Kind::Box, 0.05, 0.05, 0.08, 'x', 0.3)},
  };
  PhysicsWorld w;
  for (const Case& c : cases) {
    ScriptedExpert expert;
    set_up(w, c.spec, 0.075, -0.075, 3 * M_PI / 4);
    const Result r = run(w, expert, 60);
    EXPECT_TRUE(r.placed) << c.name;
    EXPECT_GT(r.steps_to_done, 0) << c.name;
  }
}

TEST(Expert, RecoversFromTeleport) {
  PhysicsWorld w;
  ScriptedExpert expert;
  set_up(w, make_object(CollisionShape::Kind::Cylinder, 0.02, 0.1, 0.0, 'x'), 0.075, -0.075, 0.0);
  const Result r = run(w, expert, 80, [&](int step) {
    if (step == 5) w.teleport_object(0, -0.09, -0.1, M_PI / 2);
  });
  EXPECT_TRUE(r.placed);
  EXPECT_GT(r.steps_to_done, 5);
  EXPECT_LT(r.steps_to_done, 60);
}

TEST(Expert, ReplansWhenTheObjectLeavesTheGrasp) {
  // The object is taken out of the closed jaw while being carried: the expert notices the lost
  // grasp, opens, goes back and finishes the task.
  PhysicsWorld w;
  ScriptedExpert expert;
  set_up(w, make_object(CollisionShape::Kind::Box, 0.04, 0.08, 0.04), 0.075, -0.06, 0.0);
  bool moved = false;
  const Result r = run(w, expert, 100, [&](int) {
    if (!moved && expert.phase() == "carry") {
      w.teleport_object(0, 0.09, 0.0, M_PI / 4);
      moved = true;
    }
  });
  EXPECT_TRUE(moved);
  EXPECT_TRUE(r.placed);
}

// DAgger labelling: another policy grasped the object while the expert was still approaching.
// Replanning from the state, the expert's label is to keep the jaw closed and carry on (and it
// then finishes the task); its plain phase machine would open the jaw and approach again.
TEST(Expert, ReplanningFromStateLiftsAnObjectAnotherPolicyGrasped) {
  for (const bool replan : {false, true}) {
    PhysicsWorld w;
    ScriptedExpert expert;
    set_up(w, make_object(CollisionShape::Kind::Box, 0.04, 0.08, 0.04), 0.075, -0.06, 0.0);
    for (int step = 0; step < 60 && expert.phase() != "lift"; ++step) {
      w.apply_action(expert.act(observe_world(w)));
      w.step_control();
    }
    ASSERT_EQ(expert.phase(), "lift");
    ASSERT_TRUE(w.object_grasped(0));
    ExpertParams params;
    params.replan_from_state = replan;
    ScriptedExpert labeller(params);  // starts in "approach", as if it had not seen the grasp
    const Action a = labeller.act(observe_world(w));
    if (replan)
      EXPECT_TRUE(labeller.phase() == "lift" || labeller.phase() == "carry") << labeller.phase();
    else
      EXPECT_EQ(labeller.phase(), "approach");
    EXPECT_EQ(a.values[6], replan ? -1.0 : 1.0) << "gripper: -1 closed, +1 open; replan " << replan;
    if (!replan) continue;
    w.apply_action(a);
    w.step_control();
    EXPECT_TRUE(run(w, labeller, 80).placed);
  }
}

// Labelling another policy: a gripper 1 cm off above a small ball is within what the open jaw
// tolerates. The expert itself aligns to 4 mm before it descends; labelling, it says descend.
TEST(Expert, LabellingDescendsOnceTheJawsSlackCoversTheError) {
  for (const bool within_slack : {false, true}) {
    PhysicsWorld w;
    set_up(w, make_object(CollisionShape::Kind::Sphere, 0.015, 0.0, 0.0, 'z', 0.05), 0.05, -0.05, 0.0);
    const Eigen::Vector3d goal = w.object_pose(0).translation() + Eigen::Vector3d(0.01, 0.0, 0.08);
    for (int step = 0; step < 20; ++step) {
      Eigen::Vector3d d = goal - w.ee_target().translation();
      if (d.norm() > 0.04) d *= 0.04 / d.norm();
      Action a;
      a.values = {d.x(), d.y(), d.z(), 0.0, 0.0, 0.0, 1.0};
      w.apply_action(a);
      w.step_control();
    }
    ASSERT_LT((w.ee_target().translation() - goal).norm(), 0.001);
    ExpertParams params;
    params.descend_within_jaw_slack = within_slack;
    ScriptedExpert labeller(params);
    const Action a = labeller.act(observe_world(w));
    EXPECT_EQ(labeller.phase(), within_slack ? "descend" : "approach");
    EXPECT_LT(a.values[2], within_slack ? -0.01 : 0.001) << "descending moves down; aligning stays level";
  }
}

TEST(Expert, HandlesRobotPoseOffsets) {
  PhysicsWorld w;
  for (const double wrist : {-0.6, 0.6}) {
    ScriptedExpert expert;
    set_up(w, make_object(CollisionShape::Kind::Box, 0.035, 0.09, 0.04), 0.045, -0.075, M_PI / 2,
           {0.15, -0.15, 0.15, -0.15, 0.15, wrist});
    const Result r = run(w, expert, 60);
    EXPECT_TRUE(r.placed) << wrist;
  }
}

TEST(Expert, ActionsObeyPerStepLimits) {
  PhysicsWorld w;
  ExpertParams params;
  ScriptedExpert expert(params);
  set_up(w, make_object(CollisionShape::Kind::Box, 0.04, 0.1, 0.05), 0.075, -0.075, M_PI / 4,
         {0.0, 0.0, 0.0, 0.0, 0.0, 0.6});
  const Result r = run(w, expert, 40);
  EXPECT_LE(r.max_translation_m, params.max_step_m + 1e-12);
  EXPECT_LE(r.max_rotation_rad, params.max_rotation_step_rad + 1e-12);
  EXPECT_LE(params.max_step_m, kMaxTranslationPerStepM);
  EXPECT_LE(params.max_rotation_step_rad, kMaxRotationPerStepRad);
  EXPECT_TRUE(r.placed);
}

TEST(Expert, AGentlerApproachGainStillPlacesAndAlignsOverMoreSteps) {
  // Counts the approach steps that end within 3 cm of the grasp point but not yet aligned: the
  // frames of fine alignment a demonstration holds.
  const auto fine_alignment_steps = [](double gain, bool& placed) {
    PhysicsWorld w;
    ExpertParams params;
    params.approach_gain = gain;
    ScriptedExpert expert(params);
    set_up(w, make_object(CollisionShape::Kind::Box, 0.04, 0.1, 0.05), 0.075, -0.045, M_PI / 4);
    int steps = 0;
    placed = run(w, expert, 80, [&](int) {
               if (expert.phase() != "approach") return;
               const ExpertInput in = observe_world(w);
               const double xy_error =
                   (in.ee_target.translation().head<2>() - in.object_pose.translation().head<2>()).norm();
               steps += xy_error < 0.03 && xy_error > 0.004;
             }).placed;
    return steps;
  };
  bool placed_at_once = false, placed_gently = false;
  const int at_once = fine_alignment_steps(1.0, placed_at_once);
  const int gently = fine_alignment_steps(0.5, placed_gently);
  EXPECT_TRUE(placed_at_once);
  EXPECT_TRUE(placed_gently);
  EXPECT_GE(gently, at_once + 2) << "gain 0.5 takes more, smaller steps near the object";
}

TEST(Expert, GraspsAcrossTheNarrowSide) {
  PhysicsWorld w;
  ScriptedExpert expert;
  const double yaw = M_PI / 4;
  set_up(w, make_object(CollisionShape::Kind::Box, 0.035, 0.11, 0.05), 0.06, -0.06, yaw);
  for (int step = 0; step < 40 && expert.phase() != "lift"; ++step) {
    w.apply_action(expert.act(observe_world(w)));
    w.step_control();
  }
  ASSERT_EQ(expert.phase(), "lift");
  // The jaw (ee y) lies along the box's local x (its 3.5 cm side), either direction.
  const Eigen::Vector3d jaw = w.ee_pose().linear().col(1);
  const Eigen::Vector3d narrow = w.object_pose(0).linear().col(0);
  EXPECT_GT(std::abs(jaw.dot(narrow)), 0.99);
  EXPECT_NEAR(w.gripper_opening_m(), 0.035, 0.003);
}

TEST(Expert, DoesNotTurnForRoundObjects) {
  // A standing cylinder can be grasped at any yaw: the expert keeps the wrist where it is.
  PhysicsWorld w;
  ScriptedExpert expert;
  set_up(w, make_object(CollisionShape::Kind::Cylinder, 0.025, 0.08, 0.0, 'z'), 0.06, -0.06, 0.0);
  double max_rotation = 0.0;
  for (int step = 0; step < 12; ++step) {
    const Action a = expert.act(observe_world(w));
    max_rotation = std::max(max_rotation, a.rotation_axis_angle_rad().norm());
    w.apply_action(a);
    w.step_control();
  }
  EXPECT_LT(max_rotation, 1e-6);
}

TEST(Expert, ResetStartsOverAtTheApproach) {
  ScriptedExpert expert;
  EXPECT_EQ(expert.phase(), "approach");
  PhysicsWorld w;
  set_up(w, make_object(CollisionShape::Kind::Box, 0.04, 0.1, 0.05), 0.075, -0.045, 0.0);
  for (int step = 0; step < 10; ++step) {
    w.apply_action(expert.act(observe_world(w)));
    w.step_control();
  }
  EXPECT_NE(expert.phase(), "approach");
  expert.reset();
  EXPECT_EQ(expert.phase(), "approach");
}

}  // namespace
}  // namespace ttvla::sim
