// The asset catalog: objects, receptacles, tables and overlay textures as data.
//
// A catalog is a YAML file (assets/catalog.yaml) naming, for every asset, its mesh (OBJ/STL/glTF,
// loaded through assimp) or texture (PNG, loaded through OpenCV) relative to the catalog file, and
// its physical description. Users add an object by adding an entry; no code changes.
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

namespace ttvla::sim {

// Collision primitive in the asset's local frame. The local frame's origin is the centre of the
// primitive; the asset rests with its local z up. Cylinders and capsules lie along `axis`.
struct CollisionShape {
  enum class Kind { Box, Cylinder, Sphere, Capsule };
  Kind kind = Kind::Box;
  Eigen::Vector3d box_size_m = Eigen::Vector3d::Zero();  // Box: full extents x, y, z
  double radius_m = 0.0;                                  // Cylinder, Sphere, Capsule
  double length_m = 0.0;  // Cylinder: full length; Capsule: length of the cylindrical part
  char axis = 'z';        // Cylinder, Capsule: 'x', 'y' or 'z'

  // Half extents of the primitive's axis-aligned bounding box in the local frame.
  Eigen::Vector3d half_extents_m() const;
};

enum class AssetSet { Training, Unseen };

struct ObjectSpec {
  std::string id;            // "carrot", "kitchen_shovel"
  std::string display_name;  // "carrot", "kitchen shovel": what instructions say
  AssetSet set = AssetSet::Training;
  std::string mesh_path;     // absolute after loading
  double mesh_scale = 1.0;
  Eigen::Vector3f color_rgb = Eigen::Vector3f::Ones();  // used when there is no texture
  std::string texture_path;  // optional, absolute after loading
  double mass_kg = 0.1;
  double friction = 1.5;
  CollisionShape shape;
};

struct ReceptacleSpec {
  std::string id;            // "yellow_plate", "frying_pan"
  std::string display_name;  // "yellow plate"
  AssetSet set = AssetSet::Training;
  std::string mesh_path;
  double mesh_scale = 1.0;
  Eigen::Vector3f color_rgb = Eigen::Vector3f::Ones();
  std::string texture_path;
  double friction = 1.0;
  CollisionShape shape;  // usually a thin box or cylinder; its top is the placing surface
};

struct TableSpec {
  std::string id;  // "wood_oak", "glass"
  AssetSet set = AssetSet::Training;
  std::string texture_path;
};

struct OverlayTextureSpec {
  std::string id;
  std::string texture_path;
};

struct Catalog {
  std::string path;  // the catalog file it was loaded from
  std::vector<ObjectSpec> objects;
  std::vector<ReceptacleSpec> receptacles;
  std::vector<TableSpec> tables;
  std::vector<OverlayTextureSpec> overlay_textures;

  // Throws std::runtime_error naming the id and the known ids when absent.
  const ObjectSpec& object(const std::string& id) const;
  const ReceptacleSpec& receptacle(const std::string& id) const;
  const TableSpec& table(const std::string& id) const;

  std::vector<const ObjectSpec*> objects_in(AssetSet set) const;
  std::vector<const ReceptacleSpec*> receptacles_in(AssetSet set) const;
  std::vector<const TableSpec*> tables_in(AssetSet set) const;
};

// Loads and validates a catalog. Errors (std::runtime_error) name the file, the entry, the key
// and the problem: unknown keys, missing files, non-positive masses, unknown shape kinds, ...
Catalog load_catalog(const std::string& path);

// The catalog shipped with ttvla: $TTVLA_ASSETS/catalog.yaml, else the source tree's assets/.
std::string default_catalog_path();

}  // namespace ttvla::sim
