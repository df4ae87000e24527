// ttvla-physics-trials: randomized pick-and-place episodes of the scripted expert on the physics
// alone (no renderer, no DDS). Prints the success rate per object family (or catalog object) and
// condition, and the physics speed in substeps per second.
//
//   ttvla-physics-trials [--episodes N] [--seed S] [--conditions base,robot_pose,teleport,mobj,multi,ring]
//                        [--catalog PATH] [--horizon STEPS] [--verbose] [--only IDS] [--trace EPISODE]
//                        [--no-obstacles]
//
// Conditions (the task suite's execution and semantics tasks, physics side): base (training
// layout), robot_pose (joint offsets), teleport (Obj. Rep.), mobj (a second object), multi (a
// second object and a second receptacle on the 8 x 8 grid), ring (Obj. Pos.: border ring, unseen
// yaws).
//
// Layouts follow the task suite's rules (sim/tasks.yaml, sim/README.md): a 6 x 6 grid at
// 3 cm pitch (8 x 8 over +-10.5 cm with two receptacles or the ring), objects >= 7 cm apart and
// clear of receptacle rims, yaws {0, 45, 90, 135} deg; Obj. Rep. teleports at step 5. Success is
// PhysicsWorld::object_placed_on at the final step (the cell's test).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "ttvla/common/hash.h"
#include "ttvla/common/rng.h"
#include "ttvla/sim/catalog.h"
#include "ttvla/sim/expert.h"
#include "ttvla/sim/physics.h"

namespace {

using namespace ttvla::sim;
using ttvla::Rng;

constexpr double kMinSeparationM = 0.07;
constexpr int kTeleportStep = 5;

struct Options {
  int episodes = 50;
  uint64_t seed = 1;
  std::vector<std::string> conditions = {"base", "robot_pose", "teleport", "mobj", "multi", "ring"};
  std::string catalog;
  int horizon = kDefaultHorizonSteps;
  bool verbose = false;
  int trace_episode = -1;  // print every step of this episode index (with --families / one condition)
  std::vector<std::string> only;  // restrict to these object families / catalog ids
  bool obstacles = true;          // tell the expert about the other objects and receptacles
};

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) if (!item.empty()) out.push_back(item);
  return out;
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw std::runtime_error("missing value after " + a);
      return argv[++i];
    };
    if (a == "--episodes") o.episodes = std::stoi(value());
    else if (a == "--seed") o.seed = std::stoull(value());
    else if (a == "--conditions") o.conditions = split(value());
    else if (a == "--catalog") o.catalog = value();
    else if (a == "--horizon") o.horizon = std::stoi(value());
    else if (a == "--verbose") o.verbose = true;
    else if (a == "--trace") o.trace_episode = std::stoi(value());
    else if (a == "--only") o.only = split(value());
    else if (a == "--no-obstacles") o.obstacles = false;
    else if (a == "--help" || a == "-h") {
      std::printf("usage: ttvla-physics-trials [--episodes N] [--seed S] [--conditions base,robot_pose,"
                  "teleport,mobj,multi,ring] [--catalog PATH] [--horizon STEPS] [--verbose] [--only IDS] "
                  "[--trace EPISODE] [--no-obstacles]\n");
      std::exit(0);
    } else throw std::runtime_error("unknown option " + a);
  }
  return o;
}

uint64_t fnv1a(const std::string& s) { return ttvla::fnv1a64(s.data(), s.size()); }

// --- random assets -----------------------------------------------------------------------------

const std::vector<std::string> kFamilies = {"cylinder_lying", "cylinder_standing", "box", "sphere", "capsule_lying"};

ObjectSpec random_object(const std::string& family, Rng& rng) {
  ObjectSpec o;
  o.id = family;
  o.display_name = family;
  o.mass_kg = rng.uniform(0.03, 0.3);
  o.friction = rng.uniform(1.0, 1.5);
  CollisionShape& s = o.shape;
  if (family == "cylinder_lying") {
    s.kind = CollisionShape::Kind::Cylinder;
    s.radius_m = rng.uniform(0.015, 0.025);
    s.length_m = rng.uniform(0.08, 0.14);
    s.axis = 'x';
  } else if (family == "cylinder_standing") {
    s.kind = CollisionShape::Kind::Cylinder;
    s.radius_m = rng.uniform(0.02, 0.0275);
    s.length_m = rng.uniform(0.06, 0.10);
    s.axis = 'z';
  } else if (family == "box") {
    s.kind = CollisionShape::Kind::Box;
    s.box_size_m = {rng.uniform(0.03, 0.05), rng.uniform(0.04, 0.12), rng.uniform(0.03, 0.08)};
  } else if (family == "sphere") {
    s.kind = CollisionShape::Kind::Sphere;
    s.radius_m = rng.uniform(0.02, 0.0275);
  } else if (family == "capsule_lying") {
    s.kind = CollisionShape::Kind::Capsule;
    s.radius_m = rng.uniform(0.015, 0.02);
    s.length_m = rng.uniform(0.04, 0.10);
    s.axis = 'x';
  } else {
    throw std::runtime_error("unknown family " + family);
  }
  return o;
}

