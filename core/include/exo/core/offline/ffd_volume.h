// exo/core/offline/ffd_volume.h — volume-preserving FFD (after Hirota, Maheshwari & Lin 1999,
// "Fast volume-preserving free form deformation using multi-level optimization").
//
// The deformed vertices are affine in the control points, x_v = Σ_k B_k(u_v) P_k + o_v
// (FfdControlWeights), so the signed volume of a closed component, V = Σ_t x_a·(x_b × x_c)/6, is a
// cubic polynomial in them with the analytic gradient ∂V/∂P_k = Σ_v B_k(u_v) ∂V/∂x_v
// (exo/core/offline/mesh_volume.h). Given control points after the user's moves, PreserveFfdVolume
// finds the smallest added displacement δ of the free control points,
//   min ½‖δ‖²  subject to  V_c(P + δ) = V̄_c  for every closed component c,
// by the augmented Lagrangian method: each round minimises ½‖δ/L‖² + Σ_c ½μ_c (h_c + λ_c/μ_c)²,
// h_c = (V_c − V̄_c)/|V̄_c|, with Ceres (Levenberg–Marquardt, CGNR: the normal matrix is the identity
// plus one dense rank-one term per component), then updates λ_c += μ_c h_c. At convergence
// δ = Σ_c ν_c ∇V_c(P + δ): the first-order condition of the least-norm solution.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "exo/core/ffd.h"
#include "exo/core/offline/mesh_volume.h"

namespace exo::core {

struct FfdVolumeOptions {
  double tolerance = 1e-11;  ///< stop when every |V_c − V̄_c| ≤ tolerance·|V̄_c| (double evaluation)
  int max_rounds = 30;       ///< augmented Lagrangian rounds
  int max_iterations = 200;  ///< Levenberg–Marquardt iterations per round
};

struct FfdVolumeSummary {
  std::vector<double> volume_rest;    ///< V̄_c per closed component (the target)
  std::vector<double> volume_before;  ///< V_c with the control points as given
  std::vector<double> volume_after;   ///< V_c with the returned (float) control points, double evaluation
  int free_control_points = 0;        ///< control points allowed to move that some component's vertex depends on
  double displacement_max = 0.0;      ///< max ‖δ_k‖ over the control points, world units
  double displacement_rms = 0.0;      ///< √(Σ‖δ_k‖² / free_control_points)
  int rounds = 0;                     ///< augmented Lagrangian rounds
  int iterations = 0;                 ///< Levenberg–Marquardt iterations, all rounds
  bool converged = false;             ///< every component within tolerance
  std::string message;                ///< Ceres' last message, or why there was nothing to solve
  /// Index of a component whose volume differs from its target while no free control point moves
  /// it (nothing is solved then), or −1.
  int unreachable_component = -1;
};

/// Moves the free control points of `control_points` (in/out, ControlPointCount(), world) by the
/// least-norm δ that restores each component's volume at `rest` (the positions the lattice deforms).
/// @param[in] is_free ControlPointCount() flags: non-zero for the control points the solve may move
/// @param[in] rest    #V positions, world (the mesh the components index)
FfdVolumeSummary PreserveFfdVolume(const FfdLattice& lattice, std::span<const Vec3f> rest,
                                   const ClosedComponents& components, std::span<Vec3f> control_points,
                                   std::span<const std::uint8_t> is_free, const FfdVolumeOptions& options = {});

}  // namespace exo::core
