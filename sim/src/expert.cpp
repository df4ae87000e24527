// The scripted pick-and-place expert (see expert.h): a state machine whose every step is planned
// from the measured state: a top-down grasp across the object's narrowest horizontal extent,
// approach, descend, close, lift, carry over the receptacle centre, lower, release, retreat.
// Phases only remember where it is in the sequence; targets are recomputed each step, so a moved,
// slipped or teleported object sends it back to the approach.
#include "ttvla/sim/expert.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "physics_shapes.h"
#include "ttvla/sim/physics.h"
#include "robot_kinematics.h"

namespace ttvla::sim {
namespace {

constexpr double kJawWidthSlackM = 0.004;     // candidate yaws this close to the narrowest are "as good"
constexpr double kFingerClearanceM = 0.012;   // wanted gap between an open finger and an obstacle
constexpr double kTipAboveTopM = 0.015;       // fingertips above the object's top while approaching
constexpr double kGraspMinAboveBottomM = robot::kTipBelowGraspM + 0.002;
constexpr double kGraspBelowTopM = robot::kPalmBehindGraspM - 0.005;  // palm stays 5 mm above the top
constexpr double kOpenMarginM = 0.012;        // opening needed beyond the object's width to descend
constexpr double kMaxYawFromRadialRad = M_PI / 2 + 0.6;
constexpr double kOpenJawM = 0.075;           // PhysicsParams::max_opening_m

double wrap_pi(double a) { return std::remainder(a, 2 * M_PI); }

// Yaw of a frame after tilting its z axis straight down by the shortest rotation.
double level_yaw(const Eigen::Matrix3d& r) {
  const Eigen::Vector3d down(0, 0, -1);
  const Eigen::Vector3d z = r.col(2);
  const Eigen::Vector3d axis = z.cross(down);
  Eigen::Matrix3d level = r;
  if (axis.norm() > 1e-9) {
    const double tilt = std::acos(std::clamp(z.dot(down), -1.0, 1.0));
    level = Eigen::AngleAxisd(tilt, axis.normalized()).toRotationMatrix() * r;
  }
  return std::atan2(level(1, 0), level(0, 0));
}

double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle();
}

// Width of a posed primitive along a horizontal direction.
double width_along(const CollisionShape& shape, const Eigen::Isometry3d& pose, const Eigen::Vector3d& d) {
  return shape_support_world_m(shape, pose, d) + shape_support_world_m(shape, pose, -d);
}

struct Geometry {
  Eigen::Vector3d object_centre;
  double object_top_z = 0.0;
  double object_bottom_z = 0.0;
  double grasp_z = 0.0;       // grasp-centre height for the grasp
  double grasp_yaw = 0.0;     // ee yaw of the chosen top-down grasp
  double grasp_width = 0.0;   // object's width across the jaw for that yaw
  Eigen::Vector2d grasp_xy = Eigen::Vector2d::Zero();  // grasp centre (off the object's centre next to a blocker)
  Eigen::Vector3d receptacle_centre;
  double receptacle_top_z = 0.0;
  double receptacle_radius = 0.0;  // largest horizontal half-extent
};

// Height of the highest obstacle within `margin_m` (plus its footprint) of the segment a-b.
double obstacle_top_near_path(const ExpertInput& in, const Eigen::Vector2d& a, const Eigen::Vector2d& b, double margin_m) {
  double top = 0.0;
  for (const ExpertObstacle& o : in.obstacles) {
    const Eigen::Vector2d p = o.pose.translation().head<2>();
    const Eigen::Vector2d ab = b - a;
    const double t = ab.squaredNorm() > 1e-12 ? std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
    const double dist = (a + t * ab - p).norm();
    const Eigen::Vector3d h = o.shape.half_extents_m();
    if (dist > margin_m + std::hypot(h.x(), h.y())) continue;
    top = std::max(top, o.pose.translation().z() + shape_support_world_m(o.shape, o.pose, Eigen::Vector3d::UnitZ()));
  }
  return top;
}

// Gap between an open finger pad centred at `finger` and an obstacle's footprint (negative:
// overlap). Footprints: a disc for spheres and upright cylinders, else the yawed rectangle of the
// local half-extents (obstacles are assumed upright).
double finger_gap(const Eigen::Vector2d& finger, const ExpertObstacle& o) {
  const double pad_half_diagonal = 0.5 * std::hypot(robot::kPadWidthM, robot::kPadThicknessM);
  const Eigen::Vector2d d = finger - o.pose.translation().head<2>();
  const CollisionShape& s = o.shape;
  using Kind = CollisionShape::Kind;
  if (s.kind == Kind::Sphere || (s.kind == Kind::Cylinder && s.axis == 'z'))
    return d.norm() - s.radius_m - pad_half_diagonal;
  const Eigen::Vector3d h = s.half_extents_m();
  const double yaw = std::atan2(o.pose.linear()(1, 0), o.pose.linear()(0, 0));
  const double c = std::cos(yaw), sn = std::sin(yaw);
  const Eigen::Vector2d local(c * d.x() + sn * d.y(), -sn * d.x() + c * d.y());
  const double ex = std::abs(local.x()) - h.x(), ey = std::abs(local.y()) - h.y();
  const double outside = std::hypot(std::max(0.0, ex), std::max(0.0, ey));
  const double inside = std::min(0.0, std::max(ex, ey));
  return outside + inside - pad_half_diagonal;
}

// Chooses the grasp yaw: among directions whose width is within kJawWidthSlackM of the narrowest,
// the one needing the least rotation from `current_yaw`, avoiding yaws that put an open finger on
// an obstacle or on the receptacle's rim. Then, if a finger must still come down over the
// receptacle, raises the grasp so the fingertips stay above its top.
void plan_grasp(const ExpertInput& in, double current_yaw, Geometry* g) {
  const Eigen::Isometry3d& pose = in.object_pose;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const double tip_z = g->grasp_z - robot::kTipBelowGraspM;
  // What an open finger could land on at the grasp height.
  std::vector<ExpertObstacle> blockers;
  for (const ExpertObstacle& o : in.obstacles)
    if (o.pose.translation().z() + shape_support_world_m(o.shape, o.pose, up) > tip_z) blockers.push_back(o);
  const ExpertObstacle receptacle{in.receptacle_pose, in.receptacle_shape};
  const double receptacle_top = in.receptacle_pose.translation().z() +
                                shape_support_world_m(in.receptacle_shape, in.receptacle_pose, up);
  const bool receptacle_blocks = receptacle_top > tip_z - 0.002;
  if (receptacle_blocks) blockers.push_back(receptacle);

  std::vector<double> jaw_angles;
  jaw_angles.reserve(24);
  for (int k = 0; k < 12; ++k) jaw_angles.push_back(k * M_PI / 12);
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector2d p = pose.linear().col(i).head<2>();
    if (p.norm() > 0.3) {
      jaw_angles.push_back(std::atan2(p.y(), p.x()));
      jaw_angles.push_back(std::atan2(p.y(), p.x()) + M_PI / 2);
    }
  }
  jaw_angles.push_back(current_yaw - M_PI / 2);  // no rotation at all (round objects)
  auto dir = [](double a) { return Eigen::Vector3d(std::cos(a), std::sin(a), 0.0); };
  double narrowest = 1e9;
  for (double a : jaw_angles) narrowest = std::min(narrowest, width_along(in.object_shape, pose, dir(a)));
  const Eigen::Vector2d centre = pose.translation().head<2>();
  const double radial = std::atan2(centre.y() - kRobotBaseXY.y(), centre.x() - kRobotBaseXY.x());
  const double finger_offset = 0.5 * kOpenJawM + 0.5 * robot::kPadThicknessM;
  double best_cost = 1e9;
  double best_jaw_angle = 0.0;
  for (double a : jaw_angles) {
    const double width = width_along(in.object_shape, pose, dir(a));
    if (width > narrowest + kJawWidthSlackM) continue;
    // The ee yaw psi has its jaw (ee y) along angle psi - pi/2; psi and psi + pi are equivalent.
    const double psi = wrap_pi(a + M_PI / 2);
    double best_psi = psi;
    double best_turn = 1e9;
    for (double candidate : {psi, psi + M_PI, psi - M_PI}) {
      if (std::abs(wrap_pi(candidate - radial)) > kMaxYawFromRadialRad) continue;
      const double turn = std::abs(wrap_pi(candidate - current_yaw));
      if (turn < best_turn) {
        best_turn = turn;
        best_psi = wrap_pi(candidate);
      }
    }
    double clearance = 1e9;
    const Eigen::Vector2d jaw = dir(a).head<2>();
    for (double side : {-1.0, 1.0}) {
      const Eigen::Vector2d finger = centre + side * finger_offset * jaw;
      for (const ExpertObstacle& o : blockers) clearance = std::min(clearance, finger_gap(finger, o));
    }
    const double cost = best_turn + (clearance < kFingerClearanceM ? 2.0 + 20.0 * (kFingerClearanceM - clearance) : 0.0);
    if (cost < best_cost) {
      best_cost = cost;
      g->grasp_yaw = best_psi;
      g->grasp_width = width;
      best_jaw_angle = a;
    }
  }
  // A finger that would still come down on a blocker: shift the jaw away from it (closing then
  // pushes the object to the jaw centre), as far as the open jaw leaves room around the object.
  g->grasp_xy = centre;
  const Eigen::Vector2d jaw = dir(best_jaw_angle).head<2>();
  double gap[2] = {1e9, 1e9};
  for (int side = 0; side < 2; ++side) {
    const Eigen::Vector2d finger = centre + (side == 0 ? -1.0 : 1.0) * finger_offset * jaw;
    for (const ExpertObstacle& o : blockers) gap[side] = std::min(gap[side], finger_gap(finger, o));
  }
  const double wanted = 0.003;
  const double room = std::max(0.0, 0.5 * (kOpenJawM - g->grasp_width) - 0.003);
  double shift = 0.0;  // along +jaw
  if (gap[0] < wanted && gap[1] >= wanted) shift = std::min({wanted - gap[0], room, gap[1] - wanted});
  if (gap[1] < wanted && gap[0] >= wanted) shift = -std::min({wanted - gap[1], room, gap[0] - wanted});
  g->grasp_xy = centre + shift * jaw;
  // Still over the receptacle: keep the fingertips above its top where the object allows.
  if (receptacle_blocks) {
    double receptacle_gap = 1e9;
    for (double side : {-1.0, 1.0})
      receptacle_gap = std::min(receptacle_gap, finger_gap(g->grasp_xy + side * finger_offset * jaw, receptacle));
    // Only where the pads still reach low enough: below the equator of round sections, 1 cm
    // into a box.
    const bool round = in.object_shape.kind != CollisionShape::Kind::Box;
    const double highest_tip = round ? g->object_centre.z() - 0.003 : g->object_top_z - 0.01;
    const double raised_tip = receptacle_top + 0.004;
    if (receptacle_gap < 0.001 && raised_tip <= highest_tip)
      g->grasp_z = std::max(g->grasp_z, raised_tip + robot::kTipBelowGraspM);
  }
}

