// The ODE world of the cell (see physics.h): a kinematic arm (links follow the joint positions and
// carry matching velocities, so friction sees the motion), a coupled parallel jaw (finger A slides
// on the palm and is servoed to its centre; finger B slides on A and carries the grip motor),
// objects as dynamic primitives, receptacles as static geoms, the table as the plane z = 0.
//
// Settings that were measured to hold friction grasps (ttvla-physics-trials checks the grasps
// they give): dWorldStep (not QuickStep), mu 1.5 with dContactApprox1, soft CFM 1e-4 / ERP 0.2,
// a few contacts per pair, no bounce, rolling friction on object-support contacts.
#include "ttvla/sim/physics.h"

#include <ode/ode.h>

#include <algorithm>
#include <atomic>
#include <cstdarg>
#include <cassert>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <string>

#include "physics_shapes.h"
#include "robot_kinematics.h"

namespace ttvla::sim {
namespace {

using robot::Joints;

constexpr int kMaxObjects = 8;
constexpr int kMaxReceptacles = 8;
constexpr int kMaxGeoms = 96;
constexpr int kMaxFeedback = 128;
constexpr int kMaxPairContacts = 16;

using robot::kPadLengthM;
using robot::kPadThicknessM;
using robot::kPadWidthM;
using robot::kTipBelowGraspM;
constexpr double kFingerMassKg = 0.05;
// Workspace of the EE target.
constexpr double kTargetMinX = -0.20, kTargetMaxX = 0.16;
constexpr double kTargetMaxAbsY = 0.22;
constexpr double kTargetMinZ = kTipBelowGraspM + 0.002;  // tips stay above the table top-down
constexpr double kTargetMaxZ = 0.32;
constexpr double kMaxTiltRad = 1.2;           // approach axis from straight down
constexpr double kMaxYawFromRadialRad = 2.2;  // keeps the wrist-rotate joint inside its range
// Grasp detection.
constexpr double kGraspForceFraction = 0.25;  // each finger pushes >= this * grip force
constexpr double kGraspMinOpeningM = 0.002;   // a jaw closed on nothing is not a grasp
// Success test (sim/README.md, "Success").
constexpr double kSuccessXyMarginM = 0.01;
constexpr double kSuccessMaxHeightM = 0.05;

enum class Role : uint8_t { Table, Receptacle, Object, Finger, Arm };
enum : unsigned long { kCatTable = 1, kCatReceptacle = 2, kCatObject = 4, kCatFinger = 8, kCatArm = 16 };

struct GeomInfo {
  Role role = Role::Table;
  int index = 0;          // object / receptacle / finger index
  double friction = 1.0;
  bool disc = false;      // a z-axis cylinder receptacle collided as its bounding box, clipped to the disc
  double disc_x = 0.0, disc_y = 0.0, disc_r = 0.0;
};

struct FeedbackOwner {
  int object = 0;
  int finger = 0;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
};

std::once_flag g_ode_init_once;
std::atomic<long long> g_ode_messages{0};

void ode_message_handler(int, const char*, va_list) { g_ode_messages.fetch_add(1); }

void ensure_ode_initialised() {
  std::call_once(g_ode_init_once, [] {
    dInitODE2(0);
    // ODE reports recoverable LCP notes on stderr; count them instead of flooding service logs.
    dSetMessageHandler(&ode_message_handler);
  });
  dAllocateODEDataForThread(dAllocateMaskAll);
}

void to_ode(const Eigen::Matrix3d& r, dMatrix3 out) {
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out[4 * i + j] = r(i, j);
    out[4 * i + 3] = 0.0;
  }
}

Eigen::Matrix3d from_ode(const dReal* r) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = r[4 * i + j];
  return m;
}

Eigen::Isometry3d body_pose(dBodyID body) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  const dReal* p = dBodyGetPosition(body);
  pose.translation() = Eigen::Vector3d(p[0], p[1], p[2]);
  pose.linear() = from_ode(dBodyGetRotation(body));
  return pose;
}

void set_body_pose(dBodyID body, const Eigen::Isometry3d& pose) {
  dMatrix3 r;
  to_ode(pose.linear(), r);
  dBodySetPosition(body, pose.translation().x(), pose.translation().y(), pose.translation().z());
  dBodySetRotation(body, r);
}

void set_geom_offset(dGeomID geom, const Eigen::Isometry3d& body_from_geom) {
  dMatrix3 r;
  to_ode(body_from_geom.linear(), r);
  dGeomSetOffsetPosition(geom, body_from_geom.translation().x(), body_from_geom.translation().y(),
                         body_from_geom.translation().z());
  dGeomSetOffsetRotation(geom, r);
}

// Rotation that turns local z onto a cylinder's / capsule's axis (ODE primitives lie along z).
Eigen::Matrix3d z_to_axis(char axis) {
  if (axis == 'x') return Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  if (axis == 'y') return Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return Eigen::Matrix3d::Identity();
}

Eigen::Isometry3d make_pose(const Eigen::Vector3d& t, const Eigen::Matrix3d& r = Eigen::Matrix3d::Identity()) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translation() = t;
  pose.linear() = r;
  return pose;
}

CollisionShape box_shape(double x, double y, double z) {
  CollisionShape s;
  s.kind = CollisionShape::Kind::Box;
  s.box_size_m = Eigen::Vector3d(x, y, z);
  return s;
}

// A robot part: a box on joint frame `frame` (-1: the fixed base), for collision and drawing.
struct LinkPart {
  int frame;
  Eigen::Isometry3d frame_from_part;
  CollisionShape shape;
  bool collides;
};

