// Geometry of the collision primitives that the physics and the expert both need: support
// functions (extent of a posed primitive along a direction). Private to ttvla_sim.
#pragma once

#include <Eigen/Geometry>
#include <cmath>

#include "ttvla/sim/catalog.h"

namespace ttvla::sim {

// Unit vector of a cylinder's or capsule's axis in its local frame.
inline Eigen::Vector3d shape_axis_local(const CollisionShape& shape) {
  switch (shape.axis) {
    case 'x': return Eigen::Vector3d::UnitX();
    case 'y': return Eigen::Vector3d::UnitY();
    default: return Eigen::Vector3d::UnitZ();
  }
}

// max over the primitive of dot(direction, point - centre), direction in the primitive's frame
// (unit length).
inline double shape_support_local_m(const CollisionShape& shape, const Eigen::Vector3d& direction) {
  using Kind = CollisionShape::Kind;
  switch (shape.kind) {
    case Kind::Box:
      return 0.5 * (direction.cwiseAbs().dot(shape.box_size_m));
    case Kind::Sphere:
      return shape.radius_m;
    case Kind::Cylinder: {
      const double along = std::abs(direction.dot(shape_axis_local(shape)));
      const double across = std::sqrt(std::max(0.0, 1.0 - along * along));
      return 0.5 * shape.length_m * along + shape.radius_m * across;
    }
    case Kind::Capsule: {
      const double along = std::abs(direction.dot(shape_axis_local(shape)));
      return 0.5 * shape.length_m * along + shape.radius_m;
    }
  }
  return 0.0;
}

// Same, for a primitive at `world_from_shape` and a world direction (unit length).
inline double shape_support_world_m(const CollisionShape& shape, const Eigen::Isometry3d& world_from_shape,
                                    const Eigen::Vector3d& direction_world) {
  return shape_support_local_m(shape, world_from_shape.linear().transpose() * direction_world);
}

}  // namespace ttvla::sim
