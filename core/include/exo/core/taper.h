// exo/core/taper.h — Barr's taper (Barr 1984, "Global and local deformations of solid
// primitives"), in a local frame.
//
// Along the local axis a (z by default) the two other local coordinates are scaled by
//   s(z) = s0 + (s1 − s0)·clamp((z − z0)/(z1 − z0), 0, 1),
// so with range = the bounds along a and scale = [1, 0] this is the classic taper
// s(z) = (max z − z)/(max z − min z). Jacobian (axis z, inside the range, s' = (s1−s0)/(z1−z0)):
//   J = [[s, 0, x s'], [0, s, y s'], [0, 0, 1]], det J = s².
#pragma once

#include <span>
#include <string>

#include "exo/core/frame.h"
#include "exo/core/global_deformation.h"
#include "exo/core/mesh.h"

namespace exo::core {

struct TaperParams {
  LocalFrame frame;   ///< world_from_local
  int axis = 2;       ///< 0, 1, 2 for x, y, z (local)
  float z0 = 0.0f;    ///< range start along the axis (local)
  float z1 = 1.0f;    ///< range end; z1 != z0
  float s0 = 1.0f;    ///< scale at z0
  float s1 = 0.0f;    ///< scale at z1

  /// False (with a reason) for a zero-length range, an axis outside 0..2 or non-finite values.
  bool IsValid(std::string* error) const;
  /// The taper of one local point and, optionally, its Jacobian (local frame).
  Vec3f Map(const Vec3f& local, Eigen::Matrix3f* jacobian = nullptr) const;
};

/// Tapers positions (and optionally normals) of a vertex range (see global_deformation.h).
using TaperJob = GlobalDeformationJob<TaperParams>;
extern template struct GlobalDeformationJob<TaperParams>;

}  // namespace exo::core
