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
  std::vector<float> normals;    // xyz per vertex
  std::vector<float> uvs;        // uv per vertex (0 when untextured)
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

struct Drawable {
  int mesh = -1;
  int texture = -1;  // -1: untextured, use color_rgb
  Eigen::Vector3f color_rgb = Eigen::Vector3f::Ones();
  Eigen::Isometry3d world_from_mesh = Eigen::Isometry3d::Identity();
  uint8_t segment_id = 0;  // written by the segmentation pass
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

class Renderer {
 public:
  // Creates an OSMesa GL 4.5 core context of width x height. Throws on failure.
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

  // Triangles drawn by the last render() (for benchmarks).
  size_t last_triangle_count() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ttvla::sim
