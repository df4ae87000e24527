// Conversions between the IDL's Pose3d and Eigen poses (world frame, quaternion w, x, y, z).
#pragma once

#include <ttvla/msg/ttvla.h>

#include <Eigen/Geometry>

namespace ttvla::dds {

inline msg::Pose3d to_msg(const Eigen::Isometry3d& pose) {
  msg::Pose3d out;
  const Eigen::Vector3d& t = pose.translation();
  const Eigen::Quaterniond q(pose.rotation());
  out.position().x(t.x());
  out.position().y(t.y());
  out.position().z(t.z());
  out.orientation().w(q.w());
  out.orientation().x(q.x());
  out.orientation().y(q.y());
  out.orientation().z(q.z());
  return out;
}

inline Eigen::Isometry3d from_msg(const msg::Pose3d& pose) {
  const Eigen::Quaterniond q(pose.orientation().w(), pose.orientation().x(), pose.orientation().y(),
                             pose.orientation().z());
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = q.normalized().toRotationMatrix();
  out.translation() = Eigen::Vector3d(pose.position().x(), pose.position().y(), pose.position().z());
  return out;
}

}  // namespace ttvla::dds
