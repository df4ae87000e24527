// Off-screen OpenGL renderer (OSMesa, GL 4.5 core, llvmpipe) for the cell's camera: lit,
// textured meshes to a 640x480 RGB frame, plus a segmentation pass that writes one id per pixel.
//
// Meshes and textures are uploaded once at start-up (add_mesh / add_texture); each frame only
// draws a list of Drawables. Images are returned top row first (the GL buffer is bottom-up).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ttvla/sim/catalog.h"

namespace cv { class Mat; }

namespace ttvla::sim {

struct MeshData {
  std::vector<float> positions;  // xyz per vertex, metres, asset-local frame
  std::vector<float> normals;    // xyz per vertex, unit length
  std::vector<float> uvs;        // uv per vertex (0 when untextured); OBJ convention: v = 0 is
                                 // the image's bottom row
  std::vector<uint32_t> indices; // triangles
  size_t vertex_count() const { return positions.size() / 3; }
  size_t triangle_count() const { return indices.size() / 3; }
};

// Loads a mesh file through assimp (OBJ, STL, glTF, ...), triangulated, with normals, scaled.
// Throws std::runtime_error naming the file on failure.
MeshData load_mesh(const std::string& path, double scale = 1.0);
// Primitive meshes matching CollisionShape conventions (centred, cylinders along shape.axis),
// outward counter-clockwise triangles. uv_tile_m > 0: box faces get texture coordinates in
// metres / uv_tile_m (a texture repeating every uv_tile_m, e.g. a table top); 0: each face 0..1.
MeshData make_primitive_mesh(const CollisionShape& shape, int segments = 24, double uv_tile_m = 0.0);

// Pinhole camera with OpenCV conventions: x right, y down, z forward (optical axis).
struct CameraIntrinsics {
  int width = 640;
  int height = 480;
  double fx = 623.588;
  double fy = 623.588;
  double cx = 319.5;
  double cy = 239.5;
  double near_m = 0.02;
  double far_m = 5.0;
};

struct Camera {
  CameraIntrinsics intrinsics;
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();
  // A camera at `eye` looking at `target` with world z as up.
  static Camera look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                        const CameraIntrinsics& intrinsics = {});
  // Pixel (u, v) of a world point; false when behind the camera.
  bool project(const Eigen::Vector3d& world_point, Eigen::Vector2d* pixel) const;
};

// The pose comes first and the struct is 64-byte aligned so that its layout is the same in
// translation units built with different SIMD flags (Eigen aligns Isometry3d to 16, 32 or 64
// bytes depending on SSE/AVX/AVX-512).
struct alignas(64) Drawable {
  Eigen::Isometry3d world_from_mesh = Eigen::Isometry3d::Identity();
  int mesh = -1;
  int texture = -1;  // -1: untextured, use color_rgb; else the texture alone gives the albedo
  Eigen::Vector3f color_rgb = Eigen::Vector3f::Ones();
  uint8_t segment_id = 0;  // written by the segmentation pass
  // false for receivers only (the table: nothing lies below it), which saves the shadow pass
  // from filling the shadow map with it.
  bool casts_shadow = true;
};

// Segment ids used by the cell (the renderer itself writes whatever ids it is given).
enum SegmentId : uint8_t {
  kSegmentBackground = 0,
  kSegmentTable = 1,
  kSegmentRobot = 2,
  kSegmentTargetObject = 3,
  kSegmentOtherObject = 4,
  kSegmentTargetReceptacle = 5,
  kSegmentOtherReceptacle = 6,
};

// One directional key light with soft shadows (shadow map, percentage-closer filtering), a
// sky/ground ambient fill, Lambert diffuse and a mild Blinn-Phong specular.
struct Lighting {
  Eigen::Vector3f direction_to_light_world = Eigen::Vector3f(0.45f, 0.3f, 1.0f).normalized();
  Eigen::Vector3f key_rgb = Eigen::Vector3f(0.78f, 0.77f, 0.74f);
  Eigen::Vector3f ambient_sky_rgb = Eigen::Vector3f(0.45f, 0.46f, 0.5f);    // for normals up
  Eigen::Vector3f ambient_ground_rgb = Eigen::Vector3f(0.25f, 0.24f, 0.23f); // for normals down
  float specular = 0.15f;  // Blinn-Phong, exponent 32
  Eigen::Vector3f background_rgb = Eigen::Vector3f(0.6f, 0.63f, 0.67f);
  bool shadows = true;
  int shadow_map_px = 512;
  // Bilinear shadow-map comparisons per fragment, a texel apart: 1 (hard, stair-stepped edges),
  // 2 or 4 (soft edges).
  int shadow_taps = 2;
  // The shadow map covers a square of +-shadow_radius_m around shadow_center_world (seen from the
  // light): the work area, the table near it and the robot.
  Eigen::Vector3f shadow_center_world = Eigen::Vector3f(-0.1f, 0.0f, 0.0f);
  float shadow_radius_m = 0.55f;
};

class Renderer {
 public:
  // Creates an OSMesa GL 4.5 core context (3.3 core as a fall-back) rendering width x height
  // into a framebuffer object. Sets LP_NUM_THREADS=2 (llvmpipe's rasteriser threads) unless the
  // environment sets it. Throws on failure (also for GALLIUM_DRIVER=zink/swr, which crash here).
  Renderer(int width, int height);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  int width() const;
  int height() const;

  int add_mesh(const MeshData& mesh);
  // rgb8 image (cv::Mat CV_8UC3 in RGB order), mipmapped, repeat wrap.
  int add_texture(const cv::Mat& rgb8);
  int add_texture_file(const std::string& path);

  // Draws the scene with one directional key light, ambient fill and soft shading.
  // rgb_out: width*height*3 bytes, top row first. segment_out: width*height ids or nullptr.
  void render(const Camera& camera, const std::vector<Drawable>& drawables, uint8_t* rgb_out,
              uint8_t* segment_out = nullptr);

  // Triangles drawn by the last render() in the colour pass (for benchmarks).
  size_t last_triangle_count() const;

  void set_lighting(const Lighting& lighting);
  const Lighting& lighting() const;

  // "GL 4.5 (Core Profile) Mesa 22.3.6, llvmpipe (LLVM 15.0.6, 256 bits), LP_NUM_THREADS=2".
  std::string gl_info() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::sim
