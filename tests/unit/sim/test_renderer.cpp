// The OSMesa renderer: the GL projection agrees with Camera::project, segment ids are exact,
// renders are deterministic, textures, lighting and shadows show where they should, and the
// shipped assets render. Set TTVLA_RENDER_PNG_DIR to also write the frames as PNGs.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <ctime>
#include <cstdlib>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "ttvla/sim/catalog.h"
#include "ttvla/sim/renderer.h"

using namespace ttvla::sim;

namespace {

constexpr int kW = 640, kH = 480;

// The cell's camera: in front of the robot, looking back at the work area.
Camera cell_camera() { return Camera::look_at({0.40, -0.14, 0.40}, {-0.07, 0.0, 0.0}); }

CollisionShape box_shape(double x, double y, double z) {
  CollisionShape s;
  s.kind = CollisionShape::Kind::Box;
  s.box_size_m = {x, y, z};
  return s;
}
CollisionShape sphere_shape(double r) {
  CollisionShape s;
  s.kind = CollisionShape::Kind::Sphere;
  s.radius_m = r;
  return s;
}
CollisionShape cylinder_shape(double r, double len, char axis) {
  CollisionShape s;
  s.kind = CollisionShape::Kind::Cylinder;
  s.radius_m = r;
  s.length_m = len;
  s.axis = axis;
  return s;
}

Eigen::Isometry3d at(double x, double y, double z, double yaw = 0.0) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translate(Eigen::Vector3d(x, y, z));
  t.rotate(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  return t;
}

Drawable drawable(int mesh, Eigen::Vector3f colour, const Eigen::Isometry3d& pose, uint8_t id, int texture = -1) {
  Drawable d;
  d.mesh = mesh;
  d.color_rgb = colour;
  d.world_from_mesh = pose;
  d.segment_id = id;
  d.texture = texture;
  return d;
}

struct Frame {
  std::vector<uint8_t> rgb = std::vector<uint8_t>(size_t(kW) * kH * 3);
  std::vector<uint8_t> seg = std::vector<uint8_t>(size_t(kW) * kH);
  cv::Vec3b pixel(int u, int v) const {
    const uint8_t* p = &rgb[3 * (size_t(v) * kW + u)];
    return {p[0], p[1], p[2]};
  }
  uint8_t id(int u, int v) const { return seg[size_t(v) * kW + u]; }
};

Frame render(Renderer& renderer, const Camera& camera, const std::vector<Drawable>& drawables) {
  Frame f;
  renderer.render(camera, drawables, f.rgb.data(), f.seg.data());
  return f;
}

// Writes the frame as PNG into $TTVLA_RENDER_PNG_DIR when set (visual checks).
void maybe_write_png(const Frame& f, const std::string& name) {
  const char* dir = std::getenv("TTVLA_RENDER_PNG_DIR");
  if (!dir) return;
  cv::Mat rgb(kH, kW, CV_8UC3, const_cast<uint8_t*>(f.rgb.data())), bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  cv::imwrite(std::string(dir) + "/" + name + ".png", bgr);
}

// Pixel-centre centroid (OpenCV convention: pixel (u, v) centred at integer u, v) of an id.
bool centroid_of(const Frame& f, uint8_t id, Eigen::Vector2d* centroid, int* count) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  int n = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (f.id(u, v) == id) {
        sum += Eigen::Vector2d(u, v);
        ++n;
      }
  *count = n;
  if (n == 0) return false;
  *centroid = sum / n;
  return true;
}

Renderer& shared_renderer() {
  static Renderer renderer(kW, kH);
  return renderer;
}

}  // namespace

