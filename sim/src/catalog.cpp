// Loading and validating the asset catalog (assets/catalog.yaml): every entry is checked against
// a fixed key set, value ranges and the files it names, and errors name file, entry and key.
#include "ttvla/sim/catalog.h"

#include <yaml-cpp/yaml.h>

#include <cstdlib>
#include <filesystem>
#include <set>
#include <sstream>
#include <stdexcept>

namespace fs = std::filesystem;

namespace ttvla::sim {

Eigen::Vector3d CollisionShape::half_extents_m() const {
  switch (kind) {
    case Kind::Box:
      return 0.5 * box_size_m;
    case Kind::Sphere:
      return Eigen::Vector3d::Constant(radius_m);
    case Kind::Cylinder:
    case Kind::Capsule: {
      const double along = kind == Kind::Cylinder ? 0.5 * length_m : 0.5 * length_m + radius_m;
      Eigen::Vector3d half = Eigen::Vector3d::Constant(radius_m);
      const int index = axis == 'x' ? 0 : axis == 'y' ? 1 : 2;
      half[index] = along;
      return half;
    }
  }
  return Eigen::Vector3d::Zero();
}

namespace {

// Where in the catalog a value comes from; every error message is built from one of these.
struct Where {
  std::string file;
  std::string entry;  // "objects[3] 'carrot'"
  int line = -1;      // 1-based, -1 when unknown

  // The same entry, located at `node` (errors point at the offending value's line).
  Where at(const YAML::Node& node) const {
    Where w = *this;
    const YAML::Mark mark = node.Mark();
    if (mark.line >= 0) w.line = mark.line + 1;
    return w;
  }

  [[noreturn]] void fail(const std::string& key, const std::string& problem) const {
    std::ostringstream out;
    out << file;
    if (line >= 0) out << ":" << line;
    out << ": " << entry;
    if (!key.empty()) out << ": key '" << key << "'";
    out << ": " << problem;
    throw std::runtime_error(out.str());
  }
};

int line_of(const YAML::Node& node) {
  const YAML::Mark mark = node.Mark();
  return mark.line >= 0 ? mark.line + 1 : -1;
}

void check_keys(const YAML::Node& map, const std::set<std::string>& allowed, const Where& where) {
  if (!map.IsMap()) where.fail("", "must be a mapping");
  for (const auto& item : map) {
    const std::string key = item.first.as<std::string>();
    if (!allowed.count(key)) {
      std::string known;
      for (const auto& k : allowed) known += (known.empty() ? "" : ", ") + k;
      Where at = where;
      at.line = line_of(item.first);
      at.fail(key, "unknown key (known: " + known + ")");
    }
  }
}

YAML::Node require(const YAML::Node& map, const std::string& key, const Where& where) {
  const YAML::Node value = map[key];
  if (!value) where.fail(key, "missing");
  return value;
}

template <typename T>
T scalar(const YAML::Node& node, const std::string& key, const char* type_name, const Where& where) {
  if (!node.IsScalar()) where.fail(key, std::string("must be a ") + type_name);
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    where.fail(key, std::string("must be a ") + type_name + " (got '" + node.Scalar() + "')");
  }
}

std::string string_value(const YAML::Node& map, const std::string& key, const Where& where) {
  const YAML::Node node = require(map, key, where);
  const std::string value = scalar<std::string>(node, key, "string", where.at(node));
  if (value.empty()) where.at(node).fail(key, "must not be empty");
  return value;
}

double number(const YAML::Node& map, const std::string& key, const Where& where) {
  const YAML::Node node = require(map, key, where);
  return scalar<double>(node, key, "number", where.at(node));
}

double positive(const YAML::Node& map, const std::string& key, const Where& where) {
  const double value = number(map, key, where);
  if (!(value > 0.0)) where.at(map[key]).fail(key, "must be > 0 (got " + std::to_string(value) + ")");
  return value;
}

// Resolves a path relative to the catalog's folder and checks that the file exists.
std::string existing_file(const YAML::Node& map, const std::string& key, const fs::path& base,
                          const Where& where) {
  const std::string relative = string_value(map, key, where);
  fs::path path = fs::path(relative);
  if (path.is_relative()) path = base / path;
  path = path.lexically_normal();
  std::error_code error;
  if (!fs::is_regular_file(path, error)) where.at(map[key]).fail(key, "file not found: " + path.string());
  return path.string();
}

std::string snake_id(const YAML::Node& map, const Where& where) {
  const std::string id = string_value(map, "id", where);
  for (char c : id) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'))
      where.at(map["id"]).fail("id", "must be snake_case ([a-z0-9_]), got '" + id + "'");
  }
  return id;
}