const std::vector<LinkPart>& link_parts() {
  static const std::vector<LinkPart> parts = [] {
    std::vector<LinkPart> p;
    CollisionShape base;
    base.kind = CollisionShape::Kind::Cylinder;
    base.radius_m = 0.05;
    base.length_m = robot::kWaistHeightM;
    base.axis = 'z';
    p.push_back({-1, make_pose({0, 0, 0.5 * robot::kWaistHeightM}), base, false});
    p.push_back({0, make_pose({0, 0, 0.018}), box_shape(0.07, 0.09, 0.04), false});
    const double upper_tilt = std::atan2(robot::kUpperArmForwardM, robot::kUpperArmUpM);
    p.push_back({1, make_pose({0.5 * robot::kUpperArmForwardM, 0, 0.5 * robot::kUpperArmUpM},
                              Eigen::AngleAxisd(upper_tilt, Eigen::Vector3d::UnitY()).toRotationMatrix()),
                 box_shape(0.04, 0.045, 0.27), true});
    p.push_back({2, make_pose({0.03, 0, 0}), box_shape(0.08, 0.045, 0.04), true});
    p.push_back({3, make_pose({0.5 * robot::kRollToWristM, 0, 0}), box_shape(robot::kRollToWristM, 0.035, 0.035), true});
    p.push_back({4, make_pose({0.0325, 0, 0}), box_shape(0.065, 0.04, 0.035), true});
    // Gripper housing and palm plate on the wrist-rotate frame; the palm's underside is
    // kPadLengthM - kTipBelowGraspM behind the grasp centre, where the fingers start.
    const double palm_x = robot::kRotateToGraspM - (kPadLengthM - kTipBelowGraspM) - 0.01;
    p.push_back({5, make_pose({0.5 * (palm_x - 0.01), 0, 0}), box_shape(palm_x - 0.01, 0.04, 0.045), true});
    p.push_back({5, make_pose({palm_x, 0, 0}), box_shape(0.02, 0.10, 0.05), true});
    return p;
  }();
  return parts;
}

// Pose of finger `finger` (0: A at -y, 1: B at +y) for a given jaw opening, in the ee frame.
Eigen::Isometry3d ee_from_finger(int finger, double opening_m) {
  const double y = (finger == 0 ? -1.0 : 1.0) * (0.5 * opening_m + 0.5 * kPadThicknessM);
  return make_pose({0.0, y, kTipBelowGraspM - 0.5 * kPadLengthM});
}

}  // namespace

struct PhysicsWorld::Impl {
  PhysicsParams params;
  dWorldID world = nullptr;
  dSpaceID space = nullptr;
  dJointGroupID contact_group = nullptr;

  // Robot.
  std::array<dBodyID, kJointCount> link_body{};  // kinematic, one per joint frame (0 has no geoms)
  std::array<dBodyID, 2> finger_body{};
  dJointID jaw_a = nullptr;  // palm -> finger A
  dJointID jaw_b = nullptr;  // finger A -> finger B (grip motor)
  Joints q = Joints::Zero();
  Joints qd = Joints::Zero();
  Joints q_goal = Joints::Zero();
  Joints plan_q0 = Joints::Zero(), plan_qd0 = Joints::Zero();
  double plan_t_s = 0.0, plan_duration_s = 0.0;
  robot::ArmFrames frames;  // of q
  Eigen::Isometry3d target = Eigen::Isometry3d::Identity();
  bool close_command = false;

  // Scene.
  struct ObjectSlot {
    ObjectSpec spec;
    dBodyID body = nullptr;
    std::array<dGeomID, 3> geoms{};
    int geom_count = 0;
  };
  struct ReceptacleSlot {
    ReceptacleSpec spec;
    dGeomID geom = nullptr;
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  };
  std::vector<ObjectSlot> objects;
  std::vector<ReceptacleSlot> receptacles;
  std::array<GeomInfo, kMaxGeoms> geom_info{};
  int robot_geom_count = 0;
  int geom_count = 0;

  // Contact bookkeeping of the last substep (fixed buffers, no per-substep allocation).
  std::array<dContact, kMaxPairContacts> contact_buffer{};
  std::array<dJointFeedback, kMaxFeedback> feedback{};
  std::array<FeedbackOwner, kMaxFeedback> feedback_owner{};
  int feedback_used = 0;
  std::array<uint32_t, kMaxObjects> touches_receptacle{};
  std::array<bool, kMaxObjects> touches_robot{};
  std::array<std::array<double, 2>, kMaxObjects> finger_force_n{};
  long long substeps = 0;

  GeomInfo* new_geom_info(dGeomID geom, const GeomInfo& info) {
    if (geom_count >= kMaxGeoms) throw std::runtime_error("PhysicsWorld: too many geoms");
    geom_info[geom_count] = info;
    dGeomSetData(geom, &geom_info[geom_count]);
    return &geom_info[geom_count++];
  }

  static void set_bits(dGeomID geom, unsigned long category, unsigned long collide) {
    dGeomSetCategoryBits(geom, category);
    dGeomSetCollideBits(geom, collide);
  }

