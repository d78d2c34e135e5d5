// viewer/app/euler.h — Euler angles for display; rotations are stored as quaternions.
//
// Convention: XYZ extrinsic (the joint turns about world-aligned X, then Y, then Z of its parent
// frame), R = Rz(z)·Ry(y)·Rx(x), angles in degrees; y in [−90°, 90°].
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cmath>

namespace exo::viewer {

inline Eigen::Quaternionf QuaternionFromEulerDegrees(const Eigen::Vector3f& xyz) {
  const Eigen::Vector3f r = xyz * static_cast<float>(M_PI / 180.0);
  return (Eigen::AngleAxisf(r.z(), Eigen::Vector3f::UnitZ()) * Eigen::AngleAxisf(r.y(), Eigen::Vector3f::UnitY()) *
          Eigen::AngleAxisf(r.x(), Eigen::Vector3f::UnitX()))
      .normalized();
}

/// The inverse of QuaternionFromEulerDegrees (at gimbal lock, y = ±90°, x takes the whole turn).
inline Eigen::Vector3f EulerDegreesFromQuaternion(const Eigen::Quaternionf& q) {
  const Eigen::Matrix3f m = q.normalized().toRotationMatrix();
  const float sy = std::clamp(-m(2, 0), -1.0f, 1.0f);
  const float y = std::asin(sy);
  float x, z;
  if (std::abs(sy) < 0.99999f) {
    x = std::atan2(m(2, 1), m(2, 2));
    z = std::atan2(m(1, 0), m(0, 0));
  } else {
    x = std::atan2(-m(1, 2), m(1, 1));
    z = 0.0f;
  }
  return Eigen::Vector3f(x, y, z) * static_cast<float>(180.0 / M_PI);
}

}  // namespace exo::viewer
