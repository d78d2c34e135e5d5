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

/// Twists positions (and optionally normals) of a vertex range.
struct TwistJob {
  const TwistParams* params = nullptr;
  std::span<const Vec3f> in_positions;   ///< #V by 3, world
  std::span<Vec3f> out_positions;        ///< #V by 3, world; may not alias in_positions
  std::span<const Vec3f> in_normals;     ///< empty, or #V by 3 unit normals at in_positions
  std::span<Vec3f> out_normals;          ///< empty, or #V by 3

  bool Validate() const;
  bool Run() const;
  std::size_t size() const { return in_positions.size(); }
  TwistJob Slice(std::size_t begin, std::size_t end) const;
};

}  // namespace exo::core