  void build_robot() {
    for (int i = 0; i < kJointCount; ++i) {
      link_body[i] = dBodyCreate(world);
      dBodySetKinematic(link_body[i]);
    }
    for (const LinkPart& part : link_parts()) {
      if (!part.collides) continue;
      assert(part.frame >= 0 && part.shape.kind == CollisionShape::Kind::Box);
      dGeomID g = dCreateBox(space, part.shape.box_size_m.x(), part.shape.box_size_m.y(), part.shape.box_size_m.z());
      dGeomSetBody(g, link_body[part.frame]);
      set_geom_offset(g, part.frame_from_part);
      set_bits(g, kCatArm, kCatObject);
      GeomInfo info;
      info.role = Role::Arm;
      info.friction = params.contact_mu;
      new_geom_info(g, info);
    }
    for (int f = 0; f < 2; ++f) {
      finger_body[f] = dBodyCreate(world);
      dMass m;
      dMassSetBoxTotal(&m, kFingerMassKg, kPadWidthM, kPadThicknessM, kPadLengthM);
      dBodySetMass(finger_body[f], &m);
      dGeomID g = dCreateBox(space, kPadWidthM, kPadThicknessM, kPadLengthM);
      dGeomSetBody(g, finger_body[f]);
      // Fingers pass through receptacles: an object pinched between a finger (held rigidly by the
      // kinematic palm) and a static rim gets unbounded forces and is shot away.
      set_bits(g, kCatFinger, kCatTable | kCatObject);
      GeomInfo info;
      info.role = Role::Finger;
      info.index = f;
      info.friction = params.contact_mu;
      new_geom_info(g, info);
    }
    dGeomID table = dCreatePlane(space, 0, 0, 1, 0);
    set_bits(table, kCatTable, kCatObject | kCatFinger);
    GeomInfo info;
    info.role = Role::Table;
    info.friction = params.table_friction;
    new_geom_info(table, info);
    robot_geom_count = geom_count;
  }

  // Puts the kinematic links at FK(q) with velocities that reach FK(q_next) in dt.
  void place_links(const robot::ArmFrames& now, const robot::ArmFrames& next, double dt_s) {
    for (int i = 0; i < kJointCount; ++i) {
      set_body_pose(link_body[i], now.joint[i]);
      const Eigen::Vector3d v = (next.joint[i].translation() - now.joint[i].translation()) / dt_s;
      const Eigen::Vector3d w =
          robot::rotation_vector(next.joint[i].linear() * now.joint[i].linear().transpose()) / dt_s;
      dBodySetLinearVel(link_body[i], v.x(), v.y(), v.z());
      dBodySetAngularVel(link_body[i], w.x(), w.y(), w.z());
    }
  }

  void reset_robot(const Joints& q0) {
    q = q0;
    qd.setZero();
    q_goal = q0;
    plan_q0 = q0;
    plan_qd0.setZero();
    plan_t_s = plan_duration_s = 0.0;
    robot::forward_kinematics(q, &frames);
    target = frames.ee;
    close_command = false;
    place_links(frames, frames, kPhysicsDtS);
    if (jaw_a) dJointDestroy(jaw_a);
    if (jaw_b) dJointDestroy(jaw_b);
    for (int f = 0; f < 2; ++f) {
      set_body_pose(finger_body[f], frames.ee * ee_from_finger(f, params.max_opening_m));
      dBodySetLinearVel(finger_body[f], 0, 0, 0);
      dBodySetAngularVel(finger_body[f], 0, 0, 0);
      dBodySetForce(finger_body[f], 0, 0, 0);
      dBodySetTorque(finger_body[f], 0, 0, 0);
    }
    // Joints are created in the open pose, so slider position 0 means "open".
    const Eigen::Vector3d jaw_axis = frames.ee.linear().col(1);
    jaw_a = dJointCreateSlider(world, nullptr);
    dJointAttach(jaw_a, finger_body[0], link_body[kJointCount - 1]);
    dJointSetSliderAxis(jaw_a, jaw_axis.x(), jaw_axis.y(), jaw_axis.z());
    dJointSetSliderParam(jaw_a, dParamLoStop, -0.01);
    dJointSetSliderParam(jaw_a, dParamHiStop, 0.5 * params.max_opening_m + 0.01);
    jaw_b = dJointCreateSlider(world, nullptr);
    dJointAttach(jaw_b, finger_body[1], finger_body[0]);
    dJointSetSliderAxis(jaw_b, jaw_axis.x(), jaw_axis.y(), jaw_axis.z());
    dJointSetSliderParam(jaw_b, dParamLoStop, -params.max_opening_m);
    dJointSetSliderParam(jaw_b, dParamHiStop, 0.0);
    drive_jaw();
  }

  double opening_m() const { return params.max_opening_m + dJointGetSliderPosition(jaw_b); }

  void drive_jaw() {
    const double b = dJointGetSliderPosition(jaw_b);  // opening - max opening
    dJointSetSliderParam(jaw_b, dParamVel, close_command ? -params.jaw_speed_mps : params.jaw_speed_mps);
    dJointSetSliderParam(jaw_b, dParamFMax, close_command ? params.grip_force_n : params.jaw_open_force_n);
    // Finger A keeps the jaw centred on the palm: its target is half of B's travel.
    const double a_error_m = -0.5 * b - dJointGetSliderPosition(jaw_a);
    const double a_vel = std::clamp(a_error_m / (5.0 * kPhysicsDtS), -0.5, 0.5);
    dJointSetSliderParam(jaw_a, dParamVel, a_vel);
    dJointSetSliderParam(jaw_a, dParamFMax, params.jaw_centering_force_n);
  }

  // Joint set-point for the next substep: a cubic from (plan_q0, plan_qd0) to (q_goal, 0) over
  // plan_duration_s, then a per-substep speed limit.
  Joints next_joints() {
    plan_t_s += kPhysicsDtS;
    Joints desired = q_goal;
    if (plan_t_s < plan_duration_s) {
      const double s = plan_t_s / plan_duration_s;
      const double h00 = 2 * s * s * s - 3 * s * s + 1, h10 = s * s * s - 2 * s * s + s, h01 = -2 * s * s * s + 3 * s * s;
      desired = h00 * plan_q0 + h10 * plan_duration_s * plan_qd0 + h01 * q_goal;
    }
    const double max_step = params.joint_speed_limit_radps * kPhysicsDtS;
    return q + (desired - q).cwiseMax(-max_step).cwiseMin(max_step);
  }