Geometry measure(const ExpertInput& in, double current_yaw) {
  Geometry g;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  g.object_centre = in.object_pose.translation();
  g.object_top_z = g.object_centre.z() + shape_support_world_m(in.object_shape, in.object_pose, up);
  g.object_bottom_z = g.object_centre.z() - shape_support_world_m(in.object_shape, in.object_pose, -up);
  // At the centre (the widest section of round shapes; and with the jaw axis through the centre of
  // mass nothing twists the object about it: ODE's friction does not reliably resist that torque),
  // higher only where the palm would touch the top, fingertips above whatever the object stands on.
  g.grasp_z = std::max({g.object_centre.z(), g.object_top_z - kGraspBelowTopM,
                        g.object_bottom_z + kGraspMinAboveBottomM});
  plan_grasp(in, current_yaw, &g);
  g.receptacle_centre = in.receptacle_pose.translation();
  g.receptacle_top_z = g.receptacle_centre.z() + shape_support_world_m(in.receptacle_shape, in.receptacle_pose, up);
  const Eigen::Vector3d half = in.receptacle_shape.half_extents_m();
  g.receptacle_radius = std::max(half.x(), half.y());
  return g;
}

// Highest grasp-centre height the arm reaches top-down above xy (wrist within reach).
double highest_reachable_z(const Eigen::Vector2d& xy) {
  const Eigen::Vector3d shoulder = robot::shoulder_position_world();
  const double horizontal = (xy - shoulder.head<2>()).norm();
  const double r = robot::kMaxWristReachM;
  if (horizontal >= r) return 0.0;
  return shoulder.z() + std::sqrt(r * r - horizontal * horizontal) - robot::kWristToGraspM;
}

