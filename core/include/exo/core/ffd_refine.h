// exo/core/ffd_refine.h — refining an FFD lattice without changing its deformation (working at a
// coarser or finer level).
//
// Each operation acts along one axis, line by line of control points, in double:
// - Bezier degree elevation (Farin, "Curves and Surfaces for CAGD", 6.1):
//     Q_i = (i/(n+1)) P_{i−1} + (1 − i/(n+1)) P_i,  i = 0..n+1.
// - Bezier subdivision at τ by de Casteljau: the two sub-lattices cover [0, τ] and [τ, 1] of the
//   axis, each a full Bezier lattice of the same degree with its own origin and axis.
// - B-spline knot insertion (Boehm 1980) of every cell midpoint: the clamped uniform knot vector
//   with c cells becomes the one with 2c cells, so the result is again an FfdLattice.
// The refined lattice maps every point of its box exactly as the original did (to float precision
// of the stored control points).
#pragma once

#include <array>
#include <span>
#include <vector>

#include "exo/core/ffd.h"

namespace exo::core {

/// A lattice and its control points (ControlPointCount() of them, flattened order, world).
struct FfdLatticePoints {
  FfdLattice lattice;
  std::vector<Vec3f> control_points;
};

/// Raises the Bezier degree along `axis` by one (divisions[axis] + 1). Requires a Bezier lattice
/// with divisions[axis] < kFfdMaxDegree.
FfdLatticePoints ElevateBezierDegree(const FfdLattice& lattice, std::span<const Vec3f> control_points, int axis);

/// Splits a Bezier lattice at parameter tau (0 < tau < 1) along `axis` into the sub-lattices over
/// [0, tau] (first) and [tau, 1] (second).
std::array<FfdLatticePoints, 2> SubdivideBezier(const FfdLattice& lattice, std::span<const Vec3f> control_points,
                                                int axis, double tau);

/// Inserts a knot at the middle of every cell of a B-spline lattice along `axis`: 2c cells,
/// divisions[axis] + c control points. Requires 2c <= kFfdMaxCells.
FfdLatticePoints InsertBSplineKnots(const FfdLattice& lattice, std::span<const Vec3f> control_points, int axis);

}  // namespace exo::core