  void substep() {
    const Joints q_next = next_joints();
    robot::ArmFrames next;
    robot::forward_kinematics(q_next, &next);
    place_links(frames, next, kPhysicsDtS);
    drive_jaw();
    touches_receptacle.fill(0);
    touches_robot.fill(false);
    for (auto& f : finger_force_n) f = {0.0, 0.0};
    feedback_used = 0;
    dSpaceCollide(space, this, &Impl::near_callback);
    dWorldStep(world, kPhysicsDtS);
    dJointGroupEmpty(contact_group);
    limit_object_speeds();
    for (int i = 0; i < feedback_used; ++i) {
      const FeedbackOwner& o = feedback_owner[i];
      const Eigen::Vector3d f(feedback[i].f1[0], feedback[i].f1[1], feedback[i].f1[2]);
      finger_force_n[o.object][o.finger] += std::abs(f.dot(o.normal));
    }
    qd = (q_next - q) / kPhysicsDtS;
    q = q_next;
    frames = next;
    ++substeps;
  }

  // Nothing in the cell legitimately moves faster than this; a solver blow-up (an object pinched
  // between the kinematic arm and something static) is capped instead of flinging the object away.
  void limit_object_speeds() {
    constexpr double kMaxSpeedMps = 3.0, kMaxSpinRadps = 60.0;
    for (const ObjectSlot& o : objects) {
      const dReal* v = dBodyGetLinearVel(o.body);
      const double speed = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      if (speed > kMaxSpeedMps) {
        const double k = kMaxSpeedMps / speed;
        dBodySetLinearVel(o.body, v[0] * k, v[1] * k, v[2] * k);
      }
      const dReal* w = dBodyGetAngularVel(o.body);
      const double spin = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
      if (spin > kMaxSpinRadps) {
        const double k = kMaxSpinRadps / spin;
        dBodySetAngularVel(o.body, w[0] * k, w[1] * k, w[2] * k);
      }
    }
  }

  static void near_callback(void* data, dGeomID g1, dGeomID g2) {
    static_cast<Impl*>(data)->collide_pair(g1, g2);
  }

  // Keeps the `keep` most spread-out contacts (deepest first, then farthest from those kept).
  int reduce_contacts(int n, int keep) {
    if (n <= keep) return n;
    int deepest = 0;
    for (int i = 1; i < n; ++i)
      if (contact_buffer[i].geom.depth > contact_buffer[deepest].geom.depth) deepest = i;
    std::swap(contact_buffer[0], contact_buffer[deepest]);
    for (int k = 1; k < keep; ++k) {
      int best = k;
      double best_d2 = -1.0;
      for (int i = k; i < n; ++i) {
        double d2_min = 1e30;
        for (int j = 0; j < k; ++j) {
          double d2 = 0.0;
          for (int c = 0; c < 3; ++c) {
            const double d = contact_buffer[i].geom.pos[c] - contact_buffer[j].geom.pos[c];
            d2 += d * d;
          }
          d2_min = std::min(d2_min, d2);
        }
        if (d2_min > best_d2) {
          best_d2 = d2_min;
          best = i;
        }
      }
      std::swap(contact_buffer[k], contact_buffer[best]);
    }
    return keep;
  }

  void collide_pair(dGeomID g1, dGeomID g2) {
    const GeomInfo* a = static_cast<const GeomInfo*>(dGeomGetData(g1));
    const GeomInfo* b = static_cast<const GeomInfo*>(dGeomGetData(g2));
    assert(a != nullptr && b != nullptr);
    // Order pairs as object-first, else finger-first (finger vs table).
    if ((b->role == Role::Object && a->role != Role::Object) || (b->role == Role::Finger && a->role != Role::Object)) {
      std::swap(g1, g2);
      std::swap(a, b);
    }
    if (b->disc) {
      // Skip the pair unless the other geom's bounding box reaches over the disc.
      dReal box[6];
      dGeomGetAABB(g1, box);
      const double nx = std::clamp(b->disc_x, static_cast<double>(box[0]), static_cast<double>(box[1]));
      const double ny = std::clamp(b->disc_y, static_cast<double>(box[2]), static_cast<double>(box[3]));
      if (std::hypot(nx - b->disc_x, ny - b->disc_y) > b->disc_r) return;
    }
    const int max_n = std::min(params.max_contacts, kMaxPairContacts);
    int n = dCollide(g1, g2, max_n, &contact_buffer[0].geom, sizeof(dContact));
    if (n <= 0) return;
    if (b->disc) {
      int kept = 0;
      for (int i = 0; i < n; ++i) {
        const double dx = contact_buffer[i].geom.pos[0] - b->disc_x, dy = contact_buffer[i].geom.pos[1] - b->disc_y;
        if (dx * dx + dy * dy <= (b->disc_r + 1e-4) * (b->disc_r + 1e-4)) contact_buffer[kept++] = contact_buffer[i];
      }
      n = kept;
      if (n == 0) return;
    }
    n = reduce_contacts(n, std::max(1, params.kept_contacts));
    const bool object = a->role == Role::Object;
    const bool support = object && (b->role == Role::Table || b->role == Role::Receptacle || b->role == Role::Object);
    // Rolling friction only where the support is a point or a line (spheres, lying cylinders):
    // flat contacts cannot roll, and each rolling contact costs three more constraint rows.
    const bool rolling = support && n <= 2 && params.rolling_friction > 0.0;
    const double mu = std::sqrt(a->friction * b->friction);
    dBodyID body1 = dGeomGetBody(g1), body2 = dGeomGetBody(g2);
    for (int i = 0; i < n; ++i) {
      dContact& c = contact_buffer[i];
      c.surface.mode = dContactApprox1 | dContactSoftCFM | dContactSoftERP | (rolling ? dContactRolling : 0);
      c.surface.mu = mu;
      // Fingertips on the table: softer, so a palm driven down does not build up huge forces.
      c.surface.soft_cfm = a->role == Role::Finger ? 10.0 * params.soft_cfm : params.soft_cfm;
      c.surface.soft_erp = params.soft_erp;
      c.surface.bounce = 0.0;
      c.surface.rho = c.surface.rho2 = c.surface.rhoN = params.rolling_friction;
      dJointID j = dJointCreateContact(world, contact_group, &c);
      dJointAttach(j, body1, body2);
      if (object && b->role == Role::Finger && feedback_used < kMaxFeedback) {
        dJointSetFeedback(j, &feedback[feedback_used]);
        feedback_owner[feedback_used] = {a->index, b->index,
                                         Eigen::Vector3d(c.geom.normal[0], c.geom.normal[1], c.geom.normal[2])};
        ++feedback_used;
      }
    }
    if (!object) return;
    if (b->role == Role::Receptacle) touches_receptacle[a->index] |= 1u << b->index;
    if (b->role == Role::Finger || b->role == Role::Arm) touches_robot[a->index] = true;
  }

