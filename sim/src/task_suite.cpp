// Loading the task suite (sim/tasks.yaml) and sampling one episode's scene from (task, seed).
#include "ttvla/sim/task_suite.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>

#include "ttvla/common/rng.h"

namespace ttvla::sim {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

// Free area used for the Obj. Rep. teleport: reachable and in view.
constexpr double kRepositionHalfX_m = 0.13;
constexpr double kRepositionHalfY_m = 0.16;
// Clearance between an object's footprint and a receptacle's rim at the start.
constexpr double kStartClearance_m = 0.015;
constexpr double kMinObjectSeparation_m = 0.07;
constexpr int kLayoutAttempts = 40000;

struct TaskFileError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

[[noreturn]] void fail(const std::string& file, const std::string& where, const std::string& what) {
  throw TaskFileError("task suite " + file + ": " + where + ": " + what);
}

AssetSet parse_set(const std::string& file, const std::string& where, const std::string& v) {
  if (v == "training") return AssetSet::Training;
  if (v == "unseen") return AssetSet::Unseen;
  fail(file, where, "expected 'training' or 'unseen', got '" + v + "'");
}

template <typename T>
T read_scalar(const std::string& file, const std::string& where, const YAML::Node& node) {
  try {
    return node.as<T>();
  } catch (const YAML::Exception&) {
    std::ostringstream got;
    got << node;
    fail(file, where, "cannot read '" + got.str() + "' as the expected type");
  }
}

// Applies the keys of `node` to `spec`; unknown keys are errors (typos must not pass silently).
void apply_keys(const std::string& file, const std::string& where, const YAML::Node& node,
                TaskSpec& spec) {
  if (!node.IsMap()) fail(file, where, "expected a mapping");
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    const YAML::Node& v = kv.second;
    const std::string at = where + "." + key;
    auto str = [&] { return read_scalar<std::string>(file, at, v); };
    auto num = [&] { return read_scalar<double>(file, at, v); };
    auto integer = [&] { return read_scalar<int>(file, at, v); };
    auto flag = [&] { return read_scalar<bool>(file, at, v); };
    auto list = [&] {
      if (!v.IsSequence()) fail(file, at, "expected a list of numbers");
      std::vector<double> out;
      for (const auto& e : v) out.push_back(read_scalar<double>(file, at, e));
      return out;
    };
    if (key == "id") spec.id = str();
    else if (key == "label") spec.label = str();
    else if (key == "group") spec.group = str();
    else if (key == "object_set") spec.object_set = parse_set(file, at, str());
    else if (key == "object_count") spec.object_count = integer();
    else if (key == "receptacle_set") spec.receptacle_set = parse_set(file, at, str());
    else if (key == "receptacle_count") spec.receptacle_count = integer();
    else if (key == "distractor_receptacle") spec.distractor_receptacle = flag();
    else if (key == "table_set") spec.table_set = parse_set(file, at, str());
    else if (key == "instructions") {
      const std::string s = str();
      if (s == "training") spec.instructions = InstructionSet::Training;
      else if (s == "unseen") spec.instructions = InstructionSet::Unseen;
      else fail(file, at, "expected 'training' or 'unseen', got '" + s + "'");
    } else if (key == "grid_half_extent_m") spec.grid_half_extent_m = num();
    else if (key == "grid_points") spec.grid_points = integer();
    else if (key == "ring_only") spec.ring_only = flag();
    else if (key == "object_yaws_deg") spec.object_yaws_deg = list();
    else if (key == "joint_offsets_rad") spec.joint_offsets_rad = list();
    else if (key == "wrist_offsets_rad") spec.wrist_offsets_rad = list();
    else if (key == "reposition_step") spec.reposition_step = integer();
    else if (key == "reposition_min_distance_m") spec.reposition_min_distance_m = num();
    else if (key == "reposition_min_receptacle_distance_m") spec.reposition_min_receptacle_distance_m = num();
    else if (key == "overlay") {
      const std::string s = str();
      if (s == "none") spec.overlay = OverlayMode::None;
      else if (s == "texture") spec.overlay = OverlayMode::Texture;
      else if (s == "noise") spec.overlay = OverlayMode::Noise;
      else fail(file, at, "expected none, texture or noise, got '" + s + "'");
    } else if (key == "overlay_alpha") spec.overlay_alpha = num();
    else if (key == "action_rotation_deg") spec.action_rotation_deg = num();
    else fail(file, at, "unknown key '" + key + "'");
  }
}

