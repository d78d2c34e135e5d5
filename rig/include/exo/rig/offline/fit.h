// exo/rig/offline/fit.h — fitting pose-space correctives to target shapes (docs/fit.md).
//
// At one pose, the rig's skin is linear in the corrective offsets γ_k of the lattice layers'
// control points (rest frame): P_k = q_k + R_k γ_k (rig.h), every lattice layer is linear in its
// control points (the bound FFD weights) and the blend is linear in the layers. So
//   x(γ) = x(γ₀) + B (γ − γ₀),   B_vk = Σ_l β_lv W_lvk R_k
// up to the contact and volume stage (RigContact), which is left out of B and taken up by outer
// iterations that re-evaluate the rig. The fit minimises, per example,
//   Σ_v ρ(‖x_v(γ) − x̂_v‖²) + λ_s ‖L γ‖² + λ_m ‖γ‖²
// (L the graph Laplacian of each lattice's control point grid, ρ the identity or Huber's loss) with
// Ceres' Levenberg–Marquardt and analytic sparse Jacobians. With every regulariser off, it returns
// the least-norm solution B⁺(x̂ − x), also when B is rank deficient.
//
// Ceres appears only in fit.cpp; these are the project's own option and summary structs.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <span>
#include <string>
#include <vector>

#include "exo/core/parallel.h"
#include "exo/rig/rig.h"

namespace exo::rig {

/// The skin at one pose as an affine function of the corrective offsets of the lattice layers.
struct RigLinearization {
  std::vector<Eigen::Vector3d> positions;  ///< #V the rig's skin at `correctives` (contacts included)
  std::vector<Eigen::Vector3d> correctives;  ///< #K the offsets it was evaluated at (γ₀)
  /// 3·#V × 3·#K, ∂x/∂γ (rows 3v..3v+2 vertex v, columns 3k..3k+2 control point k); columns of
  /// points outside lattice layers are zero.
  Eigen::SparseMatrix<double, Eigen::RowMajor> jacobian;
};

/// Evaluates the rig at `locals` with the given offsets (#K, or empty for zero) and its Jacobian.
/// Returns false when `locals` does not fit the rig's skeleton.
bool LinearizeRig(const Rig& rig, std::span<const Transform> locals, std::span<const Eigen::Vector3d> correctives,
                  core::TaskRunner& runner, RigLinearization* out);

enum class FitLinearSolver {
  kSparseNormalCholesky,  ///< SuiteSparse (or Eigen's) Cholesky of the normal equations (default)
  kDenseQr,               ///< dense QR: small problems, the most accurate
  kDenseNormalCholesky,   ///< dense Cholesky of the normal equations
  kConjugateGradients,    ///< CGNR, matrix free
};
const char* ToString(FitLinearSolver s);  ///< "sparse_normal_cholesky", "dense_qr", ...

/// What the fit minimises and how (Ceres' Solver::Options in spirit).
struct FitOptions {
  double smoothness = 0.0;  ///< λ_s, weight of ‖L γ‖² (world units squared per offset squared)
  double magnitude = 0.0;   ///< λ_m, weight of ‖γ‖²
  double huber = 0.0;       ///< > 0: Huber's loss on each vertex's error with this scale (world units)
  FitLinearSolver linear_solver = FitLinearSolver::kSparseNormalCholesky;
  int max_iterations = 100;             ///< Levenberg–Marquardt iterations per outer iteration
  int outer_iterations = 3;             ///< re-linearisations of the rig (contacts); 1: none
  double function_tolerance = 1e-12;    ///< Ceres' relative cost change
  double gradient_tolerance = 1e-12;    ///< Ceres' max-norm of the gradient, relative
  double parameter_tolerance = 1e-10;   ///< Ceres' relative step
  int threads = 1;
  /// Layers (by name) whose control points are fitted; empty: every lattice layer.
  std::vector<std::string> layers;
};

/// One Ceres solve (the sums over outer iterations).
struct FitSummary {
  int iterations = 0;               ///< Levenberg–Marquardt iterations, all outer iterations
  int outer_iterations = 0;
  std::string termination;          ///< Ceres' termination type of the last solve ("CONVERGENCE", ...)
  bool converged = false;           ///< the last solve converged (tolerance reached)
  double initial_cost = 0.0, final_cost = 0.0;  ///< ½ Σ residual², Ceres' convention
  double seconds = 0.0;
  std::string report;               ///< Ceres' BriefReport of the last solve
  std::size_t parameters = 0, residuals = 0;
};

/// Error of a skin against its target.
struct FitError {
  double rms = 0.0, max = 0.0;
};
FitError MeasureFitError(std::span<const Eigen::Vector3d> positions, std::span<const Eigen::Vector3d> target);

struct FitResult {
  std::vector<Eigen::Vector3d> offsets;  ///< #K γ (rest frame); zero outside the fitted layers
  FitError before, after;                ///< over every vertex, the rig re-evaluated at γ
  FitSummary summary;
};

/// Fits the offsets at one pose (`locals`) so that the rig's skin reaches `target` (#V, world).
/// @throws core::InputError for a target of the wrong size or with non-finite values (`where`
///   names it), or an unknown layer in options.layers.
FitResult FitCorrectives(const Rig& rig, std::span<const Transform> locals, std::span<const Eigen::Vector3d> target,
                         const FitOptions& options, core::TaskRunner& runner, const std::string& where = "target");

/// The same on a given linearisation, without re-evaluating the rig (one outer iteration; `after`
/// measured on the affine model): what the closed-form tests check.
FitResult FitLinearized(const Rig& rig, const RigLinearization& model, std::span<const Eigen::Vector3d> target,
                        const FitOptions& options);

/// Pose features of a corrective set: per joint log(R̄_j⁻¹ R_j) of its local rotation relative to
/// the rest (3 numbers per joint, the shorter way round), as the runtime computes them.
std::vector<double> PoseFeatures(const Skeleton& skeleton, std::span<const Transform> locals,
                                 std::span<const std::int32_t> joints);

}  // namespace exo::rig