  // Height of the support under (x, y): the table, or the top of a receptacle containing the point.
  double support_z(double x, double y) const {
    double z = 0.0;
    for (int r = 0; r < static_cast<int>(receptacles.size()); ++r) {
      const ReceptacleSlot& rec = receptacles[r];
      const Eigen::Vector3d local = rec.pose.inverse() * Eigen::Vector3d(x, y, rec.pose.translation().z());
      const Eigen::Vector3d half = rec.spec.shape.half_extents_m();
      const bool disc = rec.spec.shape.kind == CollisionShape::Kind::Cylinder && rec.spec.shape.axis == 'z';
      const bool inside = disc ? local.head<2>().norm() <= rec.spec.shape.radius_m
                               : std::abs(local.x()) <= half.x() && std::abs(local.y()) <= half.y();
      if (inside) z = std::max(z, rec.pose.translation().z() + half.z());
    }
    return z;
  }

  Eigen::Isometry3d resting_pose(const CollisionShape& shape, double x, double y, double yaw) const {
    return make_pose({x, y, support_z(x, y) + shape.half_extents_m().z()},
                     Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix());
  }

  void clamp_target(Eigen::Isometry3d* t) const {
    Eigen::Matrix3d r = t->linear();
    // Tilt of the approach axis (ee z) from straight down.
    const Eigen::Vector3d down(0, 0, -1);
    const Eigen::Vector3d z_axis = r.col(2);
    const double tilt = std::acos(std::clamp(z_axis.dot(down), -1.0, 1.0));
    if (tilt > kMaxTiltRad) {
      Eigen::Vector3d axis = z_axis.cross(down);
      if (axis.norm() < 1e-9) axis = r.col(0);  // upside down: any horizontal axis
      r = Eigen::AngleAxisd(tilt - kMaxTiltRad, axis.normalized()).toRotationMatrix() * r;
    }
    // Yaw (of the frame brought to top-down by the shortest rotation) relative to the radial
    // direction from the base.
    {
      const Eigen::Vector3d zc = r.col(2);
      const double tilt_now = std::acos(std::clamp(zc.dot(down), -1.0, 1.0));
      Eigen::Matrix3d level = r;
      const Eigen::Vector3d axis = zc.cross(down);
      if (axis.norm() > 1e-9) level = Eigen::AngleAxisd(tilt_now, axis.normalized()).toRotationMatrix() * r;
      const double yaw = std::atan2(level(1, 0), level(0, 0));
      const Eigen::Vector3d p = t->translation();
      const double radial = std::atan2(p.y() - kRobotBaseXY.y(), p.x() - kRobotBaseXY.x());
      const double rel = std::remainder(yaw - radial, 2 * M_PI);
      const double rel_clamped = std::clamp(rel, -kMaxYawFromRadialRad, kMaxYawFromRadialRad);
      if (rel_clamped != rel)
        r = Eigen::AngleAxisd(rel_clamped - rel, Eigen::Vector3d::UnitZ()).toRotationMatrix() * r;
    }
    t->linear() = r;
    Eigen::Vector3d p = t->translation();
    const Eigen::Vector3d shoulder = robot::shoulder_position_world();
    for (int pass = 0; pass < 2; ++pass) {
      p.x() = std::clamp(p.x(), kTargetMinX, kTargetMaxX);
      p.y() = std::clamp(p.y(), -kTargetMaxAbsY, kTargetMaxAbsY);
      p.z() = std::clamp(p.z(), kTargetMinZ, kTargetMaxZ);
      const Eigen::Vector3d wrist = p - robot::kWristToGraspM * r.col(2);
      const Eigen::Vector3d from_shoulder = wrist - shoulder;
      const double reach = from_shoulder.norm();
      if (reach > robot::kMaxWristReachM) p -= (reach - robot::kMaxWristReachM) * from_shoulder / reach;
      else if (reach < robot::kMinWristReachM && reach > 1e-9)
        p += (robot::kMinWristReachM - reach) * from_shoulder / reach;
    }
    p.z() = std::max(p.z(), kTargetMinZ);
    t->translation() = p;
  }

  void destroy_scene() {
    for (ObjectSlot& o : objects) {
      for (int g = 0; g < o.geom_count; ++g) dGeomDestroy(o.geoms[g]);
      dBodyDestroy(o.body);
    }
    objects.clear();
    for (ReceptacleSlot& r : receptacles) dGeomDestroy(r.geom);
    receptacles.clear();
    geom_count = robot_geom_count;
  }
};

