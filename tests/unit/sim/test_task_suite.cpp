// The task suite: loading, validation errors, determinism of sampling, and that each unseen task
// changes what it claims (sets, layouts, phrasings, robot pose, reposition plan).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <set>

#include "ttvla/sim/catalog.h"
#include "ttvla/sim/task_suite.h"
#include "../../support/scratch.h"

using namespace ttvla::sim;

namespace {

const Catalog& shipped_catalog() {
  static const Catalog catalog = load_catalog(std::string(TTVLA_SOURCE_DIR) + "/assets/catalog.yaml");
  return catalog;
}
const TaskSuite& shipped_suite() {
  static const TaskSuite suite = TaskSuite::load(std::string(TTVLA_SOURCE_DIR) + "/sim/tasks.yaml");
  return suite;
}

template <typename Spec>
std::set<std::string> ids_in(const std::vector<const Spec*>& specs) {
  std::set<std::string> out;
  for (const auto* s : specs) out.insert(s->id);
  return out;
}

std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = ttvla::test::scratch_path(name);
  std::ofstream(path) << text;
  return path;
}

constexpr int kSeeds = 60;

}  // namespace

TEST(TaskSuite, LoadsTrainingFifteenUnseenTasksAndTheControl) {
  const auto& suite = shipped_suite();
  EXPECT_EQ(suite.tasks().size(), 17u);
  EXPECT_EQ(suite.resolve_suite("control"), std::vector<std::string>{"calib_shift"});
  EXPECT_EQ(suite.task("calib_shift").action_rotation_deg, 55.0);
  EXPECT_EQ(suite.resolve_suite("unseen").size(), 15u);
  EXPECT_EQ(suite.resolve_suite("execution").size(), 3u);
  EXPECT_EQ(suite.resolve_suite("vision").size(), 5u);
  EXPECT_EQ(suite.resolve_suite("semantics").size(), 7u);
  EXPECT_EQ(suite.resolve_suite("obj_rep"), std::vector<std::string>{"obj_rep"});
  EXPECT_EQ(suite.unseen_templates().size(), 16u);
}

TEST(TaskSuite, UnknownTaskAndSuiteNameTheInput) {
  try {
    shipped_suite().task("obj_poss");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("'obj_poss'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("obj_pos"), std::string::npos) << e.what();
  }
  EXPECT_THROW(shipped_suite().resolve_suite("visoin"), std::runtime_error);
}

TEST(TaskSuite, FileErrorsNameFileTaskAndKey) {
  const std::string base = "format: ttvla-tasks/1\ninstructions: {training: ['put $O on $R'], unseen: ['set $O on $R']}\n";
  const std::string typo = write_temp("typo.yaml", base + "tasks:\n  - {id: a, group: training, overlay_alhpa: 0.3}\n");
  try {
    TaskSuite::load(typo);
    FAIL();
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(typo), std::string::npos) << what;
    EXPECT_NE(what.find("overlay_alhpa"), std::string::npos) << what;
  }
  const std::string bad_value = write_temp("bad.yaml", base + "tasks:\n  - {id: a, grid_points: many}\n");
  EXPECT_THROW(TaskSuite::load(bad_value), std::runtime_error);
  const std::string malformed = write_temp("malformed.yaml", base + "tasks: [ {id: a\n");
  try {
    TaskSuite::load(malformed);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("line"), std::string::npos) << e.what();
  }
  EXPECT_THROW(TaskSuite::load("/nonexistent/tasks.yaml"), std::runtime_error);
}

TEST(TaskSuite, SamplingIsDeterministicInSeed) {
  const auto& suite = shipped_suite();
  for (const auto& task : suite.tasks()) {
    const EpisodeSetup a = suite.sample(task, shipped_catalog(), 1234);
    const EpisodeSetup b = suite.sample(task, shipped_catalog(), 1234);
    ASSERT_EQ(a.objects.size(), b.objects.size());
    for (size_t i = 0; i < a.objects.size(); ++i) {
      EXPECT_EQ(a.objects[i].id, b.objects[i].id);
      EXPECT_EQ(a.objects[i].x_m, b.objects[i].x_m);
      EXPECT_EQ(a.objects[i].yaw_rad, b.objects[i].yaw_rad);
    }
    EXPECT_EQ(a.instruction, b.instruction);
    EXPECT_EQ(a.table_id, b.table_id);
    EXPECT_EQ(a.joint_offsets_rad, b.joint_offsets_rad);
  }
  // Different seeds give different episodes.
  const auto& training = suite.task("training");
  std::set<std::string> layouts;
  for (int s = 0; s < 20; ++s) {
    const auto e = suite.sample(training, shipped_catalog(), s);
    layouts.insert(e.objects[0].id + std::to_string(e.objects[0].x_m) + std::to_string(e.receptacles[0].x_m));
  }
  EXPECT_GT(layouts.size(), 15u);
}

