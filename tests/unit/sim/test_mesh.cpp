// Meshes: primitive meshes match the CollisionShape conventions (extents, outward winding,
// volume), assimp loading keeps normals and texture coordinates, and the shipped meshes fit
// their collision primitives.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "ttvla/sim/catalog.h"
#include "ttvla/sim/renderer.h"
#include "../../support/scratch.h"

using namespace ttvla::sim;
namespace fs = std::filesystem;

namespace {

Eigen::Vector3f position(const MeshData& m, uint32_t i) { return {m.positions[3 * i], m.positions[3 * i + 1], m.positions[3 * i + 2]}; }
Eigen::Vector3f normal(const MeshData& m, uint32_t i) { return {m.normals[3 * i], m.normals[3 * i + 1], m.normals[3 * i + 2]}; }

Eigen::AlignedBox3f bounds(const MeshData& m) {
  Eigen::AlignedBox3f box;
  for (uint32_t i = 0; i < m.vertex_count(); ++i) box.extend(position(m, i));
  return box;
}

// Signed volume (divergence theorem): positive when triangles wind counter-clockwise outwards.
double signed_volume(const MeshData& m) {
  double volume = 0;
  for (size_t t = 0; t < m.triangle_count(); ++t) {
    const Eigen::Vector3d a = position(m, m.indices[3 * t]).cast<double>(), b = position(m, m.indices[3 * t + 1]).cast<double>(),
                          c = position(m, m.indices[3 * t + 2]).cast<double>();
    volume += a.dot(b.cross(c)) / 6.0;
  }
  return volume;
}

CollisionShape shape_of(CollisionShape::Kind kind, double r, double len, char axis,
                        Eigen::Vector3d box = Eigen::Vector3d::Zero()) {
  CollisionShape s;
  s.kind = kind;
  s.radius_m = r;
  s.length_m = len;
  s.axis = axis;
  s.box_size_m = box;
  return s;
}

std::string write_temp(const std::string& name, const std::string& text) {
  const std::string path = ttvla::test::scratch_path(name);
  std::ofstream(path) << text;
  return path;
}

// A unit cube with per-face normals and texture coordinates.
const char* kCubeObj = R"(v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 -1
vn 0 0 1
vn -1 0 0
vn 1 0 0
vn 0 -1 0
vn 0 1 0
f 1/1/1 4/4/1 3/3/1 2/2/1
f 5/1/2 6/2/2 7/3/2 8/4/2
f 1/1/3 5/2/3 8/3/3 4/4/3
f 2/1/4 3/2/4 7/3/4 6/4/4
f 1/1/5 2/2/5 6/3/5 5/4/5
f 4/1/6 8/2/6 7/3/6 3/4/6
)";

}  // namespace

TEST(Mesh, PrimitiveBoundsMatchShape) {
  using K = CollisionShape::Kind;
  const std::vector<std::pair<CollisionShape, double>> shapes = {
      {shape_of(K::Box, 0, 0, 'z', {0.04, 0.1, 0.03}), 0.04 * 0.1 * 0.03},
      {shape_of(K::Cylinder, 0.02, 0.12, 'x'), M_PI * 0.02 * 0.02 * 0.12},
      {shape_of(K::Cylinder, 0.025, 0.09, 'z'), M_PI * 0.025 * 0.025 * 0.09},
      {shape_of(K::Cylinder, 0.03, 0.2, 'y'), M_PI * 0.03 * 0.03 * 0.2},
      {shape_of(K::Sphere, 0.0215, 0, 'z'), 4.0 / 3.0 * M_PI * std::pow(0.0215, 3)},
      {shape_of(K::Capsule, 0.017, 0.1, 'x'), M_PI * 0.017 * 0.017 * 0.1 + 4.0 / 3.0 * M_PI * std::pow(0.017, 3)},
      {shape_of(K::Capsule, 0.02, 0.05, 'z'), M_PI * 0.02 * 0.02 * 0.05 + 4.0 / 3.0 * M_PI * std::pow(0.02, 3)},
  };
  for (const auto& [shape, volume] : shapes) {
    SCOPED_TRACE(::testing::Message() << "kind " << int(shape.kind) << " axis " << shape.axis);
    const MeshData mesh = make_primitive_mesh(shape, 24);
    ASSERT_GT(mesh.triangle_count(), 0u);
    ASSERT_EQ(mesh.normals.size(), mesh.positions.size());
    ASSERT_EQ(mesh.uvs.size(), 2 * mesh.vertex_count());
    const Eigen::AlignedBox3f box = bounds(mesh);
    const Eigen::Vector3f half = shape.half_extents_m().cast<float>();
    EXPECT_TRUE(box.max().isApprox(half, 1e-4f)) << box.max().transpose() << " vs " << half.transpose();
    EXPECT_TRUE(box.min().isApprox(-half, 1e-4f)) << box.min().transpose() << " vs " << -half.transpose();
    // Outward winding and a volume close to the analytic one (24 segments: within 3%).
    EXPECT_NEAR(signed_volume(mesh), volume, 0.03 * volume);
    for (uint32_t i = 0; i < mesh.vertex_count(); ++i) {
      EXPECT_NEAR(normal(mesh, i).norm(), 1.0f, 1e-4f);
      EXPECT_GT(normal(mesh, i).dot(position(mesh, i)), 0.0f) << "normal points inwards at vertex " << i;
    }
  }
  // Tiled texture coordinates: metres / tile on box faces.
  const MeshData table = make_primitive_mesh(shape_of(K::Box, 0, 0, 'z', {1.2, 0.8, 0.05}), 24, 0.4);
  float max_u = 0;
  for (size_t i = 0; i < table.uvs.size(); i += 2) max_u = std::max(max_u, table.uvs[i]);
  EXPECT_NEAR(max_u, 0.6f / 0.4f, 1e-5f);
}

