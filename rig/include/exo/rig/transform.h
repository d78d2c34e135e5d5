// exo/rig/transform.h — a joint's local transform as translation, rotation, scale (glTF's TRS).
//
// The matrix of a TRS is M = T · R · S (glTF 2.0 §3.5.3): scale first, then rotate, then
// translate. Rotations are unit quaternions.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace exo::rig {

/// 4 floats with no alignment requirement (tangents: xyz and the handedness sign w).
using Vec4f = Eigen::Matrix<float, 4, 1, Eigen::DontAlign>;

struct Transform {
  Eigen::Vector3f translation = Eigen::Vector3f::Zero();
  Eigen::Quaternionf rotation = Eigen::Quaternionf::Identity();  ///< unit
  Eigen::Vector3f scale = Eigen::Vector3f::Ones();

  /// parent_from_local = T · R · S (column-major 4×4, last row 0 0 0 1).
  Eigen::Matrix4f Matrix() const {
    Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
    m.topLeftCorner<3, 3>() = rotation.toRotationMatrix() * scale.asDiagonal();
    m.topRightCorner<3, 1>() = translation;
    return m;
  }
};

/// Splits an affine matrix into T · R · S when it has that form (no shear, a positive
/// determinant after taking the scale signs into R); returns false, and a best effort (polar
/// decomposition rotation, column lengths as scale), otherwise.
bool DecomposeTrs(const Eigen::Matrix4f& m, Transform* out);

}  // namespace exo::rig