TEST(TaskSuite, UnseenAssetSetsAreDisjointFromTraining) {
  const auto& c = shipped_catalog();
  const auto train_objects = ids_in(c.objects_in(AssetSet::Training));
  const auto unseen_objects = ids_in(c.objects_in(AssetSet::Unseen));
  EXPECT_EQ(train_objects.size(), 16u);
  EXPECT_EQ(unseen_objects.size(), 9u);
  for (const auto& id : unseen_objects) EXPECT_EQ(train_objects.count(id), 0u) << id;
  const auto train_recs = ids_in(c.receptacles_in(AssetSet::Training));
  const auto unseen_recs = ids_in(c.receptacles_in(AssetSet::Unseen));
  EXPECT_EQ(unseen_recs.size(), 16u);
  for (const auto& id : unseen_recs) EXPECT_EQ(train_recs.count(id), 0u) << id;
  const auto train_tables = ids_in(c.tables_in(AssetSet::Training));
  const auto unseen_tables = ids_in(c.tables_in(AssetSet::Unseen));
  EXPECT_EQ(train_tables.size(), 16u);
  EXPECT_EQ(unseen_tables.size(), 5u);
  for (const auto& id : unseen_tables) EXPECT_EQ(train_tables.count(id), 0u) << id;
  const auto& suite = shipped_suite();
  for (const auto& t : suite.unseen_templates())
    for (const auto& u : suite.training_templates()) EXPECT_NE(t, u);
}

TEST(TaskSuite, TrainingSettingUsesTrainingSetsAndTemplate) {
  const auto& suite = shipped_suite();
  const auto& c = shipped_catalog();
  const auto train_objects = ids_in(c.objects_in(AssetSet::Training));
  for (int s = 0; s < kSeeds; ++s) {
    const auto e = suite.sample(suite.task("training"), c, s);
    ASSERT_EQ(e.objects.size(), 1u);
    ASSERT_EQ(e.receptacles.size(), 1u);
    EXPECT_EQ(train_objects.count(e.objects[0].id), 1u);
    EXPECT_EQ(c.receptacle(e.receptacles[0].id).set, AssetSet::Training);
    EXPECT_EQ(c.table(e.table_id).set, AssetSet::Training);
    EXPECT_EQ(e.instruction, "put " + c.object(e.objects[0].id).display_name + " on " +
                                 c.receptacle(e.receptacles[0].id).display_name);
    for (double x : {e.objects[0].x_m, e.objects[0].y_m, e.receptacles[0].x_m}) EXPECT_LE(std::abs(x), 0.075 + 1e-9);
    EXPECT_EQ(e.overlay, OverlayMode::None);
    EXPECT_EQ(e.reposition_step, -1);
    for (double q : e.joint_offsets_rad) EXPECT_EQ(q, 0.0);
    // The object starts off the receptacle (no free successes).
    const double d = std::hypot(e.objects[0].x_m - e.receptacles[0].x_m, e.objects[0].y_m - e.receptacles[0].y_m);
    const auto h = c.receptacle(e.receptacles[0].id).shape.half_extents_m();
    EXPECT_GT(d, std::max(h.x(), h.y()) + 0.01);
  }
}

TEST(TaskSuite, ObjPosPlacesOnTheBorderRingWithUnseenYaws) {
  const auto& suite = shipped_suite();
  for (int s = 0; s < kSeeds; ++s) {
    const auto e = suite.sample(suite.task("obj_pos"), shipped_catalog(), s);
    for (const auto& a : {e.objects[0], e.receptacles[0]})
      EXPECT_NEAR(std::max(std::abs(a.x_m), std::abs(a.y_m)), 0.105, 1e-9);
    const double yaw_deg = e.objects[0].yaw_rad * 180.0 / M_PI;
    for (double seen : {0.0, 45.0, 90.0, 135.0}) EXPECT_GT(std::abs(yaw_deg - seen), 1.0);
  }
}

TEST(TaskSuite, RobotPoseOffsetsTheInitialJoints) {
  const auto& suite = shipped_suite();
  int perturbed = 0;
  std::set<double> wrist;
  for (int s = 0; s < kSeeds; ++s) {
    const auto e = suite.sample(suite.task("robot_pose"), shipped_catalog(), s);
    double norm = 0;
    for (double q : e.joint_offsets_rad) norm += q * q;
    perturbed += norm > 0;
    for (int j = 0; j < 5; ++j) EXPECT_LE(std::abs(e.joint_offsets_rad[j]), 0.15 + 1e-12);
    wrist.insert(e.joint_offsets_rad[5]);
  }
  EXPECT_GT(perturbed, kSeeds * 9 / 10);
  EXPECT_EQ(wrist.size(), 5u);
}

