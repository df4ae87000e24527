// Mesh data for the renderer: files loaded through assimp and primitive meshes (boxes,
// cylinders, spheres, capsules) built to the CollisionShape conventions, so that what is drawn
// for a robot link or a fallback asset is exactly what the physics collides with.
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <assimp/Importer.hpp>
#include <cmath>
#include <stdexcept>

#include "ttvla/sim/renderer.h"

namespace ttvla::sim {

namespace {

// Appends vertices and triangles to a MeshData.
class MeshBuilder {
 public:
  explicit MeshBuilder(MeshData* mesh) : mesh_(mesh) {}

  uint32_t vertex(const Eigen::Vector3d& p, const Eigen::Vector3d& n, double u, double v) {
    const uint32_t index = static_cast<uint32_t>(mesh_->vertex_count());
    for (int i = 0; i < 3; ++i) mesh_->positions.push_back(static_cast<float>(p[i]));
    const Eigen::Vector3d unit = n.normalized();
    for (int i = 0; i < 3; ++i) mesh_->normals.push_back(static_cast<float>(unit[i]));
    mesh_->uvs.push_back(static_cast<float>(u));
    mesh_->uvs.push_back(static_cast<float>(v));
    return index;
  }
  void triangle(uint32_t a, uint32_t b, uint32_t c) {
    mesh_->indices.insert(mesh_->indices.end(), {a, b, c});
  }
  // Counter-clockwise quad a-b-c-d seen from outside.
  void quad(uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
    triangle(a, b, c);
    triangle(a, c, d);
  }

 private:
  MeshData* mesh_;
};

// A cyclic permutation of the axes (a rotation) taking the local z of a primitive built along z
// to `axis`.
Eigen::Vector3d along_axis(const Eigen::Vector3d& p, char axis) {
  if (axis == 'x') return {p.z(), p.x(), p.y()};
  if (axis == 'y') return {p.y(), p.z(), p.x()};
  return p;
}

void add_box(const Eigen::Vector3d& size_m, double uv_tile_m, MeshBuilder* out) {
  const Eigen::Vector3d h = 0.5 * size_m;
  // Each face: outward normal and two in-plane axes (u, v) with u x v = normal.
  struct Face {
    Eigen::Vector3d n, u, v;
  };
  const Face faces[6] = {
      {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}},  {{-1, 0, 0}, {0, -1, 0}, {0, 0, 1}},
      {{0, 1, 0}, {-1, 0, 0}, {0, 0, 1}}, {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}},
      {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}},  {{0, 0, -1}, {1, 0, 0}, {0, -1, 0}},
  };
  for (const Face& f : faces) {
    const Eigen::Vector3d centre = f.n.cwiseProduct(h);
    const double hu = f.u.cwiseAbs().dot(h), hv = f.v.cwiseAbs().dot(h);
    uint32_t corner[4];
    const double su[4] = {-1, 1, 1, -1}, sv[4] = {-1, -1, 1, 1};
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d p = centre + su[k] * hu * f.u + sv[k] * hv * f.v;
      // Tiled: texture coordinates in metres / tile (the texture repeats every uv_tile_m);
      // otherwise each face shows the whole texture once.
      const double tu = uv_tile_m > 0 ? p.dot(f.u) / uv_tile_m : 0.5 * (su[k] + 1);
      const double tv = uv_tile_m > 0 ? p.dot(f.v) / uv_tile_m : 0.5 * (sv[k] + 1);
      corner[k] = out->vertex(p, f.n, tu, tv);
    }
    out->quad(corner[0], corner[1], corner[2], corner[3]);
  }
}

// A surface of revolution about local z: profile points (radius, z) from bottom to top, with
// per-point outward profile normals (nr, nz); built along z and rotated to `axis`.
void add_revolution(const std::vector<Eigen::Vector2d>& profile, const std::vector<Eigen::Vector2d>& normals,
                    int segments, char axis, MeshBuilder* out) {
  const size_t rows = profile.size();
  std::vector<uint32_t> first(rows);
  for (size_t r = 0; r < rows; ++r) {
    first[r] = static_cast<uint32_t>(-1);
    for (int s = 0; s <= segments; ++s) {
      const double a = 2.0 * M_PI * s / segments;
      const double c = std::cos(a), sn = std::sin(a);
      const Eigen::Vector3d p(profile[r].x() * c, profile[r].x() * sn, profile[r].y());
      const Eigen::Vector3d n(normals[r].x() * c, normals[r].x() * sn, normals[r].y());
      const uint32_t index = out->vertex(along_axis(p, axis), along_axis(n, axis), double(s) / segments,
                                         double(r) / double(rows - 1));
      if (s == 0) first[r] = index;
    }
  }
  for (size_t r = 0; r + 1 < rows; ++r) {
    for (int s = 0; s < segments; ++s) {
      const uint32_t a = first[r] + s, b = first[r] + s + 1;
      const uint32_t c = first[r + 1] + s + 1, d = first[r + 1] + s;
      out->quad(a, b, c, d);
    }
  }
}

// A flat disc cap at height z about local z (normal +z when `up`, else -z).
void add_cap(double radius_m, double z_m, bool up, int segments, char axis, MeshBuilder* out) {
  const Eigen::Vector3d n(0, 0, up ? 1 : -1);
  const uint32_t centre = out->vertex(along_axis({0, 0, z_m}, axis), along_axis(n, axis), 0.5, 0.5);
  std::vector<uint32_t> ring;
  for (int s = 0; s <= segments; ++s) {
    const double a = 2.0 * M_PI * s / segments;
    const Eigen::Vector3d p(radius_m * std::cos(a), radius_m * std::sin(a), z_m);
    ring.push_back(out->vertex(along_axis(p, axis), along_axis(n, axis), 0.5 + 0.5 * std::cos(a),
                               0.5 + 0.5 * std::sin(a)));
  }
  for (int s = 0; s < segments; ++s) {
    if (up)
      out->triangle(centre, ring[s], ring[s + 1]);
    else
      out->triangle(centre, ring[s + 1], ring[s]);
  }
}