void check_eigen_abi(std::size_t caller_alignment, const char* what) {
  if (caller_alignment != alignof(Eigen::Isometry3d))
    throw std::logic_error(std::string(what) + ": the caller was compiled with Eigen alignment " +
                           std::to_string(caller_alignment) + " but ttvla_sim with " +
                           std::to_string(alignof(Eigen::Isometry3d)) +
                           ": build every target that includes ttvla/sim headers with the same -march (TTVLA_SIMD)");
}

PhysicsWorld::PhysicsWorld(const PhysicsParams& params, std::size_t caller_eigen_alignment)
    : impl_(std::make_unique<Impl>()) {
  check_eigen_abi(caller_eigen_alignment, "PhysicsWorld");
  ensure_ode_initialised();
  if (!(params.grip_force_n > 0) || !(params.max_opening_m > 0) || params.max_contacts < 1 ||
      !(params.joint_speed_limit_radps > 0))
    throw std::invalid_argument("PhysicsWorld: invalid parameters");
  Impl& m = *impl_;
  m.params = params;
  m.objects.reserve(kMaxObjects);
  m.receptacles.reserve(kMaxReceptacles);
  m.world = dWorldCreate();
  dWorldSetGravity(m.world, 0, 0, params.gravity_mps2);
  dWorldSetERP(m.world, 0.2);
  dWorldSetCFM(m.world, 1e-9);
  // Penetrations (an asset spawned overlapping another, a teleport) resolve gently, not by ejection.
  dWorldSetContactMaxCorrectingVel(m.world, 0.1);
  dWorldSetContactSurfaceLayer(m.world, 0.0002);
  dWorldSetAutoDisableFlag(m.world, 0);
  m.space = dSimpleSpaceCreate(nullptr);  // deterministic pair order; ~20 geoms
  m.contact_group = dJointGroupCreate(0);
  m.build_robot();
  reset();
}

PhysicsWorld::~PhysicsWorld() {
  Impl& m = *impl_;
  m.destroy_scene();
  dJointGroupDestroy(m.contact_group);
  dSpaceDestroy(m.space);
  dWorldDestroy(m.world);
}

const PhysicsParams& PhysicsWorld::params() const { return impl_->params; }

void PhysicsWorld::reset(const std::array<double, kJointCount>& joint_offsets_rad) {
  Impl& m = *impl_;
  ensure_ode_initialised();
  m.destroy_scene();
  dJointGroupEmpty(m.contact_group);
  Joints q0 = robot::home_joints();
  for (int i = 0; i < kJointCount; ++i) q0[i] += joint_offsets_rad[i];
  m.reset_robot(robot::clamp_to_limits(q0));
  m.touches_receptacle.fill(0);
  m.touches_robot.fill(false);
  for (auto& f : m.finger_force_n) f = {0.0, 0.0};
  m.feedback_used = 0;
}

int PhysicsWorld::add_object(const ObjectSpec& spec, double x_m, double y_m, double yaw_rad) {
  Impl& m = *impl_;
  if (static_cast<int>(m.objects.size()) >= kMaxObjects) throw std::runtime_error("PhysicsWorld: too many objects");
  if (!(spec.mass_kg > 0)) throw std::invalid_argument("PhysicsWorld: object '" + spec.id + "' needs a positive mass");
  const CollisionShape& s = spec.shape;
  using Kind = CollisionShape::Kind;
  Impl::ObjectSlot slot;
  slot.spec = spec;
  slot.body = dBodyCreate(m.world);
  dMass mass;
  const int direction = s.axis == 'x' ? 1 : s.axis == 'y' ? 2 : 3;
  const Eigen::Isometry3d axis_pose = make_pose(Eigen::Vector3d::Zero(), z_to_axis(s.axis));
  switch (s.kind) {
    case Kind::Box:
      dMassSetBoxTotal(&mass, spec.mass_kg, s.box_size_m.x(), s.box_size_m.y(), s.box_size_m.z());
      slot.geoms[slot.geom_count++] = dCreateBox(m.space, s.box_size_m.x(), s.box_size_m.y(), s.box_size_m.z());
      break;
    case Kind::Sphere:
      dMassSetSphereTotal(&mass, spec.mass_kg, s.radius_m);
      slot.geoms[slot.geom_count++] = dCreateSphere(m.space, s.radius_m);
      break;
    case Kind::Cylinder:
      dMassSetCylinderTotal(&mass, spec.mass_kg, direction, s.radius_m, s.length_m);
      slot.geoms[slot.geom_count++] = dCreateCylinder(m.space, s.radius_m, s.length_m);
      break;
    case Kind::Capsule:
      // A cylinder plus two end spheres: ODE's capsule-box test gives a single contact for a
      // capsule lying on a face (it rocks on plates and pivots in the jaw); cylinder-box gives a line.
      dMassSetCapsuleTotal(&mass, spec.mass_kg, direction, s.radius_m, s.length_m);
      slot.geoms[slot.geom_count++] = dCreateCylinder(m.space, s.radius_m, s.length_m);
      slot.geoms[slot.geom_count++] = dCreateSphere(m.space, s.radius_m);
      slot.geoms[slot.geom_count++] = dCreateSphere(m.space, s.radius_m);
      break;
  }
  dBodySetMass(slot.body, &mass);
  const int index = static_cast<int>(m.objects.size());
  for (int g = 0; g < slot.geom_count; ++g) {
    dGeomSetBody(slot.geoms[g], slot.body);
    if (s.kind == Kind::Cylinder || (s.kind == Kind::Capsule && g == 0)) set_geom_offset(slot.geoms[g], axis_pose);
    if (s.kind == Kind::Capsule && g > 0) {
      const Eigen::Vector3d end = (g == 1 ? 0.5 : -0.5) * s.length_m * shape_axis_local(s);
      dGeomSetOffsetPosition(slot.geoms[g], end.x(), end.y(), end.z());
    }
    Impl::set_bits(slot.geoms[g], kCatObject, kCatTable | kCatReceptacle | kCatObject | kCatFinger | kCatArm);
    GeomInfo info;
    info.role = Role::Object;
    info.index = index;
    info.friction = spec.friction;
    m.new_geom_info(slot.geoms[g], info);
  }
  set_body_pose(slot.body, m.resting_pose(s, x_m, y_m, yaw_rad));
  m.objects.push_back(slot);
  return index;
}