TEST(TaskSuite, ObjRepPlansAFarTeleportAtStepFive) {
  const auto& suite = shipped_suite();
  const auto& c = shipped_catalog();
  for (int s = 0; s < kSeeds; ++s) {
    const auto e = suite.sample(suite.task("obj_rep"), c, s);
    EXPECT_EQ(e.reposition_step, 5);
    EXPECT_GE(std::hypot(e.reposition_to.x_m - e.objects[0].x_m, e.reposition_to.y_m - e.objects[0].y_m), 0.15);
    const auto h = c.receptacle(e.receptacles[0].id).shape.half_extents_m();
    EXPECT_GE(std::hypot(e.reposition_to.x_m - e.receptacles[0].x_m, e.reposition_to.y_m - e.receptacles[0].y_m),
              std::max(h.x(), h.y()) + 0.07);
  }
}

TEST(TaskSuite, VisionTasksChangeTableOrOverlay) {
  const auto& suite = shipped_suite();
  const auto& c = shipped_catalog();
  for (int s = 0; s < kSeeds; ++s) EXPECT_EQ(c.table(suite.sample(suite.task("table"), c, s).table_id).set, AssetSet::Unseen);
  const std::pair<const char*, double> overlays[] = {{"texture_w", 0.3}, {"texture_s", 0.5}, {"noise_w", 0.3}, {"noise_s", 0.5}};
  for (const auto& [id, alpha] : overlays) {
    const auto e = suite.sample(suite.task(id), c, 7);
    EXPECT_EQ(e.overlay, std::string(id).rfind("noise", 0) == 0 ? OverlayMode::Noise : OverlayMode::Texture);
    EXPECT_DOUBLE_EQ(e.overlay_alpha, alpha);
    EXPECT_FALSE(e.overlay_texture_id.empty());
  }
}

TEST(TaskSuite, SemanticTasksChangeWhatIsNamedAndPresent) {
  const auto& suite = shipped_suite();
  const auto& c = shipped_catalog();
  std::set<std::string> phrasings;
  for (int s = 0; s < kSeeds; ++s) {
    const auto object = suite.sample(suite.task("object"), c, s);
    EXPECT_EQ(c.object(object.objects[0].id).set, AssetSet::Unseen);
    const auto recep = suite.sample(suite.task("recep"), c, s);
    EXPECT_EQ(c.receptacle(recep.receptacles[0].id).set, AssetSet::Unseen);
    const auto instruct = suite.sample(suite.task("instruct"), c, s);
    EXPECT_NE(instruct.instruction, "put " + c.object(instruct.objects[0].id).display_name + " on " +
                                        c.receptacle(instruct.receptacles[0].id).display_name);
    phrasings.insert(instruct.instruction.substr(0, 6));
    for (const char* id : {"mobj_ind", "mobj_ood"}) {
      const auto m = suite.sample(suite.task(id), c, s);
      ASSERT_EQ(m.objects.size(), 2u);
      EXPECT_NE(m.objects[0].id, m.objects[1].id);
      const AssetSet want = std::string(id) == "mobj_ind" ? AssetSet::Training : AssetSet::Unseen;
      for (const auto& o : m.objects) EXPECT_EQ(c.object(o.id).set, want);
      EXPECT_NE(m.instruction.find(c.object(m.objects[0].id).display_name), std::string::npos);
      EXPECT_GE(std::hypot(m.objects[0].x_m - m.objects[1].x_m, m.objects[0].y_m - m.objects[1].y_m), 0.07);
    }
    const auto dist = suite.sample(suite.task("dist_recep"), c, s);
    ASSERT_EQ(dist.receptacles.size(), 2u);
    EXPECT_EQ(c.receptacle(dist.receptacles[0].id).set, AssetSet::Training);
    EXPECT_EQ(c.receptacle(dist.receptacles[1].id).set, AssetSet::Unseen);
    const auto multi = suite.sample(suite.task("multi_recep"), c, s);
    ASSERT_EQ(multi.receptacles.size(), 2u);
    EXPECT_NE(multi.receptacles[0].id, multi.receptacles[1].id);
    for (const auto& r : multi.receptacles) EXPECT_EQ(c.receptacle(r.id).set, AssetSet::Unseen);
    EXPECT_NE(multi.instruction.find(c.receptacle(multi.receptacles[0].id).display_name), std::string::npos);
  }
  EXPECT_GT(phrasings.size(), 8u);
}