AssetSet asset_set(const YAML::Node& map, const Where& where) {
  const std::string value = string_value(map, "set", where);
  if (value == "training") return AssetSet::Training;
  if (value == "unseen") return AssetSet::Unseen;
  where.at(map["set"]).fail("set", "must be 'training' or 'unseen' (got '" + value + "')");
}

Eigen::Vector3f color_value(const YAML::Node& node, const Where& entry) {
  const Where where = entry.at(node);
  if (!node.IsSequence() || node.size() != 3) where.fail("color", "must be [r, g, b] in 0..1");
  Eigen::Vector3f rgb;
  for (int i = 0; i < 3; ++i) {
    const double c = scalar<double>(node[i], "color", "number", where);
    if (c < 0.0 || c > 1.0) where.fail("color", "components must be in 0..1 (got " + std::to_string(c) + ")");
    rgb[i] = static_cast<float>(c);
  }
  return rgb;
}

CollisionShape shape_value(const YAML::Node& node, const Where& parent) {
  Where where = parent;
  where.entry += ": shape";
  where.line = line_of(node);
  if (!node.IsMap()) where.fail("", "must be a mapping with 'kind'");
  const std::string kind = string_value(node, "kind", where);
  CollisionShape shape;
  auto read_axis = [&]() {
    if (!node["axis"]) return 'z';
    const std::string axis = scalar<std::string>(node["axis"], "axis", "string", where);
    if (axis != "x" && axis != "y" && axis != "z") where.at(node["axis"]).fail("axis", "must be x, y or z (got '" + axis + "')");
    return axis[0];
  };
  if (kind == "box") {
    check_keys(node, {"kind", "size_m"}, where);
    const YAML::Node size = require(node, "size_m", where);
    if (!size.IsSequence() || size.size() != 3) where.fail("size_m", "must be [x, y, z] in metres");
    shape.kind = CollisionShape::Kind::Box;
    for (int i = 0; i < 3; ++i) {
      shape.box_size_m[i] = scalar<double>(size[i], "size_m", "number", where);
      if (!(shape.box_size_m[i] > 0.0)) where.fail("size_m", "extents must be > 0");
    }
  } else if (kind == "sphere") {
    check_keys(node, {"kind", "radius_m"}, where);
    shape.kind = CollisionShape::Kind::Sphere;
    shape.radius_m = positive(node, "radius_m", where);
  } else if (kind == "cylinder" || kind == "capsule") {
    check_keys(node, {"kind", "radius_m", "length_m", "axis"}, where);
    shape.kind = kind == "cylinder" ? CollisionShape::Kind::Cylinder : CollisionShape::Kind::Capsule;
    shape.radius_m = positive(node, "radius_m", where);
    shape.length_m = positive(node, "length_m", where);
    shape.axis = read_axis();
  } else {
    where.at(node["kind"]).fail("kind", "unknown shape kind '" + kind + "' (known: box, cylinder, sphere, capsule)");
  }
  return shape;
}

// Fields common to objects and receptacles.
template <typename Spec>
void read_visual(const YAML::Node& map, const fs::path& base, const Where& where, Spec* spec) {
  spec->id = snake_id(map, where);
  if (map["display_name"]) {
    spec->display_name = string_value(map, "display_name", where);
  } else {
    spec->display_name = spec->id;
    for (char& c : spec->display_name) c = c == '_' ? ' ' : c;
  }
  spec->set = asset_set(map, where);
  spec->mesh_path = existing_file(map, "mesh", base, where);
  if (map["scale"]) spec->mesh_scale = positive(map, "scale", where);
  if (!map["color"] && !map["texture"]) where.fail("color", "an entry needs a color, a texture or both");
  if (map["color"]) spec->color_rgb = color_value(map["color"], where);
  if (map["texture"]) spec->texture_path = existing_file(map, "texture", base, where);
  if (map["friction"]) {
    spec->friction = number(map, "friction", where);
    if (spec->friction < 0.0) where.at(map["friction"]).fail("friction", "must be >= 0");
  }
  spec->shape = shape_value(require(map, "shape", where), where);
}

YAML::Node section(const YAML::Node& root, const std::string& key, const std::string& file) {
  const YAML::Node node = root[key];
  if (!node) return YAML::Node(YAML::NodeType::Sequence);
  if (!node.IsSequence()) Where{file, "top level", line_of(node)}.fail(key, "must be a list");
  return node;
}

void unique(std::set<std::string>* seen, const std::string& id, const Where& where) {
  if (!seen->insert(id).second) where.fail("id", "duplicate id '" + id + "' (ids are unique within a section)");
}

Where entry_where(const std::string& file, const std::string& section_name, size_t index,
                  const YAML::Node& node) {
  std::string entry = section_name + "[" + std::to_string(index) + "]";
  if (node.IsMap() && node["id"] && node["id"].IsScalar()) entry += " '" + node["id"].Scalar() + "'";
  return Where{file, entry, line_of(node)};
}