// Is the object resting on the receptacle, inside its footprint?
bool resting_on_receptacle(const Geometry& g) {
  const double xy = (g.object_centre - g.receptacle_centre).head<2>().norm();
  return xy <= g.receptacle_radius && std::abs(g.object_bottom_z - g.receptacle_top_z) <= 0.01;
}

}  // namespace

void check_eigen_abi(std::size_t caller_alignment, const char* what);  // physics.cpp

ScriptedExpert::ScriptedExpert(const ExpertParams& params, std::size_t caller_eigen_alignment) : params_(params) {
  check_eigen_abi(caller_eigen_alignment, "ScriptedExpert");
  reset();
}

ExpertInput observe_world(const PhysicsWorld& w, bool with_obstacles) {
  ExpertInput in;
  in.ee_pose = w.ee_pose();
  in.ee_target = w.ee_target();
  in.gripper_opening_m = w.gripper_opening_m();
  in.object_grasped = w.object_grasped(0);
  in.object_pose = w.object_pose(0);
  in.object_shape = w.object_spec(0).shape;
  in.receptacle_pose = w.receptacle_pose(0);
  in.receptacle_shape = w.receptacle_spec(0).shape;
  if (!with_obstacles) return in;
  for (int o = 1; o < w.object_count(); ++o) in.obstacles.push_back({w.object_pose(o), w.object_spec(o).shape});
  for (int r = 1; r < w.receptacle_count(); ++r)
    in.obstacles.push_back({w.receptacle_pose(r), w.receptacle_spec(r).shape});
  return in;
}