void validate(const std::string& file, const TaskSpec& t) {
  const std::string where = "task '" + t.id + "'";
  if (t.id.empty()) fail(file, "a task", "has no id");
  if (t.object_count < 1 || t.object_count > 3) fail(file, where, "object_count must be 1..3");
  if (t.receptacle_count < 1 || t.receptacle_count > 2) fail(file, where, "receptacle_count must be 1..2");
  if (t.grid_points < 2) fail(file, where, "grid_points must be >= 2");
  if (t.grid_half_extent_m <= 0 || t.grid_half_extent_m > 0.2) fail(file, where, "grid_half_extent_m must be in (0, 0.2]");
  if (t.object_yaws_deg.empty()) fail(file, where, "object_yaws_deg is empty");
  if (t.overlay_alpha < 0 || t.overlay_alpha > 1) fail(file, where, "overlay_alpha must be in [0, 1]");
  if (t.overlay != OverlayMode::None && t.overlay_alpha <= 0) fail(file, where, "an overlay needs overlay_alpha > 0");
  if (t.reposition_step == 0 || t.reposition_step < -1) fail(file, where, "reposition_step must be -1 or >= 1");
  if (!(std::abs(t.action_rotation_deg) <= 180)) fail(file, where, "action_rotation_deg must be in [-180, 180]");
}

// Radius of the smallest circle about the asset's centre that holds its footprint (a box's
// corners reach hypot(hx, hy); discs and spheres are round).
double footprint_radius(const CollisionShape& s) {
  const Eigen::Vector3d h = s.half_extents_m();
  const bool round = s.kind == CollisionShape::Kind::Sphere ||
                     (s.kind == CollisionShape::Kind::Cylinder && s.axis == 'z');
  return round ? std::max(h.x(), h.y()) : std::hypot(h.x(), h.y());
}

// Distance from point p to an object's footprint rectangle (half extents h, yaw) centred at c.
double distance_to_footprint(const Eigen::Vector2d& p, const Eigen::Vector2d& c, double yaw,
                             const Eigen::Vector3d& h) {
  const Eigen::Vector2d d = p - c;
  const double cy = std::cos(yaw), sy = std::sin(yaw);
  const Eigen::Vector2d local(cy * d.x() + sy * d.y(), -sy * d.x() + cy * d.y());
  const double ex = std::max(0.0, std::abs(local.x()) - h.x());
  const double ey = std::max(0.0, std::abs(local.y()) - h.y());
  return std::hypot(ex, ey);
}

// Conservative distance between two yawed footprints: centre distance minus both bounding radii.
double footprint_gap(const PlacedAsset& a, const Eigen::Vector3d& ha, const PlacedAsset& b,
                     const Eigen::Vector3d& hb) {
  const double pa = distance_to_footprint({b.x_m, b.y_m}, {a.x_m, a.y_m}, a.yaw_rad, ha);
  const double rb = std::hypot(hb.x(), hb.y());
  return pa - rb;
}

template <typename T>
const T& pick(Rng& rng, const std::vector<const T*>& items) {
  return *items[rng.below(static_cast<uint32_t>(items.size()))];
}

}  // namespace

std::string TaskSuite::default_path() {
  if (const char* env = std::getenv("TTVLA_TASKS")) return env;
  return std::string(TTVLA_SOURCE_SIM_DIR) + "/tasks.yaml";
}