int PhysicsWorld::add_receptacle(const ReceptacleSpec& spec, double x_m, double y_m, double yaw_rad) {
  Impl& m = *impl_;
  if (static_cast<int>(m.receptacles.size()) >= kMaxReceptacles)
    throw std::runtime_error("PhysicsWorld: too many receptacles");
  const CollisionShape& s = spec.shape;
  using Kind = CollisionShape::Kind;
  Impl::ReceptacleSlot slot;
  slot.spec = spec;
  slot.pose = make_pose({x_m, y_m, s.half_extents_m().z()},
                        Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix());
  GeomInfo info;
  info.role = Role::Receptacle;
  info.index = static_cast<int>(m.receptacles.size());
  info.friction = spec.friction;
  Eigen::Isometry3d geom_pose = slot.pose;
  switch (s.kind) {
    case Kind::Box:
      slot.geom = dCreateBox(m.space, s.box_size_m.x(), s.box_size_m.y(), s.box_size_m.z());
      break;
    case Kind::Sphere:
      slot.geom = dCreateSphere(m.space, s.radius_m);
      break;
    case Kind::Cylinder:
      if (s.axis == 'z') {
        // ODE's cylinder-cylinder and cylinder-capsule tests give one contact for a lying object
        // on a disc (it rocks): collide with the bounding box and keep contacts over the disc.
        slot.geom = dCreateBox(m.space, 2 * s.radius_m, 2 * s.radius_m, s.length_m);
        info.disc = true;
        info.disc_x = x_m;
        info.disc_y = y_m;
        info.disc_r = s.radius_m;
      } else {
        slot.geom = dCreateCylinder(m.space, s.radius_m, s.length_m);
        geom_pose.linear() = geom_pose.linear() * z_to_axis(s.axis);
      }
      break;
    case Kind::Capsule:
      slot.geom = dCreateCapsule(m.space, s.radius_m, s.length_m);
      geom_pose.linear() = geom_pose.linear() * z_to_axis(s.axis);
      break;
  }
  dMatrix3 r;
  to_ode(geom_pose.linear(), r);
  dGeomSetPosition(slot.geom, geom_pose.translation().x(), geom_pose.translation().y(), geom_pose.translation().z());
  dGeomSetRotation(slot.geom, r);
  Impl::set_bits(slot.geom, kCatReceptacle, kCatObject);
  m.new_geom_info(slot.geom, info);
  m.receptacles.push_back(slot);
  return info.index;
}

void PhysicsWorld::settle(int substeps) {
  ensure_ode_initialised();
  for (int i = 0; i < substeps; ++i) impl_->substep();
}

void PhysicsWorld::apply_action(const Action& action) {
  Impl& m = *impl_;
  Eigen::Vector3d d = action.translation_m();
  Eigen::Vector3d w = action.rotation_axis_angle_rad();
  if (!d.allFinite()) d.setZero();
  if (!w.allFinite()) w.setZero();
  if (d.norm() > kMaxTranslationPerStepM) d *= kMaxTranslationPerStepM / d.norm();
  if (w.norm() > kMaxRotationPerStepRad) w *= kMaxRotationPerStepRad / w.norm();
  Eigen::Isometry3d t = m.target;
  t.translation() += d;
  if (w.norm() > 0.0) t.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix() * t.linear();
  // Re-orthonormalise so that many small rotations do not drift.
  t.linear() = Eigen::Quaterniond(t.linear()).normalized().toRotationMatrix();
  m.clamp_target(&t);
  m.target = t;
  const robot::IkResult ik = robot::solve_ik(t, m.q_goal);
  m.q_goal = ik.q;
  m.plan_q0 = m.q;
  m.plan_qd0 = m.qd;
  m.plan_t_s = 0.0;
  const double largest_move = (m.q_goal - m.q).cwiseAbs().maxCoeff();
  m.plan_duration_s = std::max(m.params.motion_time_s, 1.5 * largest_move / m.params.joint_speed_limit_radps);
  m.close_command = action.close_gripper();
}

void PhysicsWorld::step_control() {
  ensure_ode_initialised();
  for (int i = 0; i < kSubstepsPerControl; ++i) impl_->substep();
}

void PhysicsWorld::teleport_object(int object, double x_m, double y_m, double yaw_rad) {
  Impl& m = *impl_;
  assert(object >= 0 && object < object_count());
  const Impl::ObjectSlot& o = m.objects.at(object);
  set_body_pose(o.body, m.resting_pose(o.spec.shape, x_m, y_m, yaw_rad));
  dBodySetLinearVel(o.body, 0, 0, 0);
  dBodySetAngularVel(o.body, 0, 0, 0);
  dBodyEnable(o.body);
}

Eigen::Isometry3d PhysicsWorld::ee_pose() const { return impl_->frames.ee; }
Eigen::Isometry3d PhysicsWorld::ee_target() const { return impl_->target; }

std::array<double, kJointCount> PhysicsWorld::joint_positions_rad() const {
  std::array<double, kJointCount> q{};
  for (int i = 0; i < kJointCount; ++i) q[i] = impl_->q[i];
  return q;
}

