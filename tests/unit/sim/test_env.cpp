// The cell environment end to end (physics + renderer + task suite, in process): determinism,
// the task perturbations measured on state and pixels, bad input, and the expert solving it.
#include <gtest/gtest.h>

#include <cmath>

#include "ttvla/sim/env.h"

using namespace ttvla::sim;

namespace {

const Catalog& catalog() {
  static const Catalog c = load_catalog(std::string(TTVLA_SOURCE_DIR) + "/assets/catalog.yaml");
  return c;
}
const TaskSuite& suite() {
  static const TaskSuite s = TaskSuite::load(std::string(TTVLA_SOURCE_DIR) + "/sim/tasks.yaml");
  return s;
}
// One rendering environment for the whole file: the GL context and uploads are made once.
Env& env() {
  static Env e(catalog(), suite());
  return e;
}

uint64_t fnv1a(const std::vector<uint8_t>& bytes) {
  uint64_t h = 1469598103934665603ULL;
  for (uint8_t b : bytes) h = (h ^ b) * 1099511628211ULL;
  return h;
}

Action wiggle(int step) {
  Action a;
  a.values = {0.01 * std::sin(step), 0.01 * std::cos(step), -0.005, 0.0, 0.0, 0.05, step > 3 ? -1.0 : 1.0};
  return a;
}

// Least-squares blend factor of out = (1 - a) * base + a * tex over the pixels selected.
template <typename Select>
double measured_alpha(const Env& e, Select select, size_t* count) {
  const auto& out = e.rgb();
  const auto& base = e.rendered_rgb();
  const uint8_t* tex = e.overlay_rgb();
  double num = 0, den = 0;
  *count = 0;
  for (size_t p = 0; p < e.segmentation().size(); ++p) {
    if (!select(e.segmentation()[p])) continue;
    ++*count;
    for (int c = 0; c < 3; ++c) {
      const double d = double(tex[3 * p + c]) - base[3 * p + c];
      num += (double(out[3 * p + c]) - base[3 * p + c]) * d;
      den += d * d;
    }
  }
  return num / den;
}

bool is_scene_part(uint8_t s) {
  return s == kSegmentRobot || s == kSegmentTargetObject || s == kSegmentOtherObject ||
         s == kSegmentTargetReceptacle || s == kSegmentOtherReceptacle;
}

}  // namespace

TEST(Env, ResetAndStepAgainGiveEqualBytes) {
  Env& e = env();
  uint64_t hashes[2];
  for (uint64_t& h : hashes) {
    e.reset("training", 42);
    h = fnv1a(e.rgb());
    for (int t = 0; t < 6; ++t) {
      e.step(wiggle(t));
      h ^= fnv1a(e.rgb()) + 0x9e3779b97f4a7c15ULL * (t + 1);
    }
  }
  EXPECT_EQ(hashes[0], hashes[1]);
  e.reset("training", 43);
  EXPECT_NE(fnv1a(e.rgb()), hashes[0]);
}

TEST(Env, FrameShowsTheSceneParts) {
  Env& e = env();
  e.reset("dist_recep", 3);
  size_t counts[8] = {};
  for (uint8_t s : e.segmentation()) counts[s]++;
  EXPECT_GT(counts[kSegmentTable], 50000u);
  EXPECT_GT(counts[kSegmentRobot], 500u);
  EXPECT_GT(counts[kSegmentTargetObject], 100u);
  EXPECT_GT(counts[kSegmentTargetReceptacle], 1000u);
  EXPECT_GT(counts[kSegmentOtherReceptacle], 1000u);
}

TEST(Env, ObjRepTeleportsTheObjectAtStepFive) {
  Env& e = env();
  e.reset("obj_rep", 11);
  Action still;
  still.values[6] = 1.0;
  Eigen::Vector3d before = e.physics().object_pose(0).translation();
  for (int t = 1; t <= 5; ++t) {
    before = e.physics().object_pose(0).translation();
    e.step(still);
    const Eigen::Vector3d after = e.physics().object_pose(0).translation();
    const double moved = (after - before).head<2>().norm();
    if (t < 5) {
      EXPECT_LT(moved, 0.005) << "step " << t;
    } else {
      EXPECT_GE(moved, 0.15 - 0.005);
    }
  }
  EXPECT_NEAR(e.physics().object_pose(0).translation().x(), e.setup().reposition_to.x_m, 0.005);
}

