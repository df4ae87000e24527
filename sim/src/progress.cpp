// StagedProgress: see progress.h.
#include "ttvla/sim/progress.h"

#include <algorithm>

namespace ttvla::sim {
namespace {

double fraction(double x) { return std::clamp(x, 0.0, 1.0); }

}  // namespace

void StagedProgress::reset(const PhysicsWorld& world) {
  const Eigen::Vector3d object = world.object_pose(0).translation();
  reach0_m_ = std::max(1e-3, (world.ee_pose().translation() - object).norm());
  carry0_m_ = std::max(1e-3, (object - world.receptacle_pose(0).translation()).head<2>().norm());
  object_z0_m_ = object.z();
}

double StagedProgress::operator()(const PhysicsWorld& world) const {
  if (world.check_placement(0, 0).success) return 1.0;
  const Eigen::Vector3d object = world.object_pose(0).translation();
  const double carry =
      fraction(1.0 - (object - world.receptacle_pose(0).translation()).head<2>().norm() / carry0_m_);
  if (world.object_grasped(0))
    return 0.3 + 0.1 * fraction((object.z() - object_z0_m_) / kLiftFullM) + 0.5 * carry;
  const double approach = fraction(1.0 - (world.ee_pose().translation() - object).norm() / reach0_m_);
  return 0.3 * approach + 0.5 * carry;
}

}  // namespace ttvla::sim
