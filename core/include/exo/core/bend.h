// exo/core/bend.h — Barr's bend (Barr 1984, "Global and local deformations of solid primitives")
// in its usual textbook form, in a local frame: z the long axis, y the bending direction,
// x unchanged.
//
// With the bend rate k (`rate`), θ = k·(min(z, zmax) − zmin) and R = y0 − y:
//   z < zmin:          y' = y,                                z' = z
//   zmin ≤ z ≤ zmax:   y' = y0 − R cos θ,                     z' = zmin + R sin θ
//   z > zmax:          y' = y0 − R cos θ + (z − zmax) sin θ,  z' = zmin + R sin θ + (z − zmax) cos θ
// The three cases agree at z = zmin (θ = 0) and z = zmax, so the map is continuous. The bent
// region wraps around the centre line (y0, zmin) at radius R; k·R = 1 keeps lengths along z.
// Jacobian of (y, z) ↦ (y', z') (x' = x):
//   bent region:  [[cos θ, k R sin θ], [−sin θ, k R cos θ]],  det J = k R
//   beyond zmax:  [[cos θ, sin θ], [−sin θ, cos θ]],          det J = 1
#pragma once

#include <span>
#include <string>

#include "exo/core/frame.h"
#include "exo/core/global_deformation.h"
#include "exo/core/mesh.h"

namespace exo::core {

struct BendParams {
  LocalFrame frame;     ///< world_from_local
  float zmin = 0.0f;    ///< start of the bent region along local z
  float zmax = 1.0f;    ///< end of the bent region; zmax > zmin
  float y0 = 1.0f;      ///< the bend centre's local y (the centre line is y = y0, z = zmin)
  float rate = 1.0f;    ///< k: radians per unit length of z; nonzero (k = 0 collapses [zmin, zmax])

  /// False (with a reason) for zmax <= zmin, rate 0 or non-finite values.
  bool IsValid(std::string* error) const;
  /// The bend of one local point and, optionally, its Jacobian (local frame).
  Vec3f Map(const Vec3f& local, Eigen::Matrix3f* jacobian = nullptr) const;
};

/// Bends positions (and optionally normals) of a vertex range (see global_deformation.h).
using BendJob = GlobalDeformationJob<BendParams>;
extern template struct GlobalDeformationJob<BendParams>;

}  // namespace exo::core