ReceptacleSpec random_receptacle(Rng& rng) {
  ReceptacleSpec r;
  r.friction = rng.uniform(0.8, 1.2);
  if (rng.below(2) == 0) {
    r.id = "plate";
    r.shape.kind = CollisionShape::Kind::Cylinder;
    r.shape.radius_m = rng.uniform(0.08, 0.09);
    r.shape.length_m = rng.uniform(0.01, 0.03);
    r.shape.axis = 'z';
  } else {
    r.id = "board";
    r.shape.kind = CollisionShape::Kind::Box;
    r.shape.box_size_m = {rng.uniform(0.15, 0.18), rng.uniform(0.15, 0.18), rng.uniform(0.01, 0.03)};
  }
  return r;
}

// --- layouts (the rules of sim/src/task_suite.cpp) -----------------------------------------------

using Point = Eigen::Vector2d;

constexpr double kStartClearanceM = 0.015;     // object footprint to a receptacle's rim
constexpr double kRepositionHalfXM = 0.12;     // Obj. Rep. teleport area
constexpr double kRepositionHalfYM = 0.15;
constexpr double kRepositionMinDistanceM = 0.15;
constexpr double kRepositionMinReceptacleM = 0.07;

std::vector<Point> grid_points(double half_extent_m, int n, bool ring_only) {
  std::vector<Point> p;
  const double step = 2.0 * half_extent_m / (n - 1);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      if (ring_only && i != 0 && j != 0 && i != n - 1 && j != n - 1) continue;
      p.emplace_back(-half_extent_m + i * step, -half_extent_m + j * step);
    }
  return p;
}

double footprint_radius(const CollisionShape& s) {
  const Eigen::Vector3d h = s.half_extents_m();
  return std::max(h.x(), h.y());
}

// Distance from p to the footprint rectangle (half extents h, yaw) centred at c.
double distance_to_footprint(const Point& p, const Point& c, double yaw, const Eigen::Vector3d& h) {
  const Point d = p - c;
  const double cy = std::cos(yaw), sy = std::sin(yaw);
  const Point local(cy * d.x() + sy * d.y(), -sy * d.x() + cy * d.y());
  return std::hypot(std::max(0.0, std::abs(local.x()) - h.x()), std::max(0.0, std::abs(local.y()) - h.y()));
}

struct Placed {
  Point xy;
  double yaw = 0.0;
};

double random_yaw(Rng& rng) { return rng.below(4) * M_PI / 4; }
// Obj. Pos. uses the yaws between those: 22.5, 67.5, 112.5, 157.5 deg.
double random_unseen_yaw(Rng& rng) { return M_PI / 8 + rng.below(4) * M_PI / 4; }

// --- episodes ----------------------------------------------------------------------------------

struct Episode {
  ObjectSpec object;
  ReceptacleSpec receptacle;
  bool second_object = false, second_receptacle = false;
  ObjectSpec object2;
  ReceptacleSpec receptacle2;
  bool robot_pose = false, teleport = false, ring = false;
};

struct Outcome {
  bool success = false;
  int done_step = -1;  // first step with the expert in "done" and the object placed
  std::string phase;
  std::string detail;
};


// CPU time of this thread: the physics rate without the noise of other processes on the machine.
double thread_cpu_s() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

