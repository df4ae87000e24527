// The asset catalog: the shipped catalog's contents and envelope, validation errors that name
// file, entry and key, lookups, shape extents and the TTVLA_ASSETS override.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>

#include "ttvla/sim/catalog.h"
#include "../../support/scratch.h"

using namespace ttvla::sim;
namespace fs = std::filesystem;

namespace {

const std::string kShipped = std::string(TTVLA_SOURCE_DIR) + "/assets/catalog.yaml";

// A scratch catalog folder with one valid mesh and texture file in it.
class ScratchCatalog {
 public:
  ScratchCatalog() {
    dir_ = ttvla::test::scratch_path("catalog_" + std::to_string(counter_++));
    fs::create_directories(dir_);
    std::ofstream(dir_ / "thing.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    std::ofstream(dir_ / "thing.png") << "not read by the catalog";
  }
  ~ScratchCatalog() { fs::remove_all(dir_); }
  std::string write(const std::string& text) const {
    const fs::path path = dir_ / "catalog.yaml";
    std::ofstream(path) << text;
    return path.string();
  }

 private:
  static inline int counter_ = 0;
  fs::path dir_;
};

const char* kValidObject =
    "objects:\n"
    "  - id: thing\n"
    "    set: training\n"
    "    mesh: thing.obj\n"
    "    color: [0.5, 0.5, 0.5]\n"
    "    mass_kg: 0.1\n"
    "    shape: {kind: sphere, radius_m: 0.02}\n";

// The error message of load_catalog on `text`, or "" when it loads.
std::string load_error(const ScratchCatalog& scratch, const std::string& text, std::string* path_out = nullptr) {
  const std::string path = scratch.write(text);
  if (path_out) *path_out = path;
  try {
    load_catalog(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

std::string replace(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}

}  // namespace

TEST(Catalog, LoadsShippedCatalog) {
  const Catalog catalog = load_catalog(kShipped);
  EXPECT_EQ(catalog.objects_in(AssetSet::Training).size(), 16u);
  EXPECT_EQ(catalog.objects_in(AssetSet::Unseen).size(), 9u);
  EXPECT_EQ(catalog.receptacles_in(AssetSet::Training).size(), 1u);
  EXPECT_EQ(catalog.receptacles_in(AssetSet::Unseen).size(), 16u);
  EXPECT_EQ(catalog.tables_in(AssetSet::Training).size(), 16u);
  EXPECT_EQ(catalog.tables_in(AssetSet::Unseen).size(), 5u);
  EXPECT_EQ(catalog.overlay_textures.size(), 16u);
  EXPECT_EQ(catalog.receptacles_in(AssetSet::Training).front()->id, "yellow_plate");
  EXPECT_EQ(catalog.object("kitchen_shovel").display_name, "kitchen shovel");

  // Training and unseen sets are disjoint, also by what instructions call them.
  std::set<std::string> training_names;
  for (const auto* o : catalog.objects_in(AssetSet::Training)) training_names.insert(o->display_name);
  for (const auto* o : catalog.objects_in(AssetSet::Unseen)) EXPECT_EQ(training_names.count(o->display_name), 0u) << o->id;
  std::set<std::string> table_ids;
  for (const auto* t : catalog.tables_in(AssetSet::Training)) table_ids.insert(t->id);
  for (const auto* t : catalog.tables_in(AssetSet::Unseen)) EXPECT_EQ(table_ids.count(t->id), 0u) << t->id;

  // Paths are resolved (absolute) and the files exist.
  for (const auto& o : catalog.objects) {
    EXPECT_TRUE(fs::path(o.mesh_path).is_absolute()) << o.mesh_path;
    EXPECT_TRUE(fs::is_regular_file(o.mesh_path)) << o.mesh_path;
    EXPECT_TRUE(fs::is_regular_file(o.texture_path)) << o.texture_path;
  }
  for (const auto& t : catalog.tables) EXPECT_TRUE(fs::is_regular_file(t.texture_path)) << t.texture_path;
}

TEST(Catalog, ShippedObjectsFitTheGripperEnvelope) {
  const Catalog catalog = load_catalog(kShipped);
  for (const auto& o : catalog.objects) {
    SCOPED_TRACE(o.id);
    const Eigen::Vector3d half = o.shape.half_extents_m();
    EXPECT_LE(2 * std::min(half.x(), half.y()), 0.055 + 1e-9);
    EXPECT_GE(o.mass_kg, 0.03);
    EXPECT_LE(o.mass_kg, 0.3);
    EXPECT_DOUBLE_EQ(o.friction, 1.5);
  }
  for (const auto& r : catalog.receptacles) {
    SCOPED_TRACE(r.id);
    const Eigen::Vector3d half = r.shape.half_extents_m();
    EXPECT_GE(2 * std::min(half.x(), half.y()), 0.13 - 1e-9);
    EXPECT_LE(2 * std::max(half.x(), half.y()), 0.19 + 1e-9);
    EXPECT_LE(2 * half.z(), 0.03 + 1e-9);
    EXPECT_TRUE(r.shape.kind == CollisionShape::Kind::Box || r.shape.kind == CollisionShape::Kind::Cylinder);
  }
}

TEST(Catalog, ErrorNamesFileEntryAndKey) {
  ScratchCatalog scratch;
  std::string path;
  ASSERT_EQ(load_error(scratch, kValidObject), "");

  struct Case {
    const char* what;
    std::string text;
    std::vector<std::string> expected;  // substrings of the message besides the file path
  };
  const std::vector<Case> cases = {
      {"malformed YAML", "objects:\n  - id: thing\n    mass_kg: [0.1\n", {"malformed YAML"}},
      {"unknown key", replace(kValidObject, "    mass_kg: 0.1\n", "    mass_kg: 0.1\n    colour: red\n"),
       {"objects[0] 'thing'", "key 'colour'", "unknown key"}},
      {"missing mesh file", replace(kValidObject, "thing.obj", "missing.obj"),
       {"objects[0] 'thing'", "key 'mesh'", "file not found", "missing.obj"}},
      {"negative mass", replace(kValidObject, "mass_kg: 0.1", "mass_kg: -0.1"),
       {"objects[0] 'thing'", "key 'mass_kg'", "must be > 0"}},
      {"missing mass", replace(kValidObject, "    mass_kg: 0.1\n", ""), {"objects[0] 'thing'", "key 'mass_kg'", "missing"}},
      {"unknown shape kind", replace(kValidObject, "kind: sphere", "kind: cone"),
       {"objects[0] 'thing': shape", "key 'kind'", "unknown shape kind 'cone'"}},
      {"duplicate id", std::string(kValidObject) + (kValidObject + std::string("objects:\n").size()),
       {"objects[1] 'thing'", "key 'id'", "duplicate id"}},
      {"bad set", replace(kValidObject, "set: training", "set: testing"), {"objects[0] 'thing'", "key 'set'"}},
      {"colour out of range", replace(kValidObject, "[0.5, 0.5, 0.5]", "[0.5, 2, 0.5]"), {"key 'color'", "0..1"}},
      {"not snake_case", replace(kValidObject, "id: thing", "id: Thing"), {"key 'id'", "snake_case"}},
      {"unknown top-level key", std::string(kValidObject) + "things: []\n", {"top level", "key 'things'"}},
      {"table texture missing", "tables:\n  - {id: oak, set: training, texture: oak.png}\n",
       {"tables[0] 'oak'", "key 'texture'", "file not found"}},
      {"receptacle has a mass", "receptacles:\n  - {id: plate, set: training, mesh: thing.obj, color: [1, 1, 0], mass_kg: 1, "
                                "shape: {kind: cylinder, radius_m: 0.08, length_m: 0.01}}\n",
       {"receptacles[0] 'plate'", "key 'mass_kg'", "unknown key"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    const std::string error = load_error(scratch, c.text, &path);
    ASSERT_NE(error, "") << "loaded without error";
    EXPECT_NE(error.find(path), std::string::npos) << error;
    for (const auto& part : c.expected) EXPECT_NE(error.find(part), std::string::npos) << "'" << part << "' not in: " << error;
  }
}

TEST(Catalog, ResolvesPathsRelativeToTheCatalogFile) {
  ScratchCatalog scratch;
  const std::string path = scratch.write(std::string(kValidObject) + "    texture: thing.png\n");
  const Catalog catalog = load_catalog(path);
  ASSERT_EQ(catalog.objects.size(), 1u);
  EXPECT_EQ(fs::path(catalog.objects[0].mesh_path), (fs::path(path).parent_path() / "thing.obj").lexically_normal());
  EXPECT_EQ(fs::path(catalog.objects[0].texture_path).filename(), "thing.png");
  EXPECT_EQ(catalog.objects[0].display_name, "thing");
  EXPECT_DOUBLE_EQ(catalog.objects[0].friction, 1.5);
}

TEST(Catalog, LookupNamesTheKnownIds) {
  const Catalog catalog = load_catalog(kShipped);
  EXPECT_EQ(catalog.receptacle("yellow_plate").display_name, "yellow plate");
  EXPECT_EQ(catalog.table("glass").set, AssetSet::Unseen);
  try {
    catalog.object("teapot");
    FAIL() << "no error for an unknown id";
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find("teapot"), std::string::npos);
    EXPECT_NE(message.find("carrot"), std::string::npos) << "known ids are listed: " << message;
  }
}

TEST(Catalog, HalfExtentsFollowTheShapeConventions) {
  CollisionShape box;
  box.kind = CollisionShape::Kind::Box;
  box.box_size_m = Eigen::Vector3d(0.04, 0.1, 0.03);
  EXPECT_TRUE(box.half_extents_m().isApprox(Eigen::Vector3d(0.02, 0.05, 0.015)));
  CollisionShape cylinder;
  cylinder.kind = CollisionShape::Kind::Cylinder;
  cylinder.radius_m = 0.02;
  cylinder.length_m = 0.12;
  cylinder.axis = 'x';
  EXPECT_TRUE(cylinder.half_extents_m().isApprox(Eigen::Vector3d(0.06, 0.02, 0.02)));
  CollisionShape capsule = cylinder;
  capsule.kind = CollisionShape::Kind::Capsule;
  capsule.axis = 'y';
  EXPECT_TRUE(capsule.half_extents_m().isApprox(Eigen::Vector3d(0.02, 0.08, 0.02)));
  CollisionShape sphere;
  sphere.kind = CollisionShape::Kind::Sphere;
  sphere.radius_m = 0.025;
  EXPECT_TRUE(sphere.half_extents_m().isApprox(Eigen::Vector3d::Constant(0.025)));
}

TEST(Catalog, DefaultPathHonoursTtvlaAssets) {
  const char* old = std::getenv("TTVLA_ASSETS");
  const std::string saved = old ? old : "";
  setenv("TTVLA_ASSETS", "/opt/my_assets", 1);
  EXPECT_EQ(default_catalog_path(), "/opt/my_assets/catalog.yaml");
  unsetenv("TTVLA_ASSETS");
  EXPECT_EQ(fs::path(default_catalog_path()).lexically_normal(), fs::path(kShipped).lexically_normal());
  if (old) setenv("TTVLA_ASSETS", saved.c_str(), 1);
}