TEST(Renderer, ProjectionMatchesCamera) {
  Renderer& renderer = shared_renderer();
  const int sphere = renderer.add_mesh(make_primitive_mesh(sphere_shape(0.004), 32));
  const Camera camera = cell_camera();
  // Points near the centre, the corners and the edges of the view.
  const std::vector<Eigen::Vector3d> points = {{-0.07, 0.0, 0.0},  {0.1, 0.15, 0.02},  {-0.25, -0.2, 0.1},
                                               {-0.3, 0.25, 0.0},  {0.12, -0.12, 0.0}, {-0.1, 0.05, 0.12}};
  for (const auto& p : points) {
    SCOPED_TRACE(::testing::Message() << "point " << p.transpose());
    Eigen::Vector2d expected;
    ASSERT_TRUE(camera.project(p, &expected));
    ASSERT_TRUE(expected.x() > 10 && expected.x() < kW - 10 && expected.y() > 10 && expected.y() < kH - 10);
    const Frame f = render(renderer, camera, {drawable(sphere, {1, 1, 1}, at(p.x(), p.y(), p.z()), 9)});
    Eigen::Vector2d centroid;
    int count = 0;
    ASSERT_TRUE(centroid_of(f, 9, &centroid, &count));
    EXPECT_GT(count, 10);
    EXPECT_LT((centroid - expected).norm(), 1.0) << "rendered " << centroid.transpose() << ", projected " << expected.transpose();
    // Top row first: the sphere's colour is where its segment is.
    const cv::Vec3b c = f.pixel(int(std::lround(centroid.x())), int(std::lround(centroid.y())));
    EXPECT_GT(c[0] + c[1] + c[2], 200);
  }
  // Behind the camera: not projected.
  EXPECT_FALSE(camera.project(camera.world_from_camera * Eigen::Vector3d(0, 0, -1), nullptr));
}

TEST(Renderer, SegmentationIdsExact) {
  Renderer& renderer = shared_renderer();
  const int table = renderer.add_mesh(make_primitive_mesh(box_shape(1.2, 1.0, 0.05)));
  const int box = renderer.add_mesh(make_primitive_mesh(box_shape(0.05, 0.05, 0.05)));
  const int cylinder = renderer.add_mesh(make_primitive_mesh(cylinder_shape(0.025, 0.08, 'z')));
  const Camera camera = cell_camera();
  std::vector<Drawable> scene = {
      drawable(table, {0.6, 0.5, 0.4}, at(0, 0, -0.025), kSegmentTable),
      drawable(box, {0.9, 0.1, 0.1}, at(-0.05, 0.05, 0.025, 0.4), kSegmentTargetObject),
      drawable(cylinder, {0.1, 0.8, 0.1}, at(-0.1, -0.08, 0.04), kSegmentOtherObject),
      // In front of the far box, nearer to the camera: occludes part of it.
      drawable(box, {0.1, 0.1, 0.9}, at(0.05, 0.0, 0.025), kSegmentTargetReceptacle),
  };
  const Frame f = render(renderer, camera, scene);
  std::map<uint8_t, int> counts;
  for (uint8_t id : f.seg) ++counts[id];
  const std::set<uint8_t> expected = {kSegmentBackground, kSegmentTable, kSegmentTargetObject, kSegmentOtherObject,
                                      kSegmentTargetReceptacle};
  for (const auto& [id, n] : counts) EXPECT_TRUE(expected.count(id)) << "unexpected id " << int(id) << " (" << n << " px)";
  for (uint8_t id : expected) EXPECT_GT(counts[id], 200) << "id " << int(id);
  // The id at each object's projected centre is that object's (the nearest surface wins).
  for (size_t i = 1; i < scene.size(); ++i) {
    Eigen::Vector2d uv;
    ASSERT_TRUE(camera.project(scene[i].world_from_mesh.translation() + Eigen::Vector3d(0, 0, 0.02), &uv));
    EXPECT_EQ(f.id(int(uv.x()), int(uv.y())), scene[i].segment_id) << "drawable " << i;
  }
  // Ids follow coverage exactly: every red pixel is the target object, and vice versa.
  int mismatches = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      const cv::Vec3b c = f.pixel(u, v);
      const bool red = c[0] > 2 * c[1] + 20 && c[0] > 2 * c[2] + 20;
      if (red != (f.id(u, v) == kSegmentTargetObject)) ++mismatches;
    }
  EXPECT_LT(mismatches, counts[kSegmentTargetObject] / 50) << "colour and id coverage differ";
  // Without a segment buffer the colour image is the same.
  std::vector<uint8_t> rgb_only(size_t(kW) * kH * 3);
  renderer.render(camera, scene, rgb_only.data(), nullptr);
  EXPECT_EQ(rgb_only, f.rgb);
}