template <typename Spec>
const Spec& find(const std::vector<Spec>& specs, const std::string& id, const char* what,
                 const std::string& file) {
  for (const auto& spec : specs)
    if (spec.id == id) return spec;
  std::string known;
  for (const auto& spec : specs) known += (known.empty() ? "" : ", ") + spec.id;
  throw std::runtime_error(std::string("unknown ") + what + " '" + id + "' in " + file + " (known: " + known + ")");
}

template <typename Spec>
std::vector<const Spec*> in_set(const std::vector<Spec>& specs, AssetSet set) {
  std::vector<const Spec*> out;
  for (const auto& spec : specs)
    if (spec.set == set) out.push_back(&spec);
  return out;
}

}  // namespace

const ObjectSpec& Catalog::object(const std::string& id) const { return find(objects, id, "object", path); }
const ReceptacleSpec& Catalog::receptacle(const std::string& id) const {
  return find(receptacles, id, "receptacle", path);
}
const TableSpec& Catalog::table(const std::string& id) const { return find(tables, id, "table", path); }

std::vector<const ObjectSpec*> Catalog::objects_in(AssetSet set) const { return in_set(objects, set); }
std::vector<const ReceptacleSpec*> Catalog::receptacles_in(AssetSet set) const {
  return in_set(receptacles, set);
}
std::vector<const TableSpec*> Catalog::tables_in(AssetSet set) const { return in_set(tables, set); }

Catalog load_catalog(const std::string& path) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) throw std::runtime_error(path + ": catalog file not found");
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(path + ":" + std::to_string(e.mark.line + 1) + ": malformed YAML: " + e.msg);
  }
  const fs::path base = fs::absolute(fs::path(path)).parent_path();
  check_keys(root, {"version", "objects", "receptacles", "tables", "overlay_textures"},
             Where{path, "top level", -1});
  if (root["version"]) {
    const int version = scalar<int>(root["version"], "version", "integer", Where{path, "top level", -1});
    if (version != 1) Where{path, "top level", -1}.fail("version", "unsupported catalog version " + std::to_string(version));
  }

  Catalog catalog;
  catalog.path = path;
  std::set<std::string> object_ids, receptacle_ids, table_ids, overlay_ids;

  const YAML::Node objects = section(root, "objects", path);
  for (size_t i = 0; i < objects.size(); ++i) {
    const Where where = entry_where(path, "objects", i, objects[i]);
    check_keys(objects[i],
               {"id", "display_name", "set", "mesh", "scale", "color", "texture", "mass_kg", "friction", "shape"},
               where);
    ObjectSpec spec;
    read_visual(objects[i], base, where, &spec);
    spec.mass_kg = positive(objects[i], "mass_kg", where);
    unique(&object_ids, spec.id, where);
    catalog.objects.push_back(std::move(spec));
  }

  const YAML::Node receptacles = section(root, "receptacles", path);
  for (size_t i = 0; i < receptacles.size(); ++i) {
    const Where where = entry_where(path, "receptacles", i, receptacles[i]);
    check_keys(receptacles[i],
               {"id", "display_name", "set", "mesh", "scale", "color", "texture", "friction", "shape"}, where);
    ReceptacleSpec spec;
    read_visual(receptacles[i], base, where, &spec);
    unique(&receptacle_ids, spec.id, where);
    catalog.receptacles.push_back(std::move(spec));
  }

  const YAML::Node tables = section(root, "tables", path);
  for (size_t i = 0; i < tables.size(); ++i) {
    const Where where = entry_where(path, "tables", i, tables[i]);
    check_keys(tables[i], {"id", "set", "texture"}, where);
    TableSpec spec;
    spec.id = snake_id(tables[i], where);
    spec.set = asset_set(tables[i], where);
    spec.texture_path = existing_file(tables[i], "texture", base, where);
    unique(&table_ids, spec.id, where);
    catalog.tables.push_back(std::move(spec));
  }

  const YAML::Node overlays = section(root, "overlay_textures", path);
  for (size_t i = 0; i < overlays.size(); ++i) {
    const Where where = entry_where(path, "overlay_textures", i, overlays[i]);
    check_keys(overlays[i], {"id", "texture"}, where);
    OverlayTextureSpec spec;
    spec.id = snake_id(overlays[i], where);
    spec.texture_path = existing_file(overlays[i], "texture", base, where);
    unique(&overlay_ids, spec.id, where);
    catalog.overlay_textures.push_back(std::move(spec));
  }

  return catalog;
}

std::string default_catalog_path() {
  const char* assets = std::getenv("TTVLA_ASSETS");
  if (assets != nullptr && assets[0] != '\0') return (fs::path(assets) / "catalog.yaml").string();
  return std::string(TTVLA_SOURCE_ASSETS_DIR) + "/catalog.yaml";
}

}  // namespace ttvla::sim