TaskSuite TaskSuite::load(const std::string& path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw TaskFileError("task suite " + path + ": cannot open the file");
  } catch (const YAML::ParserException& e) {
    throw TaskFileError("task suite " + path + ": YAML error at line " + std::to_string(e.mark.line + 1) +
                        ", column " + std::to_string(e.mark.column + 1) + ": " + e.msg);
  }
  if (!root.IsMap()) fail(path, "top level", "expected a mapping");
  if (!root["format"] || root["format"].as<std::string>() != "ttvla-tasks/1")
    fail(path, "format", "expected 'ttvla-tasks/1'");
  for (const auto& kv : root) {
    const std::string key = kv.first.as<std::string>();
    if (key != "format" && key != "instructions" && key != "defaults" && key != "tasks" && key != "suites")
      fail(path, "top level", "unknown key '" + key + "'");
  }

  TaskSuite suite;
  suite.path_ = path;
  const YAML::Node instr = root["instructions"];
  if (!instr || !instr["training"] || !instr["unseen"])
    fail(path, "instructions", "needs 'training' and 'unseen' lists");
  for (const auto& t : instr["training"]) suite.training_templates_.push_back(t.as<std::string>());
  for (const auto& t : instr["unseen"]) suite.unseen_templates_.push_back(t.as<std::string>());
  for (const auto* list : {&suite.training_templates_, &suite.unseen_templates_})
    for (const auto& t : *list)
      if (t.find("$O") == std::string::npos || t.find("$R") == std::string::npos)
        fail(path, "instructions", "template '" + t + "' must contain $O and $R");

  TaskSpec defaults;
  if (root["defaults"]) apply_keys(path, "defaults", root["defaults"], defaults);
  if (!root["tasks"] || !root["tasks"].IsSequence()) fail(path, "tasks", "expected a list");
  std::set<std::string> ids;
  int index = 0;
  for (const auto& node : root["tasks"]) {
    TaskSpec spec = defaults;
    apply_keys(path, "tasks[" + std::to_string(index++) + "]", node, spec);
    validate(path, spec);
    if (!ids.insert(spec.id).second) fail(path, "task '" + spec.id + "'", "duplicate id");
    suite.tasks_.push_back(spec);
  }
  if (root["suites"]) {
    for (const auto& kv : root["suites"]) {
      const std::string name = kv.first.as<std::string>();
      std::vector<std::string> members;
      for (const auto& m : kv.second) {
        const std::string id = m.as<std::string>();
        if (!ids.count(id)) fail(path, "suites." + name, "unknown task '" + id + "'");
        members.push_back(id);
      }
      suite.suites_[name] = members;
    }
  }
  return suite;
}

const TaskSpec& TaskSuite::task(const std::string& id) const {
  for (const auto& t : tasks_)
    if (t.id == id) return t;
  std::string known;
  for (const auto& t : tasks_) known += (known.empty() ? "" : ", ") + t.id;
  throw std::runtime_error("unknown task '" + id + "' (known tasks: " + known + ")");
}

std::vector<std::string> TaskSuite::resolve_suite(const std::string& suite) const {
  if (auto it = suites_.find(suite); it != suites_.end()) return it->second;
  for (const auto& t : tasks_)
    if (t.id == suite) return {suite};
  std::string known;
  for (const auto& [name, _] : suites_) known += (known.empty() ? "" : ", ") + name;
  throw std::runtime_error("unknown suite '" + suite + "' (suites: " + known + "; or a task id)");
}

std::string fill_template(const std::string& templ, const std::string& object_name,
                          const std::string& receptacle_name) {
  std::string out;
  for (size_t i = 0; i < templ.size(); ++i) {
    if (templ[i] == '$' && i + 1 < templ.size() && (templ[i + 1] == 'O' || templ[i + 1] == 'R')) {
      out += templ[i + 1] == 'O' ? object_name : receptacle_name;
      ++i;
    } else {
      out += templ[i];
    }
  }
  return out;
}