TEST(Renderer, RenderIsDeterministic) {
  Renderer& renderer = shared_renderer();
  const Catalog catalog = load_catalog(std::string(TTVLA_SOURCE_DIR) + "/assets/catalog.yaml");
  const ObjectSpec& o = catalog.object("soda_can");
  const int mesh = renderer.add_mesh(load_mesh(o.mesh_path, o.mesh_scale));
  const int texture = renderer.add_texture_file(o.texture_path);
  const int table = renderer.add_mesh(make_primitive_mesh(box_shape(1.2, 1.0, 0.05), 24, 0.4));
  const int table_texture = renderer.add_texture_file(catalog.table("wood_oak").texture_path);
  const std::vector<Drawable> scene = {
      drawable(table, {1, 1, 1}, at(0, 0, -0.025), kSegmentTable, table_texture),
      drawable(mesh, o.color_rgb, at(-0.05, 0.03, o.shape.half_extents_m().z(), 0.7), kSegmentTargetObject, texture)};
  const Frame a = render(renderer, cell_camera(), scene);
  const Frame b = render(renderer, cell_camera(), scene);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(a.seg, b.seg);
  // A second renderer with the same uploads gives the same bytes.
  Renderer other(kW, kH);
  const int other_table = other.add_mesh(make_primitive_mesh(box_shape(1.2, 1.0, 0.05), 24, 0.4));
  const int other_table_texture = other.add_texture_file(catalog.table("wood_oak").texture_path);
  const int other_mesh = other.add_mesh(load_mesh(o.mesh_path, o.mesh_scale));
  const int other_texture = other.add_texture_file(o.texture_path);
  std::vector<Drawable> other_scene = scene;
  other_scene[0].mesh = other_table;
  other_scene[0].texture = other_table_texture;
  other_scene[1].mesh = other_mesh;
  other_scene[1].texture = other_texture;
  const Frame c = render(other, cell_camera(), other_scene);
  EXPECT_EQ(a.rgb, c.rgb);
  EXPECT_EQ(a.seg, c.seg);
  // And the first renderer still renders correctly after another context was current.
  const Frame d = render(renderer, cell_camera(), scene);
  EXPECT_EQ(a.rgb, d.rgb);
}

TEST(Renderer, TextureAppears) {
  Renderer& renderer = shared_renderer();
  // Top half red, bottom half blue (image rows): OBJ texture coordinates put v = 1 at the top row,
  // so on a box's top face (u along +x, v along +y) red is on the +y side.
  cv::Mat image(64, 64, CV_8UC3, cv::Scalar(20, 40, 230));
  image(cv::Rect(0, 0, 64, 32)).setTo(cv::Scalar(230, 30, 20));
  const int texture = renderer.add_texture(image);
  const int plate = renderer.add_mesh(make_primitive_mesh(box_shape(0.2, 0.2, 0.01)));
  const Camera camera = Camera::look_at({0.0, -0.001, 0.6}, {0.0, 0.0, 0.0});  // from above, +y up the image
  Lighting lighting;
  lighting.shadows = false;
  renderer.set_lighting(lighting);
  const Frame f = render(renderer, camera, {drawable(plate, {0.2, 0.9, 0.2}, at(0, 0, 0), 1, texture)});
  renderer.set_lighting(Lighting{});
  Eigen::Vector2d plus_y, minus_y;
  ASSERT_TRUE(camera.project({0, 0.05, 0.005}, &plus_y));
  ASSERT_TRUE(camera.project({0, -0.05, 0.005}, &minus_y));
  const cv::Vec3b red = f.pixel(int(plus_y.x()), int(plus_y.y())), blue = f.pixel(int(minus_y.x()), int(minus_y.y()));
  EXPECT_GT(red[0], 3 * red[2]) << "expected red at +y, got " << red;
  EXPECT_GT(blue[2], 3 * blue[0]) << "expected blue at -y, got " << blue;
  EXPECT_LT(red[1], 100) << "the texture replaces the drawable's colour";
  maybe_write_png(f, "texture");
}