// Quarter-circle rows of a hemisphere of radius r centred at z = centre_z, pointing up or down,
// appended to a revolution profile (equator excluded when `skip_equator`).
void hemisphere_profile(double r, double centre_z, bool up, int rings, std::vector<Eigen::Vector2d>* profile,
                        std::vector<Eigen::Vector2d>* normals) {
  for (int i = 0; i <= rings; ++i) {
    // From the pole to the equator for the bottom half, from the equator to the pole for the top.
    const double t = up ? double(i) / rings : 1.0 - double(i) / rings;
    const double polar = 0.5 * M_PI * t;  // 0 at the equator, pi/2 at the pole
    const Eigen::Vector2d n(std::cos(polar), up ? std::sin(polar) : -std::sin(polar));
    profile->push_back({r * n.x(), centre_z + r * n.y()});
    normals->push_back(n);
  }
}

}  // namespace

MeshData make_primitive_mesh(const CollisionShape& shape, int segments, double uv_tile_m) {
  if (segments < 3) throw std::invalid_argument("make_primitive_mesh: segments must be >= 3");
  MeshData mesh;
  MeshBuilder out(&mesh);
  const int rings = std::max(2, segments / 4);
  switch (shape.kind) {
    case CollisionShape::Kind::Box:
      add_box(shape.box_size_m, uv_tile_m, &out);
      break;
    case CollisionShape::Kind::Cylinder: {
      const double r = shape.radius_m, h = 0.5 * shape.length_m;
      add_revolution({{r, -h}, {r, h}}, {{1, 0}, {1, 0}}, segments, shape.axis, &out);
      add_cap(r, h, true, segments, shape.axis, &out);
      add_cap(r, -h, false, segments, shape.axis, &out);
      break;
    }
    case CollisionShape::Kind::Sphere: {
      std::vector<Eigen::Vector2d> profile, normals;
      hemisphere_profile(shape.radius_m, 0.0, false, rings, &profile, &normals);
      profile.pop_back();
      normals.pop_back();  // the equator row is shared with the top half
      hemisphere_profile(shape.radius_m, 0.0, true, rings, &profile, &normals);
      add_revolution(profile, normals, segments, 'z', &out);
      break;
    }
    case CollisionShape::Kind::Capsule: {
      std::vector<Eigen::Vector2d> profile, normals;
      const double h = 0.5 * shape.length_m;
      hemisphere_profile(shape.radius_m, -h, false, rings, &profile, &normals);
      hemisphere_profile(shape.radius_m, h, true, rings, &profile, &normals);
      add_revolution(profile, normals, segments, shape.axis, &out);
      break;
    }
  }
  return mesh;
}

MeshData load_mesh(const std::string& path, double scale) {
  Assimp::Importer importer;
  // Hard edges (box corners, cylinder rims) stay hard when a file has no normals.
  importer.SetPropertyFloat(AI_CONFIG_PP_GSN_MAX_SMOOTHING_ANGLE, 80.0f);
  const aiScene* scene = importer.ReadFile(
      path, aiProcess_Triangulate | aiProcess_GenSmoothNormals | aiProcess_JoinIdenticalVertices);
  if (scene == nullptr || scene->mRootNode == nullptr)
    throw std::runtime_error("load_mesh: cannot load '" + path + "': " + importer.GetErrorString());

  MeshData out;
  // Node transforms are baked in; all meshes are merged (materials are ignored: the catalog gives
  // colour and texture, and assimp's OBJ importer adds a default material anyway).
  struct Item {
    const aiNode* node;
    aiMatrix4x4 transform;
  };
  std::vector<Item> stack{{scene->mRootNode, scene->mRootNode->mTransformation}};
  while (!stack.empty()) {
    const Item item = stack.back();
    stack.pop_back();
    aiMatrix3x3 normal_matrix(item.transform);
    normal_matrix.Inverse().Transpose();
    for (unsigned m = 0; m < item.node->mNumMeshes; ++m) {
      const aiMesh* mesh = scene->mMeshes[item.node->mMeshes[m]];
      const uint32_t base = static_cast<uint32_t>(out.vertex_count());
      for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
        const aiVector3D p = item.transform * mesh->mVertices[v];
        out.positions.insert(out.positions.end(), {float(p.x * scale), float(p.y * scale), float(p.z * scale)});
        aiVector3D n = mesh->HasNormals() ? normal_matrix * mesh->mNormals[v] : aiVector3D(0, 0, 1);
        n.Normalize();
        out.normals.insert(out.normals.end(), {n.x, n.y, n.z});
        const bool has_uv = mesh->HasTextureCoords(0);
        out.uvs.push_back(has_uv ? mesh->mTextureCoords[0][v].x : 0.0f);
        out.uvs.push_back(has_uv ? mesh->mTextureCoords[0][v].y : 0.0f);
      }
      for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
        const aiFace& face = mesh->mFaces[f];
        if (face.mNumIndices != 3) continue;  // points and lines are not drawn
        for (int k = 0; k < 3; ++k) out.indices.push_back(base + face.mIndices[k]);
      }
    }
    for (unsigned c = 0; c < item.node->mNumChildren; ++c) {
      const aiNode* child = item.node->mChildren[c];
      stack.push_back({child, item.transform * child->mTransformation});
    }
  }
  if (out.indices.empty()) throw std::runtime_error("load_mesh: '" + path + "' has no triangles");
  return out;
}

}  // namespace ttvla::sim