EpisodeSetup TaskSuite::sample(const TaskSpec& task, const Catalog& catalog, uint64_t seed) const {
  // Independent streams per concern, so that changing one randomisation leaves the others alone.
  Rng root(seed);
  Rng asset_rng = root.fork(1);
  Rng layout_rng = root.fork(2);
  Rng robot_rng = root.fork(3);
  Rng visual_rng = root.fork(4);
  Rng text_rng = root.fork(5);

  EpisodeSetup setup;
  setup.task_id = task.id;
  setup.seed = seed;
  setup.table_id = pick(asset_rng, catalog.tables_in(task.table_set)).id;

  // Objects: distinct, from the task's set.
  auto objects = catalog.objects_in(task.object_set);
  if (static_cast<int>(objects.size()) < task.object_count)
    throw std::runtime_error("task '" + task.id + "': the catalog has too few objects in its set");
  asset_rng.shuffle(objects);
  std::vector<const ObjectSpec*> chosen_objects(objects.begin(), objects.begin() + task.object_count);

  // Receptacles: the target first, then a second named one (M Recep.) or a distractor.
  std::vector<const ReceptacleSpec*> chosen_receptacles;
  auto target_pool = catalog.receptacles_in(task.receptacle_set);
  asset_rng.shuffle(target_pool);
  const int target_pool_need = task.receptacle_count;
  if (static_cast<int>(target_pool.size()) < target_pool_need)
    throw std::runtime_error("task '" + task.id + "': the catalog has too few receptacles in its set");
  chosen_receptacles.assign(target_pool.begin(), target_pool.begin() + target_pool_need);
  if (task.distractor_receptacle) {
    auto distractors = catalog.receptacles_in(AssetSet::Unseen);
    distractors.erase(std::remove(distractors.begin(), distractors.end(), chosen_receptacles[0]),
                      distractors.end());
    if (distractors.empty()) throw std::runtime_error("task '" + task.id + "': no distractor receptacle");
    chosen_receptacles.push_back(&pick(asset_rng, distractors));
  }

  // Grid of candidate positions.
  std::vector<Eigen::Vector2d> grid;
  const int n = task.grid_points;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      if (task.ring_only && i != 0 && j != 0 && i != n - 1 && j != n - 1) continue;
      const double step = 2.0 * task.grid_half_extent_m / (n - 1);
      grid.emplace_back(-task.grid_half_extent_m + i * step, -task.grid_half_extent_m + j * step);
    }

  // Rejection sampling of the whole layout: receptacles apart, objects off receptacles and apart.
  bool placed = false;
  for (int attempt = 0; attempt < kLayoutAttempts && !placed; ++attempt) {
    std::vector<PlacedAsset> recs, objs;
    bool ok = true;
    for (const auto* r : chosen_receptacles) {
      const Eigen::Vector2d p = grid[layout_rng.below(static_cast<uint32_t>(grid.size()))];
      PlacedAsset a{r->id, p.x(), p.y(), 0.0};
      for (size_t k = 0; k < recs.size() && ok; ++k) {
        const double need = footprint_radius(r->shape) +
                            footprint_radius(chosen_receptacles[k]->shape) + 0.01;
        ok = std::hypot(a.x_m - recs[k].x_m, a.y_m - recs[k].y_m) >= need;
      }
      recs.push_back(a);
    }
    for (size_t o = 0; o < chosen_objects.size() && ok; ++o) {
      const Eigen::Vector2d p = grid[layout_rng.below(static_cast<uint32_t>(grid.size()))];
      const double yaw =
          task.object_yaws_deg[layout_rng.below(static_cast<uint32_t>(task.object_yaws_deg.size()))] * kDegToRad;
      PlacedAsset a{chosen_objects[o]->id, p.x(), p.y(), yaw};
      const Eigen::Vector3d h = chosen_objects[o]->shape.half_extents_m();
      for (size_t k = 0; k < recs.size() && ok; ++k)
        ok = distance_to_footprint({recs[k].x_m, recs[k].y_m}, p, yaw, h) >=
             footprint_radius(chosen_receptacles[k]->shape) + kStartClearance_m;
      for (size_t k = 0; k < objs.size() && ok; ++k)
        ok = std::hypot(a.x_m - objs[k].x_m, a.y_m - objs[k].y_m) >= kMinObjectSeparation_m &&
             footprint_gap(objs[k], chosen_objects[k]->shape.half_extents_m(), a, h) >= 0.01;
      objs.push_back(a);
    }
    if (ok) {
      setup.receptacles = recs;
      setup.objects = objs;
      placed = true;
    }
  }
  if (!placed) throw std::runtime_error("task '" + task.id + "': no valid layout found for seed " + std::to_string(seed));

  // Robot Pose: offsets on the arm joints, wrist offsets on the wrist rotation.
  if (!task.joint_offsets_rad.empty())
    for (int j = 0; j < kJointCount - 1; ++j)
      setup.joint_offsets_rad[j] =
          task.joint_offsets_rad[robot_rng.below(static_cast<uint32_t>(task.joint_offsets_rad.size()))];
  if (!task.wrist_offsets_rad.empty())
    setup.joint_offsets_rad[kJointCount - 1] =
        task.wrist_offsets_rad[robot_rng.below(static_cast<uint32_t>(task.wrist_offsets_rad.size()))];

  // Obj. Rep.: a far place at reposition_step: its centre at least reposition_min_distance_m from
  // where the object was and reposition_min_receptacle_distance_m from every receptacle's rim,
  // its footprint clear of them. Candidates on a 1 cm lattice of the free area; one drawn
  // uniformly among the valid ones, so a valid place is always found when one exists.
  if (task.reposition_step > 0) {
    const auto& target = setup.objects[0];
    const Eigen::Vector3d h = chosen_objects[0]->shape.half_extents_m();
    const double yaw =
        task.object_yaws_deg[layout_rng.below(static_cast<uint32_t>(task.object_yaws_deg.size()))] * kDegToRad;
    std::vector<Eigen::Vector2d> valid;
    for (double x = -kRepositionHalfX_m; x <= kRepositionHalfX_m + 1e-9; x += 0.01)
      for (double y = -kRepositionHalfY_m; y <= kRepositionHalfY_m + 1e-9; y += 0.01) {
        bool ok = std::hypot(x - target.x_m, y - target.y_m) >= task.reposition_min_distance_m;
        for (size_t k = 0; k < setup.receptacles.size() && ok; ++k) {
          const Eigen::Vector2d r(setup.receptacles[k].x_m, setup.receptacles[k].y_m);
          const double rim = footprint_radius(chosen_receptacles[k]->shape);
          ok = (Eigen::Vector2d(x, y) - r).norm() >= rim + task.reposition_min_receptacle_distance_m &&
               distance_to_footprint(r, {x, y}, yaw, h) >= rim + kStartClearance_m;
        }
        for (size_t k = 1; k < setup.objects.size() && ok; ++k)
          ok = std::hypot(x - setup.objects[k].x_m, y - setup.objects[k].y_m) >= kMinObjectSeparation_m;
        if (ok) valid.emplace_back(x, y);
      }
    if (valid.empty())
      throw std::runtime_error("task '" + task.id + "': no reposition target for seed " + std::to_string(seed));
    const Eigen::Vector2d p = valid[layout_rng.below(static_cast<uint32_t>(valid.size()))];
    setup.reposition_to = {target.id, p.x(), p.y(), yaw};
    setup.reposition_step = task.reposition_step;
  }

  setup.overlay = task.overlay;
  setup.overlay_alpha = task.overlay_alpha;
  if (task.overlay != OverlayMode::None) {
    if (catalog.overlay_textures.empty()) throw std::runtime_error("task '" + task.id + "': the catalog has no overlay textures");
    setup.overlay_texture_id =
        catalog.overlay_textures[visual_rng.below(static_cast<uint32_t>(catalog.overlay_textures.size()))].id;
  }

  const auto& templates = task.instructions == InstructionSet::Training ? training_templates_ : unseen_templates_;
  const std::string& templ = templates[text_rng.below(static_cast<uint32_t>(templates.size()))];
  setup.instruction = fill_template(templ, chosen_objects[0]->display_name, chosen_receptacles[0]->display_name);
  return setup;
}

}  // namespace ttvla::sim