double PhysicsWorld::gripper_opening_m() const { return impl_->opening_m(); }
bool PhysicsWorld::gripper_close_commanded() const { return impl_->close_command; }

Proprio PhysicsWorld::proprio() const {
  const Eigen::Isometry3d ee = ee_pose();
  Eigen::Quaterniond q(ee.linear());
  const Eigen::Quaterniond home(robot::top_down_rotation(0.0));
  if (q.dot(home) < 0.0) q.coeffs() = -q.coeffs();
  return {static_cast<float>(ee.translation().x()), static_cast<float>(ee.translation().y()),
          static_cast<float>(ee.translation().z()), static_cast<float>(q.w()), static_cast<float>(q.x()),
          static_cast<float>(q.y()), static_cast<float>(q.z()), static_cast<float>(gripper_opening_m())};
}

int PhysicsWorld::object_count() const { return static_cast<int>(impl_->objects.size()); }
int PhysicsWorld::receptacle_count() const { return static_cast<int>(impl_->receptacles.size()); }

Eigen::Isometry3d PhysicsWorld::object_pose(int object) const { return body_pose(impl_->objects.at(object).body); }

Eigen::Vector3d PhysicsWorld::object_linear_velocity(int object) const {
  const dReal* v = dBodyGetLinearVel(impl_->objects.at(object).body);
  return {v[0], v[1], v[2]};
}

Eigen::Isometry3d PhysicsWorld::receptacle_pose(int receptacle) const {
  return impl_->receptacles.at(receptacle).pose;
}
const ObjectSpec& PhysicsWorld::object_spec(int object) const { return impl_->objects.at(object).spec; }
const ReceptacleSpec& PhysicsWorld::receptacle_spec(int receptacle) const {
  return impl_->receptacles.at(receptacle).spec;
}

bool PhysicsWorld::object_touches_receptacle(int object, int receptacle) const {
  assert(object >= 0 && object < object_count() && receptacle >= 0 && receptacle < receptacle_count());
  return (impl_->touches_receptacle.at(object) >> receptacle) & 1u;
}

bool PhysicsWorld::object_touches_gripper(int object) const { return impl_->touches_robot.at(object); }

double PhysicsWorld::object_grip_force_n(int object) const {
  const auto& f = impl_->finger_force_n.at(object);
  return std::min(f[0], f[1]);
}

bool PhysicsWorld::object_grasped(int object) const {
  const Impl& m = *impl_;
  return m.close_command && m.opening_m() > kGraspMinOpeningM &&
         object_grip_force_n(object) >= kGraspForceFraction * m.params.grip_force_n;
}

double PhysicsWorld::receptacle_top_z_m(int receptacle) const {
  const Impl::ReceptacleSlot& r = impl_->receptacles.at(receptacle);
  return r.pose.translation().z() + shape_support_world_m(r.spec.shape, r.pose, Eigen::Vector3d::UnitZ());
}

SuccessCheck PhysicsWorld::check_placement(int object, int receptacle) const {
  SuccessCheck check;
  const Eigen::Isometry3d o = object_pose(object);
  const Eigen::Isometry3d r = receptacle_pose(receptacle);
  const Eigen::Vector3d rec_half = receptacle_spec(receptacle).shape.half_extents_m();
  const Eigen::Vector3d obj_half = object_spec(object).shape.half_extents_m();
  // Half-height of the object's world bounding box: its lowest point is this far below its centre.
  const double obj_half_height = o.linear().row(2).cwiseAbs().dot(obj_half);
  check.xy_distance_m = (o.translation() - r.translation()).head<2>().norm();
  check.xy_limit_m = std::max(rec_half.x(), rec_half.y()) + kSuccessXyMarginM;
  check.height_above_top_m = o.translation().z() - obj_half_height - receptacle_top_z_m(receptacle);
  check.in_contact = object_touches_receptacle(object, receptacle);
  check.released = !gripper_close_commanded() && !object_touches_gripper(object);
  if (check.xy_distance_m > check.xy_limit_m) check.reason = "object not over the receptacle";
  else if (check.height_above_top_m > kSuccessMaxHeightM) check.reason = "object too high above the receptacle";
  else if (!check.in_contact) check.reason = "object not touching the receptacle";
  else if (!check.released) check.reason = "object still held";
  check.success = check.reason.empty();
  return check;
}

long long PhysicsWorld::substeps_run() const { return impl_->substeps; }

std::array<double, kJointCount> PhysicsWorld::home_joint_positions_rad() {
  std::array<double, kJointCount> q{};
  for (int i = 0; i < kJointCount; ++i) q[i] = robot::home_joints()[i];
  return q;
}

Eigen::Isometry3d PhysicsWorld::home_ee_pose() { return robot::ee_pose(robot::home_joints()); }

std::vector<LinkVisual> PhysicsWorld::robot_visuals() const {
  const Impl& m = *impl_;
  std::vector<LinkVisual> out;
  out.reserve(link_parts().size() + 2);
  const Eigen::Isometry3d base = robot::world_from_base();
  for (const LinkPart& part : link_parts()) {
    LinkVisual v;
    v.shape = part.shape;
    v.world_from_link = (part.frame < 0 ? base : m.frames.joint[part.frame]) * part.frame_from_part;
    out.push_back(v);
  }
  for (int f = 0; f < 2; ++f) {
    LinkVisual v;
    v.shape = box_shape(kPadWidthM, kPadThicknessM, kPadLengthM);
    v.world_from_link = body_pose(m.finger_body[f]);
    v.color_rgb = Eigen::Vector3f(0.55f, 0.55f, 0.58f);
    out.push_back(v);
  }
  return out;
}

}  // namespace ttvla::sim