TEST(Mesh, LoadsObjWithNormals) {
  const std::string path = write_temp("ttvla_cube.obj", kCubeObj);
  const MeshData cube = load_mesh(path, 2.0);
  EXPECT_EQ(cube.triangle_count(), 12u);
  EXPECT_EQ(cube.vertex_count(), 24u);  // 6 faces x 4 corners: normals keep the edges hard
  const Eigen::AlignedBox3f box = bounds(cube);
  EXPECT_TRUE(box.max().isApprox(Eigen::Vector3f::Ones(), 1e-6f)) << "scale 2 applied";
  EXPECT_NEAR(signed_volume(cube), 8.0, 1e-5);
  for (uint32_t i = 0; i < cube.vertex_count(); ++i) {
    // Face normals from the file: axis-aligned, pointing away from the centre.
    const Eigen::Vector3f n = normal(cube, i);
    EXPECT_NEAR(n.cwiseAbs().maxCoeff(), 1.0f, 1e-6f);
    EXPECT_GT(n.dot(position(cube, i)), 0.0f);
  }
  float uv_sum = 0;
  for (float uv : cube.uvs) uv_sum += uv;
  EXPECT_NEAR(uv_sum, 24.0f, 1e-5f) << "texture coordinates read (each face 0..1)";

  // Without normals in the file, assimp generates them (hard edges kept at 90 degrees).
  const std::string bare =
      "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 0.5 -0.5\n"
      "v -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv 0.5 0.5 0.5\nv -0.5 0.5 0.5\n"
      "f 1 4 3 2\nf 5 6 7 8\nf 1 5 8 4\nf 2 3 7 6\nf 1 2 6 5\nf 4 8 7 3\n";
  const MeshData generated = load_mesh(write_temp("ttvla_cube_bare.obj", bare));
  ASSERT_EQ(generated.triangle_count(), 12u);
  for (uint32_t i = 0; i < generated.vertex_count(); ++i)
    EXPECT_NEAR(normal(generated, i).cwiseAbs().maxCoeff(), 1.0f, 1e-4f) << "flat face normals at vertex " << i;
}

TEST(Mesh, LoadErrorNamesTheFile) {
  const std::string path = write_temp("ttvla_broken.obj", "this is not an obj file\n");
  for (const std::string& p : {path, std::string("/nonexistent/mesh.obj")}) {
    try {
      load_mesh(p);
      FAIL() << "no error for " << p;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  }
}

TEST(Mesh, ShippedMeshesFitTheirShapes) {
  const Catalog catalog = load_catalog(std::string(TTVLA_SOURCE_DIR) + "/assets/catalog.yaml");
  auto check = [](const std::string& id, const std::string& mesh_path, double scale, const CollisionShape& shape,
                  double margin_xy_m, size_t max_triangles) {
    SCOPED_TRACE(id);
    const MeshData mesh = load_mesh(mesh_path, scale);
    EXPECT_GE(mesh.triangle_count(), 40u);
    EXPECT_LE(mesh.triangle_count(), max_triangles);
    const Eigen::AlignedBox3f box = bounds(mesh);
    const Eigen::Vector3f half = shape.half_extents_m().cast<float>();
    for (int i = 0; i < 2; ++i) {
      EXPECT_GE(box.min()[i], -half[i] - margin_xy_m);
      EXPECT_LE(box.max()[i], half[i] + margin_xy_m);
    }
    EXPECT_NEAR(box.min().z(), -half.z(), 0.0025) << "rests on the table";
    EXPECT_GT(signed_volume(mesh), 0.0) << "outward winding";
  };
  for (const auto& o : catalog.objects) check(o.id, o.mesh_path, o.mesh_scale, o.shape, 0.0121, 2500);
  for (const auto& r : catalog.receptacles)
    check(r.id, r.mesh_path, r.mesh_scale, r.shape, r.id == "frying_pan" ? 0.036 : 0.0121, 2500);
}
