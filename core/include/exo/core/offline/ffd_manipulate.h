// exo/core/offline/ffd_manipulate.h — direct manipulation of FFD lattices (Hsu, Hughes & Kaufman
// 1992, "Direct manipulation of free-form deformations").
//
// The deformed position of an object point is affine in the control points, q = B p + offset
// (B the row of basis products, FfdControlWeights). Given point constraints {point, target} the
// control point displacement of least norm that moves the points to their targets is
//   ΔP = B⁺ ΔQ,  ΔQ = targets − current deformed positions,
// B the #constraints by #free-control-points matrix (control points held fixed are its dropped
// columns). B⁺ is applied through Eigen's CompleteOrthogonalDecomposition, whose solve() is the
// minimum-norm least-squares solution: targets are met exactly when the system allows (full row
// rank), and in the least-squares sense when not.
#pragma once

#include <Eigen/Core>

#include <span>
#include <vector>

#include "exo/core/ffd.h"

namespace exo::core {

struct FfdConstraint {
  Eigen::Vector3d point;   ///< a point of the object, world, at rest (embedded in the lattice)
  Eigen::Vector3d target;  ///< where its image should go, world
};

/// What the solve did (Ceres-style summary).
struct FfdManipulationSummary {
  int constraints = 0;
  int free_control_points = 0;
  int rank = 0;                 ///< rank of B
  bool exact = false;           ///< all targets met (residual below 1e-5 of the lattice size: float control points)
  double max_residual = 0.0;    ///< max |q − target| after the solve, world units
  double displacement_norm = 0.0;  ///< ‖ΔP‖ (Frobenius)
};

/// Moves `control_points` (in/out, ControlPointCount(), flattened order, world) by the least-norm
/// ΔP that takes each constraint point to its target; control points listed in `fixed` stay put.
/// @param[in] fixed indices into control_points (each in range; duplicates allowed)
FfdManipulationSummary ManipulateFfd(const FfdLattice& lattice, std::span<Vec3f> control_points,
                                     std::span<const FfdConstraint> constraints, std::span<const int> fixed);

/// The #constraints by ControlPointCount() matrix B of basis products (row c: the weights of
/// every control point at constraints[c].point).
Eigen::MatrixXd FfdConstraintMatrix(const FfdLattice& lattice, std::span<const FfdConstraint> constraints);

}  // namespace exo::core
