// exo/core/twist.h — Barr's twist (Barr 1984, "Global and local deformations of solid
// primitives"), in a local frame.
//
// About the local axis a (z by default) the two other local coordinates (b, c) = (a+1, a+2 mod 3)
// turn by θ = rate·q_a:
//   q'_b = q_b cos θ − q_c sin θ,   q'_c = q_b sin θ + q_c cos θ,   q'_a = q_a,
// so axis z rotates (x, y), axis x rotates (y, z), axis y rotates (z, x). Jacobian (rows/columns
// ordered b, c, a): J = [[cos θ, −sin θ, −rate·q'_c], [sin θ, cos θ, rate·q'_b], [0, 0, 1]],
// det J = 1 (a twist preserves volume).
#pragma once

#include <span>
#include <string>

#include "exo/core/frame.h"
#include "exo/core/global_deformation.h"
#include "exo/core/mesh.h"

namespace exo::core {

struct TwistParams {
  LocalFrame frame;     ///< world_from_local
  int axis = 2;         ///< 0, 1, 2 for x, y, z (local)
  float rate = 1.0f;    ///< k in θ = k·z, radians per unit length along the axis

  /// False (with a reason) for an axis outside 0..2 or non-finite values.
  bool IsValid(std::string* error) const;
  /// The twist of one local point and, optionally, its Jacobian (local frame).
  Vec3f Map(const Vec3f& local, Eigen::Matrix3f* jacobian = nullptr) const;
};

/// Twists positions (and optionally normals) of a vertex range (see global_deformation.h).
using TwistJob = GlobalDeformationJob<TwistParams>;
extern template struct GlobalDeformationJob<TwistParams>;

}  // namespace exo::core