TEST(Renderer, LitFacesPointAtTheLight) {
  Renderer& renderer = shared_renderer();
  const int sphere = renderer.add_mesh(make_primitive_mesh(sphere_shape(0.05), 48));
  const Camera camera = Camera::look_at({0.5, 0.0, 0.0}, {0.0, 0.0, 0.0});
  Lighting lighting;
  lighting.shadows = false;
  lighting.direction_to_light_world = Eigen::Vector3f(0, 0, 1);  // from above
  renderer.set_lighting(lighting);
  const Frame f = render(renderer, camera, {drawable(sphere, {0.8, 0.8, 0.8}, at(0, 0, 0), 1)});
  renderer.set_lighting(Lighting{});
  Eigen::Vector2d top, bottom;
  ASSERT_TRUE(camera.project({0.04, 0, 0.03}, &top));
  ASSERT_TRUE(camera.project({0.04, 0, -0.03}, &bottom));
  const cv::Vec3b lit = f.pixel(int(top.x()), int(top.y())), unlit = f.pixel(int(bottom.x()), int(bottom.y()));
  EXPECT_GT(int(lit[0]), int(unlit[0]) + 60) << "upper half lit " << lit << ", lower " << unlit;
  EXPECT_GT(int(unlit[0]), 40) << "ambient fill";
  EXPECT_EQ(f.id(int(top.x()), int(top.y())), 1);
}

TEST(Renderer, ShadowsDarkenWhatTheyFallOn) {
  Renderer& renderer = shared_renderer();
  const int table = renderer.add_mesh(make_primitive_mesh(box_shape(1.2, 1.0, 0.05)));
  const int box = renderer.add_mesh(make_primitive_mesh(box_shape(0.06, 0.06, 0.06)));
  const Camera camera = cell_camera();
  const Eigen::Vector3d box_centre(-0.05, 0.0, 0.15);
  const std::vector<Drawable> scene = {drawable(table, {0.7, 0.7, 0.7}, at(0, 0, -0.025), kSegmentTable),
                                       drawable(box, {0.7, 0.2, 0.2}, at(box_centre.x(), box_centre.y(), box_centre.z()), 3)};
  Lighting lighting;
  const Eigen::Vector3d to_light = lighting.direction_to_light_world.cast<double>().normalized();
  const Eigen::Vector3d shadow = box_centre - to_light * (box_centre.z() / to_light.z());  // on the table
  Eigen::Vector2d uv;
  ASSERT_TRUE(camera.project(shadow, &uv));
  const Frame with = render(renderer, camera, scene);
  lighting.shadows = false;
  renderer.set_lighting(lighting);
  const Frame without = render(renderer, camera, scene);
  renderer.set_lighting(Lighting{});
  ASSERT_EQ(with.id(int(uv.x()), int(uv.y())), kSegmentTable);
  const int dark = with.pixel(int(uv.x()), int(uv.y()))[0], bright = without.pixel(int(uv.x()), int(uv.y()))[0];
  EXPECT_LT(dark, bright - 40) << "shadowed " << dark << " vs unshadowed " << bright;
  // Away from the shadow the table is as bright as without shadows (no acne).
  Eigen::Vector2d open;
  ASSERT_TRUE(camera.project({0.15, 0.15, 0.0}, &open));
  EXPECT_NEAR(with.pixel(int(open.x()), int(open.y()))[0], without.pixel(int(open.x()), int(open.y()))[0], 2);
  maybe_write_png(with, "shadow");
}

TEST(Renderer, RejectsBadInput) {
  Renderer& renderer = shared_renderer();
  MeshData bad;
  bad.positions = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  bad.normals = {0, 0, 1, 0, 0, 1, 0, 0, 1};
  bad.indices = {0, 1, 3};
  EXPECT_THROW(renderer.add_mesh(bad), std::invalid_argument);
  EXPECT_THROW(renderer.add_texture_file("/nonexistent/texture.png"), std::runtime_error);
  std::vector<uint8_t> rgb(size_t(kW) * kH * 3);
  Drawable d;
  d.mesh = 100000;
  EXPECT_THROW(renderer.render(cell_camera(), {d}, rgb.data()), std::out_of_range);
}