TEST(Env, TextureOverlayBlendsAtTheTaskAlphaOverSceneParts) {
  Env& e = env();
  for (const auto& [task, alpha] : {std::pair{"texture_w", 0.3}, std::pair{"texture_s", 0.5}}) {
    e.reset(task, 5);
    size_t n = 0;
    EXPECT_NEAR(measured_alpha(e, is_scene_part, &n), alpha, 0.01) << task;
    EXPECT_GT(n, 2000u);
    // The table and background are untouched.
    for (size_t p = 0; p < e.segmentation().size(); ++p) {
      if (!is_scene_part(e.segmentation()[p])) {
        ASSERT_EQ(e.rgb()[3 * p], e.rendered_rgb()[3 * p]) << task << " pixel " << p;
      }
    }
  }
}

TEST(Env, NoiseOverlayBlendsTheWholeFrameAndChangesEachStep) {
  Env& e = env();
  for (const auto& [task, alpha] : {std::pair{"noise_w", 0.3}, std::pair{"noise_s", 0.5}}) {
    e.reset(task, 9);
    size_t n = 0;
    EXPECT_NEAR(measured_alpha(e, [](uint8_t) { return true; }, &n), alpha, 0.01) << task;
    EXPECT_EQ(n, e.segmentation().size());
    const std::vector<uint8_t> first(e.overlay_rgb(), e.overlay_rgb() + e.rgb().size());
    Action still;
    e.step(still);
    EXPECT_NE(std::vector<uint8_t>(e.overlay_rgb(), e.overlay_rgb() + e.rgb().size()), first)
        << "the crop is re-drawn every step";
  }
}

TEST(Env, RobotPoseMovesTheInitialEndEffector) {
  Env& e = env();
  e.reset("training", 21);
  const Eigen::Vector3d home = e.physics().ee_pose().translation();
  int moved = 0;
  for (int s = 0; s < 8; ++s) {
    e.reset("robot_pose", s);
    moved += (e.physics().ee_pose().translation() - home).norm() > 0.01;
  }
  EXPECT_GE(moved, 6);
}

TEST(Env, NonFiniteActionIsRejectedAndTheEpisodeGoesOn) {
  Env& e = env();
  e.reset("training", 1);
  Action bad;
  bad.values[2] = std::nan("");
  EXPECT_THROW(e.step(bad), std::invalid_argument);
  EXPECT_EQ(e.step_index(), 0);
  e.step(Action{});
  EXPECT_EQ(e.step_index(), 1);
}

TEST(Env, UnknownTaskNamesTheInput) {
  try {
    env().reset("no_such_task", 1);
    FAIL();
  } catch (const std::runtime_error& ex) {
    EXPECT_NE(std::string(ex.what()).find("no_such_task"), std::string::npos);
  }
}

// The same +x command moves the end effector along +x in training and along x turned by the
// task's angle in calib_shift (the physics tracks the commanded target within a few mm).
TEST(Env, CalibShiftTurnsTheCommandedTranslationAboutZ) {
  Env& e = env();
  const double angle_rad = suite().task("calib_shift").action_rotation_deg * M_PI / 180.0;
  ASSERT_GT(angle_rad, 0.5);
  Action push_x;
  push_x.values = {0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0};
  for (const std::string task : {"training", "calib_shift"}) {
    e.reset(task, 4);
    const Eigen::Vector3d start = e.physics().ee_pose().translation();
    for (int t = 0; t < 3; ++t) e.step(push_x);
    const Eigen::Vector2d moved = (e.physics().ee_pose().translation() - start).head<2>();
    const double heading = std::atan2(moved.y(), moved.x());
    EXPECT_GT(moved.norm(), 0.03) << task;
    EXPECT_NEAR(heading, task == "training" ? 0.0 : angle_rad, 0.12) << task << ": moved " << moved.transpose();
  }
}

TEST(Env, ExpertSolvesCalibShiftEpisodes) {
  Env& e = env();
  for (int seed = 0; seed < 3; ++seed) {
    e.reset("calib_shift", seed);
    ScriptedExpert expert;
    while (!e.done()) e.step(expert.act(e.expert_input()));
    const SuccessCheck check = e.check_success();
    EXPECT_TRUE(check.success) << "seed " << seed << ": " << check.reason;
  }
}

TEST(Env, ExpertSolvesTrainingEpisodes) {
  Env& e = env();
  int successes = 0;
  for (int seed = 0; seed < 3; ++seed) {
    e.reset("training", seed);
    ScriptedExpert expert;
    while (!e.done()) e.step(expert.act(e.expert_input()));
    const SuccessCheck check = e.check_success();
    successes += check.success;
    EXPECT_TRUE(check.success) << "seed " << seed << ": " << check.reason;
  }
  EXPECT_EQ(successes, 3);
}