Outcome run_episode(PhysicsWorld& world, const Episode& e, Rng& rng, int horizon, double* physics_s, double* physics_cpu_s,
                    bool trace, bool obstacles) {
  std::array<double, kJointCount> offsets{};
  if (e.robot_pose) {
    const double arm[] = {-0.15, -0.08, 0.0, 0.08, 0.15};
    const double wrist[] = {-0.6, -0.3, 0.3, 0.6};
    for (int j = 0; j < kJointCount - 1; ++j) offsets[j] = arm[rng.below(5)];
    offsets[kJointCount - 1] = wrist[rng.below(4)];
  }
  world.reset(offsets);
  std::vector<const ReceptacleSpec*> recs = {&e.receptacle};
  if (e.second_receptacle) recs.push_back(&e.receptacle2);
  std::vector<const ObjectSpec*> objs = {&e.object};
  if (e.second_object) objs.push_back(&e.object2);
  const bool wide = e.second_receptacle || e.ring;
  const std::vector<Point> grid = grid_points(wide ? 0.105 : 0.075, wide ? 8 : 6, false);
  const std::vector<Point> object_grid = e.ring ? grid_points(0.105, 8, true) : grid;
  std::vector<Placed> rec_at, obj_at;
  Placed teleport_to;
  bool placed = false;
  for (int attempt = 0; attempt < 40000 && !placed; ++attempt) {
    rec_at.clear();
    obj_at.clear();
    bool ok = true;
    for (size_t r = 0; r < recs.size() && ok; ++r) {
      Placed a{grid[rng.below(static_cast<uint32_t>(grid.size()))], 0.0};
      for (size_t k = 0; k < rec_at.size() && ok; ++k)
        ok = (a.xy - rec_at[k].xy).norm() >= footprint_radius(recs[r]->shape) + footprint_radius(recs[k]->shape) + 0.01;
      rec_at.push_back(a);
    }
    for (size_t o = 0; o < objs.size() && ok; ++o) {
      Placed a{object_grid[rng.below(static_cast<uint32_t>(object_grid.size()))],
               e.ring ? random_unseen_yaw(rng) : random_yaw(rng)};
      const Eigen::Vector3d h = objs[o]->shape.half_extents_m();
      for (size_t k = 0; k < rec_at.size() && ok; ++k)
        ok = distance_to_footprint(rec_at[k].xy, a.xy, a.yaw, h) >= footprint_radius(recs[k]->shape) + kStartClearanceM;
      for (size_t k = 0; k < obj_at.size() && ok; ++k) {
        const Eigen::Vector3d hk = objs[k]->shape.half_extents_m();
        ok = (a.xy - obj_at[k].xy).norm() >= kMinSeparationM &&
             distance_to_footprint(a.xy, obj_at[k].xy, obj_at[k].yaw, hk) - std::hypot(h.x(), h.y()) >= 0.01;
      }
      obj_at.push_back(a);
    }
    if (ok && e.teleport) {
      // A layout without a teleport target is drawn again.
      const Eigen::Vector3d h = e.object.shape.half_extents_m();
      bool found = false;
      for (int t = 0; t < 200 && !found; ++t) {
        Placed a{Point(rng.uniform(-kRepositionHalfXM, kRepositionHalfXM), rng.uniform(-kRepositionHalfYM, kRepositionHalfYM)),
                 random_yaw(rng)};
        bool fits = (a.xy - obj_at[0].xy).norm() >= kRepositionMinDistanceM;
        for (size_t k = 0; k < rec_at.size() && fits; ++k)
          fits = distance_to_footprint(rec_at[k].xy, a.xy, a.yaw, h) >= footprint_radius(recs[k]->shape) + kRepositionMinReceptacleM;
        for (size_t k = 1; k < obj_at.size() && fits; ++k) fits = (a.xy - obj_at[k].xy).norm() >= kMinSeparationM;
        if (fits) {
          teleport_to = a;
          found = true;
        }
      }
      ok = found;
    }
    placed = ok;
  }
  if (!placed) throw std::runtime_error("no layout found");
  for (size_t r = 0; r < recs.size(); ++r) world.add_receptacle(*recs[r], rec_at[r].xy.x(), rec_at[r].xy.y(), rec_at[r].yaw);
  for (size_t o = 0; o < objs.size(); ++o) world.add_object(*objs[o], obj_at[o].xy.x(), obj_at[o].xy.y(), obj_at[o].yaw);
  if (trace)
    for (size_t o = 0; o < obj_at.size(); ++o)
      std::printf("object %zu placed at (%.3f %.3f) yaw %.2f\n", o, obj_at[o].xy.x(), obj_at[o].xy.y(), obj_at[o].yaw);
  world.settle(50);
  if (trace) {
    for (int r = 0; r < world.receptacle_count(); ++r)
      std::printf("receptacle %d %s at (%.3f %.3f) top %.3f half (%.3f %.3f %.3f)\n", r, world.receptacle_spec(r).id.c_str(),
                  world.receptacle_pose(r).translation().x(), world.receptacle_pose(r).translation().y(),
                  world.receptacle_top_z_m(r), world.receptacle_spec(r).shape.half_extents_m().x(),
                  world.receptacle_spec(r).shape.half_extents_m().y(), world.receptacle_spec(r).shape.half_extents_m().z());
    for (int o = 0; o < world.object_count(); ++o) {
      const Eigen::Isometry3d p = world.object_pose(o);
      const Eigen::Vector3d h = world.object_spec(o).shape.half_extents_m();
      std::printf("object %d %s at (%.3f %.3f %.3f) yaw %.2f half (%.3f %.3f %.3f) mass %.3f\n", o, world.object_spec(o).id.c_str(),
                  p.translation().x(), p.translation().y(), p.translation().z(), std::atan2(p.linear()(1, 0), p.linear()(0, 0)),
                  h.x(), h.y(), h.z(), world.object_spec(o).mass_kg);
    }
  }
  ScriptedExpert expert;
  Outcome out;
  for (int step = 0; step < horizon; ++step) {
    if (e.teleport && step == kTeleportStep) world.teleport_object(0, teleport_to.xy.x(), teleport_to.xy.y(), teleport_to.yaw);
    const Action a = expert.act(observe_world(world, obstacles));
    if (trace) {
      const Eigen::Vector3d o = world.object_pose(0).translation();
      const Eigen::Vector3d p = world.ee_pose().translation();
      std::printf("step %3d %-8s ee (%.3f %.3f %.3f) open %.3f obj (%.3f %.3f %.3f) grasp %d f %.1f act (%.3f %.3f %.3f | %.2f %.2f %.2f | %+.0f)\n",
                  step, expert.phase().c_str(), p.x(), p.y(), p.z(), world.gripper_opening_m(), o.x(), o.y(), o.z(),
                  world.object_grasped(0), world.object_grip_force_n(0), a.values[0], a.values[1], a.values[2],
                  a.values[3], a.values[4], a.values[5], a.values[6]);
    }
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = thread_cpu_s();
    world.apply_action(a);
    if (trace && std::getenv("TTVLA_TRACE_SUBSTEPS")) {
      for (int k = 0; k < kSubstepsPerControl; ++k) {
        world.settle(1);
        if (k % 10 != 9) continue;
        const Eigen::Matrix3d re = world.ee_pose().linear();
          std::printf("    ee yaw %.3f tilt %.3f ", std::atan2(re(1, 0), re(0, 0)), std::acos(-re(2, 2)));
          std::printf("sub %2d ee z %.4f open %.4f touch %d obj (%.4f %.4f %.4f) up (%.3f %.3f %.3f) f %.1f rec %d\n", k,
                      world.ee_pose().translation().z(), world.gripper_opening_m(), world.object_touches_gripper(0),
                      world.object_pose(0).translation().x(), world.object_pose(0).translation().y(),
                      world.object_pose(0).translation().z(), world.object_pose(0).linear()(2, 0),
                      world.object_pose(0).linear()(2, 1), world.object_pose(0).linear()(2, 2), world.object_grip_force_n(0),
                      world.object_touches_receptacle(0, 0));
      }
    } else {
      world.step_control();
    }
    *physics_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    *physics_cpu_s += thread_cpu_s() - c0;
    if (out.done_step < 0 && expert.phase() == "done" && world.object_placed_on(0, 0)) out.done_step = step + 1;
  }
  out.success = world.object_placed_on(0, 0);
  out.phase = expert.phase();
  if (!out.success) {
    const Eigen::Vector3d o = world.object_pose(0).translation();
    const Eigen::Vector3d r = world.receptacle_pose(0).translation();
    char buf[256];
    std::snprintf(buf, sizeof buf, "obj (%.3f %.3f %.3f) rec (%.3f %.3f top %.3f) touch_rec %d touch_grip %d grasped %d",
                  o.x(), o.y(), o.z(), r.x(), r.y(), world.receptacle_top_z_m(0), world.object_touches_receptacle(0, 0),
                  world.object_touches_gripper(0), world.object_grasped(0));
    out.detail = buf;
  }
  return out;
}