// All shipped objects on a table, and all receptacles: each one visible with its own id. With
// TTVLA_RENDER_PNG_DIR set, writes objects.png / receptacles.png to look at.
TEST(Renderer, RendersShippedAssets) {
  Renderer& renderer = shared_renderer();
  const Catalog catalog = load_catalog(std::string(TTVLA_SOURCE_DIR) + "/assets/catalog.yaml");
  const int table = renderer.add_mesh(make_primitive_mesh(box_shape(1.6, 1.2, 0.05), 24, 0.4));
  const int table_texture = renderer.add_texture_file(catalog.table("wood_oak").texture_path);
  auto lay_out = [&](const auto& specs, int columns, double pitch_x, double pitch_y, const Camera& camera,
                     const std::string& name) {
    std::vector<Drawable> scene = {drawable(table, {1, 1, 1}, at(0, 0, -0.025), 0, table_texture)};
    for (size_t i = 0; i < specs.size(); ++i) {
      const auto& s = specs[i];
      const int row = int(i) / columns, col = int(i) % columns;
      const double x = -0.02 + (row - 0.5 * ((specs.size() - 1) / columns)) * pitch_x;
      const double y = (col - 0.5 * (columns - 1)) * pitch_y;
      const int texture = s.texture_path.empty() ? -1 : renderer.add_texture_file(s.texture_path);
      scene.push_back(drawable(renderer.add_mesh(load_mesh(s.mesh_path, s.mesh_scale)), s.color_rgb,
                               at(x, y, s.shape.half_extents_m().z(), 0.5), uint8_t(10 + i), texture));
    }
    const Frame f = render(renderer, camera, scene);
    std::map<uint8_t, int> counts;
    for (uint8_t id : f.seg) ++counts[id];
    for (size_t i = 0; i < specs.size(); ++i) EXPECT_GT(counts[uint8_t(10 + i)], 150) << specs[i].id << " not visible";
    maybe_write_png(f, name);
  };
  lay_out(catalog.objects, 7, -0.085, 0.09, Camera::look_at({0.42, 0.0, 0.5}, {-0.02, 0.0, 0.0}), "objects");
  if (std::getenv("TTVLA_RENDER_PNG_DIR")) {
    // Close-ups of every object (5 x 5 mosaic of 128 x 96 tiles) from the cell camera's side.
    cv::Mat mosaic(kH, kW, CV_8UC3, cv::Scalar(0, 0, 0));
    for (size_t i = 0; i < catalog.objects.size() && i < 25; ++i) {
      const ObjectSpec& o = catalog.objects[i];
      const double z = o.shape.half_extents_m().z();
      const std::vector<Drawable> scene = {
          drawable(table, {1, 1, 1}, at(0, 0, -0.025), 0, table_texture),
          drawable(renderer.add_mesh(load_mesh(o.mesh_path, o.mesh_scale)), o.color_rgb, at(0, 0, z, 0.4), 1,
                   renderer.add_texture_file(o.texture_path))};
      const Frame f = render(renderer, Camera::look_at({0.13, -0.045, 0.11}, {0.0, 0.0, z}), scene);
      cv::Mat rgb(kH, kW, CV_8UC3, const_cast<uint8_t*>(f.rgb.data())), tile;
      cv::resize(rgb, tile, cv::Size(128, 96), 0, 0, cv::INTER_AREA);
      tile.copyTo(mosaic(cv::Rect(128 * (int(i) % 5), 96 * (int(i) / 5), 128, 96)));
    }
    Frame f;
    std::memcpy(f.rgb.data(), mosaic.data, f.rgb.size());
    maybe_write_png(f, "objects_close");
  }
  lay_out(catalog.receptacles, 6, -0.2, 0.19, Camera::look_at({0.55, 0.0, 0.95}, {-0.04, 0.0, 0.0}), "receptacles");
}