void ScriptedExpert::reset() {
  set_phase("approach");
  lost_steps_ = 0;
  committed_grasp_yaw_rad_ = 0.0;
  stalled_steps_ = 0;
  last_target_yaw_rad_ = 0.0;
}

ExpertParams labelling_expert_params() {
  ExpertParams p;
  p.replan_from_state = true;
  p.descend_within_jaw_slack = true;
  p.rotation_tolerance_rad = 0.08;
  p.close_tolerance_m = 0.008;
  return p;
}

const std::string& ScriptedExpert::phase() const { return phase_; }

void ScriptedExpert::set_phase(const char* phase) {
  if (phase_ != phase) phase_steps_ = 0;
  phase_ = phase;
}

Action ScriptedExpert::act(const ExpertInput& in) {
  const Eigen::Isometry3d& target = in.ee_target;
  const double target_yaw = level_yaw(target.linear());
  const Geometry g = measure(in, target_yaw);
  const Eigen::Vector3d ee = in.ee_pose.translation();
  const Eigen::Vector3d tp = target.translation();

  Eigen::Vector3d desired = tp;
  Eigen::Matrix3d desired_rotation = robot::top_down_rotation(target_yaw);
  bool close = false;

  if (params_.replan_from_state) {
    const bool holding_phase = phase_ == "close" || phase_ == "lift" || phase_ == "carry" || phase_ == "lower" ||
                               phase_ == "release";
    if (in.object_grasped && !holding_phase && !resting_on_receptacle(g)) {
      set_phase("lift");
      lost_steps_ = 0;
    }
    if (!in.object_grasped && (phase_ == "retreat" || phase_ == "done") && !resting_on_receptacle(g))
      set_phase("approach");
  }
  if (phase_ == "lift" || phase_ == "carry" || phase_ == "lower") {
    lost_steps_ = in.object_grasped ? 0 : lost_steps_ + 1;
    if (lost_steps_ >= 2) set_phase("approach");  // slipped, dropped or teleported
  }
  if (phase_ == "done" && !resting_on_receptacle(g)) set_phase("approach");
  if ((phase_ == "approach" || phase_ == "descend") && resting_on_receptacle(g) && !in.object_grasped)
    set_phase("retreat");

  // A parallel jaw grasps the same at yaw c and c + pi. When an approach starts the one nearer
  // the target is committed to; later steps take the alternative nearest the committed yaw (so
  // the choice does not flip while the wrist turns). If the target's yaw stops changing short of
  // it for two steps (the wrist limits hold it), the commitment moves to the other one.
  const double target_yaw_rad = std::atan2(target.linear()(1, 0), target.linear()(0, 0));
  if (phase_ == "approach" && phase_steps_ == 0) committed_grasp_yaw_rad_ = target_yaw_rad;
  const double grasp_yaw_rad =
      committed_grasp_yaw_rad_ + std::remainder(g.grasp_yaw - committed_grasp_yaw_rad_, M_PI);
  const Eigen::Matrix3d grasp_rotation = robot::top_down_rotation(grasp_yaw_rad);
  if (phase_ == "approach" && rotation_angle(target.linear(), grasp_rotation) > params_.rotation_tolerance_rad &&
      std::abs(std::remainder(target_yaw_rad - last_target_yaw_rad_, 2 * M_PI)) < 1e-3) {
    if (++stalled_steps_ >= 2) {
      committed_grasp_yaw_rad_ = grasp_yaw_rad + M_PI;
      stalled_steps_ = 0;
    }
  } else {
    committed_grasp_yaw_rad_ = grasp_yaw_rad;
    stalled_steps_ = 0;
  }
  last_target_yaw_rad_ = target_yaw_rad;
  const double z_clear = g.object_top_z + robot::kTipBelowGraspM + 0.005;  // tips clear of the object
  double z_pre = std::max(g.grasp_z + params_.approach_height_m, g.object_top_z + robot::kTipBelowGraspM + kTipAboveTopM);
  // Far out the arm cannot come down top-down from high up: approach as high as it reaches,
  // but not lower than fingertips clear of the object's top.
  z_pre = std::max(std::min(z_pre, highest_reachable_z(g.grasp_xy) - 0.003), z_clear + 0.002);

  if (phase_ == "approach" || phase_ == "descend") {
    const double xy_error = (tp.head<2>() - g.grasp_xy).norm();
    const double rot_error = rotation_angle(target.linear(), grasp_rotation);
    const bool open_enough = in.gripper_opening_m >= g.grasp_width + kOpenMarginM;
    const double slack =
        0.5 * (in.gripper_opening_m - g.grasp_width) - 0.004 - (g.grasp_xy - g.object_centre.head<2>()).norm();
    const bool low = tp.z() < z_clear;
    // Low, the open jaw's slack is what a grasp needs (rising to align would push the object).
    const bool within_slack = low || params_.descend_within_jaw_slack;
    const bool descend =
        within_slack ? open_enough && xy_error <= std::max(params_.position_tolerance_m, slack) &&
                           rot_error <= 2 * params_.rotation_tolerance_rad
                     : open_enough && xy_error <= params_.position_tolerance_m &&
                           rot_error <= params_.rotation_tolerance_rad;
    if (descend) {
      set_phase("descend");
      desired = Eigen::Vector3d(g.grasp_xy.x(), g.grasp_xy.y(), g.grasp_z);
      desired_rotation = grasp_rotation;
      if ((tp - desired).norm() <= params_.close_tolerance_m && (ee - desired).norm() <= 2.5 * params_.close_tolerance_m) {
        set_phase("close");
        close = true;
      }
    } else {
      set_phase("approach");
      if (low) {
        // Rise straight up first: moving sideways or turning down here would push the object.
        desired = Eigen::Vector3d(tp.x(), tp.y(), z_pre);
        desired_rotation = robot::top_down_rotation(target_yaw);
      } else {
        // Travel above the obstacles, then come down over the object.
        const double obstacle_top = obstacle_top_near_path(in, tp.head<2>(), g.object_centre.head<2>(), 0.05);
        const double z_travel = std::max(z_pre, obstacle_top + robot::kTipBelowGraspM + kTipAboveTopM);
        // Gain 1 aims at the grasp point itself, bit for bit as before the gain existed.
        const Eigen::Vector2d xy = params_.approach_gain == 1.0
                                       ? g.grasp_xy
                                       : Eigen::Vector2d(tp.head<2>() + params_.approach_gain * (g.grasp_xy - tp.head<2>()));
        desired = Eigen::Vector3d(xy.x(), xy.y(), xy_error > 0.05 ? z_travel : z_pre);
        desired_rotation = grasp_rotation;
      }
    }
  } else if (phase_ == "close") {
    close = true;
    desired = tp;
    desired_rotation = target.linear();
    if (in.object_grasped && phase_steps_ >= 1) {
      set_phase("lift");
      lost_steps_ = 0;
    } else if (phase_steps_ >= 3) {
      set_phase("approach");  // closed on nothing: open and re-plan
      close = false;
    }
  }

  // Carry over the receptacle rim and over obstacles near the way (the held object is up to
  // ~7 cm from its centre line).
  const double path_obstacle_top = obstacle_top_near_path(in, g.object_centre.head<2>(), g.receptacle_centre.head<2>(),
                                                          0.09);
  const double carry_bottom_z = std::max(g.receptacle_top_z, path_obstacle_top) + params_.carry_height_m;
  if (phase_ == "lift" || phase_ == "carry" || phase_ == "lower") {
    close = true;
    const Eigen::Vector2d place_xy = ee.head<2>() + (g.receptacle_centre - g.object_centre).head<2>();
    const double place_error = (g.receptacle_centre - g.object_centre).head<2>().norm();
    if (phase_ == "lift" && g.object_bottom_z >= g.receptacle_top_z + 0.015) set_phase("carry");
    if (phase_ == "carry" && place_error <= 0.01) set_phase("lower");
    if (phase_ == "lift") {
      desired = Eigen::Vector3d(tp.x(), tp.y(), ee.z() + carry_bottom_z - g.object_bottom_z);
    } else if (phase_ == "carry") {
      desired = Eigen::Vector3d(place_xy.x(), place_xy.y(), ee.z() + carry_bottom_z - g.object_bottom_z);
      // Do not descend while crossing: hold at least the current height.
      desired.z() = std::max(desired.z(), std::min(tp.z(), ee.z() + carry_bottom_z - g.object_bottom_z));
    } else {
      const double goal_bottom = g.receptacle_top_z + params_.place_height_m;
      desired = Eigen::Vector3d(place_xy.x(), place_xy.y(), ee.z() + goal_bottom - g.object_bottom_z);
      if (std::abs(g.object_bottom_z - goal_bottom) <= 0.003 && (tp - desired).norm() <= 0.003) {
        set_phase("release");
      }
    }
    desired_rotation = robot::top_down_rotation(target_yaw);
  }

  if (phase_ == "release") {
    close = false;
    desired = tp;
    desired_rotation = target.linear();
    if (in.gripper_opening_m >= g.grasp_width + 0.01 || phase_steps_ >= 2) set_phase("retreat");
  }
  if (phase_ == "retreat" || phase_ == "done") {
    close = false;
    const double up_z = std::max(z_clear + 0.03, g.receptacle_top_z + 0.1);
    desired = Eigen::Vector3d(tp.x(), tp.y(), std::max(tp.z(), up_z));
    desired_rotation = robot::top_down_rotation(target_yaw);
    if (phase_ == "retreat" && (tp - desired).norm() <= 0.002) set_phase("done");
  }

  // Per-step limits.
  Eigen::Vector3d step = desired - tp;
  if (step.norm() > params_.max_step_m) step *= params_.max_step_m / step.norm();
  Eigen::Vector3d rot = robot::rotation_vector(desired_rotation * target.linear().transpose());
  if (rot.norm() > params_.max_rotation_step_rad) rot *= params_.max_rotation_step_rad / rot.norm();
  ++phase_steps_;

  Action action;
  action.values = {step.x(), step.y(), step.z(), rot.x(), rot.y(), rot.z(), close ? -1.0 : 1.0};
  return action;
}

}  // namespace ttvla::sim