struct Tally {
  int n = 0, ok = 0;
  double done_steps = 0;
  int done_n = 0;
  int max_done = 0;
};

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options opt = parse(argc, argv);
    Catalog catalog;
    std::vector<std::string> names;
    if (!opt.catalog.empty()) {
      catalog = load_catalog(opt.catalog);
      for (const auto& o : catalog.objects) names.push_back(o.id);
    } else {
      names = kFamilies;
    }
    PhysicsWorld world;
    std::map<std::string, std::map<std::string, Tally>> table;
    double physics_s = 0.0, physics_cpu_s = 0.0;
    const long long substeps0 = world.substeps_run();
    for (const std::string& cond : opt.conditions) {
      for (size_t n = 0; n < names.size(); ++n) {
        for (int ep = 0; ep < opt.episodes; ++ep) {
          // Each episode's numbers depend only on (seed, condition, object, episode index).
          const uint64_t cond_id = fnv1a(cond) & 0xffff;
          Rng erng(opt.seed, 0x9e3779b97f4a7c15ULL ^ (cond_id << 40) ^ (static_cast<uint64_t>(n) << 20) ^ static_cast<uint64_t>(ep));
          Episode e;
          if (opt.catalog.empty()) {
            e.object = random_object(names[n], erng);
            e.receptacle = random_receptacle(erng);
            e.object2 = random_object(kFamilies[erng.below(static_cast<uint32_t>(kFamilies.size()))], erng);
            e.receptacle2 = random_receptacle(erng);
          } else {
            e.object = catalog.objects[n];
            e.receptacle = catalog.receptacles[erng.below(static_cast<uint32_t>(catalog.receptacles.size()))];
            size_t other = erng.below(static_cast<uint32_t>(catalog.objects.size()));
            if (other == n) other = (other + 1) % catalog.objects.size();
            e.object2 = catalog.objects[other];
            e.receptacle2 = catalog.receptacles[erng.below(static_cast<uint32_t>(catalog.receptacles.size()))];
          }
          e.robot_pose = cond == "robot_pose";
          e.teleport = cond == "teleport";
          e.ring = cond == "ring";
          e.second_object = cond == "multi" || cond == "mobj";
          e.second_receptacle = cond == "multi";
          if (!opt.only.empty() && std::find(opt.only.begin(), opt.only.end(), names[n]) == opt.only.end()) continue;
          if (opt.trace_episode >= 0 && ep != opt.trace_episode) continue;
          const Outcome out = run_episode(world, e, erng, opt.horizon, &physics_s, &physics_cpu_s, opt.trace_episode >= 0, opt.obstacles);
          Tally& t = table[names[n]][cond];
          ++t.n;
          t.ok += out.success;
          if (out.done_step > 0) {
            t.done_steps += out.done_step;
            ++t.done_n;
            t.max_done = std::max(t.max_done, out.done_step);
          }
          if (opt.verbose && out.success && out.done_step > 40)
            std::printf("SLOW %s %s ep %d: done after %d steps\n", names[n].c_str(), cond.c_str(), ep, out.done_step);
          if (opt.verbose && !out.success)
            std::printf("FAIL %s %s ep %d phase %s %s\n", names[n].c_str(), cond.c_str(), ep, out.phase.c_str(),
                        out.detail.c_str());
        }
      }
    }
    const long long substeps = world.substeps_run() - substeps0;
    std::printf("%-22s", "object \\ condition");
    for (const auto& c : opt.conditions) std::printf(" %22s", c.c_str());
    std::printf("\n");
    int all_n = 0, all_ok = 0;
    double worst = 1.0;
    for (const std::string& name : names) {
      std::printf("%-22s", name.c_str());
      for (const auto& c : opt.conditions) {
        const Tally& t = table[name][c];
        char cell[64];
        std::snprintf(cell, sizeof cell, "%d/%d %5.1f%% (%4.1f,%3d)", t.ok, t.n, 100.0 * t.ok / std::max(1, t.n),
                      t.done_n ? t.done_steps / t.done_n : 0.0, t.max_done);
        std::printf(" %22s", cell);
        all_n += t.n;
        all_ok += t.ok;
        worst = std::min(worst, static_cast<double>(t.ok) / std::max(1, t.n));
      }
      std::printf("\n");
    }
    std::printf("cells: successes/episodes rate (mean, max steps until placed and done)\n");
    std::printf("overall %d/%d = %.2f%%, worst cell %.1f%%\n", all_ok, all_n, 100.0 * all_ok / std::max(1, all_n),
                100.0 * worst);
    std::printf("physics (apply_action + step_control): %lld substeps, wall %.2f s = %.0f substeps/s, thread CPU %.2f s = "
                "%.0f substeps/s (%.2f ms CPU per control step)\n",
                substeps, physics_s, substeps / std::max(1e-9, physics_s), physics_cpu_s,
                substeps / std::max(1e-9, physics_cpu_s), 1e3 * physics_cpu_s / std::max(1.0, substeps / 100.0));
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ttvla-physics-trials: %s\n", e.what());
    return 2;
  }
}
