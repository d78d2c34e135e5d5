// exo/core/frame.h — a local frame (origin + orthonormal axes in world coordinates).
//
// A local point q sits at world_from_local(q) = origin + q.x·x + q.y·y + q.z·z. Barr's
// deformations are written in such a frame (the spec's optional "frame"; default: the world).
#pragma once

#include <Eigen/Core>

namespace exo::core {

struct LocalFrame {
  Eigen::Vector3f origin = Eigen::Vector3f::Zero();
  /// Columns are the frame's x, y, z axes in world coordinates (orthonormal).
  Eigen::Matrix3f axes = Eigen::Matrix3f::Identity();

  Eigen::Vector3f LocalFromWorld(const Eigen::Vector3f& p) const { return axes.transpose() * (p - origin); }
  Eigen::Vector3f WorldFromLocal(const Eigen::Vector3f& q) const { return origin + axes * q; }
  /// Directions (no origin): the linear part.
  Eigen::Vector3f LocalDir(const Eigen::Vector3f& d) const { return axes.transpose() * d; }
  Eigen::Vector3f WorldDir(const Eigen::Vector3f& d) const { return axes * d; }
  bool IsWorld() const { return origin.isZero(0.0f) && axes.isIdentity(0.0f); }
};

}  // namespace exo::core
