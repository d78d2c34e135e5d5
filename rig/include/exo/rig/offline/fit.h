// exo/rig/offline/fit.h — fitting pose-space correctives to target shapes (docs/fit.md).
//
// At one pose, the rig's skin is linear in the corrective offsets γ_k of the layers' control points
// (rest frame): P_k = q_k + R_k γ_k (rig.h), every lattice layer is linear in its control points
// (the bound FFD weights), so is every cage (W = B·S of its bound table) and polyline (its
// segments turn with their bones), and the blend is linear in the layers. So
//   x(γ) = x(γ₀) + B (γ − γ₀),   B_vk = Σ_l β_lv W_lvk R_k
// up to the contact and volume stage (RigContact), which is left out of B and taken up by outer
// iterations that re-evaluate the rig. The fit minimises, per example,
//   Σ_v ρ(‖x_v(γ) − x̂_v‖²) + λ_s ‖L γ‖² + λ_m ‖γ‖² [+ volume term] [+ fold-over barrier]
// (L the graph Laplacian of each lattice's control point grid and polyline's chain, ρ the identity
// or Huber's loss; the optional terms: FitOptions::volume, FitOptions::fold) with
// Ceres' Levenberg–Marquardt and analytic sparse Jacobians. With every regulariser off, it returns
// the least-norm solution B⁺(x̂ − x), also when B is rank deficient.
//
// Ceres appears only in fit.cpp; these are the project's own option and summary structs.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <array>
#include <filesystem>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "exo/core/parallel.h"
#include "exo/rig/rig.h"
#include "exo/rig/scene.h"

namespace exo::rig {

/// The skin at one pose as an affine function of the corrective offsets of the lattice, cage and
/// polyline layers.
struct RigLinearization {
  std::vector<Eigen::Vector3d> positions;  ///< #V the rig's skin at `correctives` (contacts included)
  std::vector<Eigen::Vector3d> correctives;  ///< #K the offsets it was evaluated at (γ₀)
  /// 3·#V × 3·#K, ∂x/∂γ (rows 3v..3v+2 vertex v, columns 3k..3k+2 control point k); columns of
  /// points outside lattice, cage and polyline layers (travelling lattices) are zero.
  Eigen::SparseMatrix<double, Eigen::RowMajor> jacobian;
  /// #K the posed control points without offsets and R_k = ∂P_k/∂γ_k: P_k(γ) = points_k + R_k γ_k
  /// (what the fold-over barrier evaluates the lattices' maps with).
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Matrix3d> point_linear;
  /// 3·#V × #muscles (Rig::muscles), ∂x/∂value_m = Σ_k B_vk d_m basis_mk: the skin is linear in the
  /// muscle values too (their offsets d_m basis_mk are carried like γ_k).
  Eigen::SparseMatrix<double, Eigen::RowMajor> muscle_jacobian;
  std::vector<float> drives;  ///< #drivers the drives d at this pose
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

/// Where a running fit is, for FitOptions::on_iteration.
struct FitIteration {
  int iteration = 0;        ///< Levenberg–Marquardt iterations so far in this solve (0: the start)
  int outer_iteration = 0;  ///< re-linearisation, from 0
  double cost = 0.0;        ///< ½ Σ residual² after it (Ceres' convention)
};

/// What the fit minimises and how (Ceres' Solver::Options in spirit).
struct FitOptions {
  double smoothness = 0.0;  ///< λ_s, weight of ‖L γ‖² (world units squared per offset squared)
  double magnitude = 0.0;   ///< λ_m, weight of ‖γ‖²
  double huber = 0.0;       ///< > 0: Huber's loss on each vertex's error with this scale (world units)
  /// λ_V > 0: each closed component c of the skin keeps the target's volume, residual
  /// √λ_V (V_c(γ) − V̂_c) / V̂_c^{2/3} (a length, like the data term's).
  double volume = 0.0;
  /// λ_F > 0: the fold-over barrier. At `fold_samples`³ points of every cell of each fitted
  /// lattice, d = det ∂X/∂(s,t,u) / det ∂X̄/∂(s,t,u) of the posed lattice's map against its rest map
  /// (1 for a rigid motion, ≤ 0 where the lattice folds over) gets the one-sided penalty
  /// √λ_F (2ε − d) wherever d < 2ε, so that a heavy weight keeps d above ε.
  double fold = 0.0;
  double fold_epsilon = 0.1;  ///< ε, in (0, 0.5]
  int fold_samples = 2;       ///< per axis and cell, at (i + ½)/n of the cell
  FitLinearSolver linear_solver = FitLinearSolver::kSparseNormalCholesky;
  int max_iterations = 100;             ///< Levenberg–Marquardt iterations per outer iteration
  int outer_iterations = 3;             ///< re-linearisations of the rig (contacts); 1: none
  double function_tolerance = 1e-12;    ///< Ceres' relative cost change
  double gradient_tolerance = 1e-12;    ///< Ceres' max-norm of the gradient, relative
  double parameter_tolerance = 1e-10;   ///< Ceres' relative step
  int threads = 1;
  /// Ceres' check_gradients: every analytic Jacobian compared with numeric differentiation at
  /// every iteration (relative precision 1e-6), a mismatch failing the solve. For tests; slow
  /// (the data groups are then not compressed, docs/fit.md).
  bool check_gradients = false;
  /// Layers (by name) whose control points are fitted; empty: every lattice layer.
  std::vector<std::string> layers;
  /// Called after every Levenberg–Marquardt iteration (from the thread that fits, Ceres'
  /// IterationCallback): progress for an editor. Returning false stops the fit at once; its
  /// summary then says `cancelled` (termination USER_FAILURE) and the offsets are those of the
  /// last accepted step. May be empty.
  std::function<bool(const FitIteration&)> on_iteration;
  /// FitJointly: the muscle values are unknowns too, one per channel shared by every example, so
  /// the examples are solved in one problem (not with the volume term or the fold-over barrier).
  bool fit_muscles = false;
  /// With fit_muscles, the channels fitted as "LAYER/NAME" (every channel of that name in the
  /// layer); empty: every muscle of the rig.
  std::vector<std::string> muscles;
};

/// One Ceres solve (the sums over outer iterations).
struct FitSummary {
  int iterations = 0;               ///< Levenberg–Marquardt iterations, all outer iterations
  int outer_iterations = 0;
  std::string termination;          ///< Ceres' termination type of the last solve ("CONVERGENCE", ...)
  bool converged = false;           ///< the last solve converged (tolerance reached)
  bool cancelled = false;           ///< FitOptions::on_iteration stopped it
  double initial_cost = 0.0, final_cost = 0.0;  ///< ½ Σ residual², Ceres' convention
  double seconds = 0.0;
  std::string report;               ///< Ceres' BriefReport of the last solve
  std::size_t parameters = 0, residuals = 0;
};

/// The volume of one closed component of the skin (signed, outward faces positive).
struct FitVolume {
  std::size_t triangles = 0;
  double target = 0.0, before = 0.0, after = 0.0;
};

/// Error of a skin against its target.
struct FitError {
  double rms = 0.0, max = 0.0;
};
FitError MeasureFitError(std::span<const Eigen::Vector3d> positions, std::span<const Eigen::Vector3d> target);

struct FitResult {
  std::vector<Eigen::Vector3d> offsets;  ///< #K γ (rest frame); zero outside the fitted layers
  FitError before, after;                ///< over every vertex, the rig re-evaluated at γ
  /// Per closed component of the skin (when options.volume > 0), in FindClosedComponents' order.
  std::vector<FitVolume> volumes;
  /// The smallest d = det J / det J̄ of the fitted lattices at the barrier's sample points, before
  /// and after (1 when no lattice is fitted).
  double min_det_before = 1.0, min_det_after = 1.0;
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

/// One example of a fit: a pose and its target (#V, world); `where` names the target in errors.
struct FitPoseTarget {
  std::vector<Transform> locals;
  std::vector<Eigen::Vector3d> target;
  std::string where = "target";
};

/// A fitted muscle channel (Rig::muscles index).
struct FitMuscleValue {
  std::size_t muscle = 0;
  std::string layer, name;
  double before = 0.0, after = 0.0;
};

struct FitJointResult {
  std::vector<FitResult> examples;      ///< per example (with fit_muscles, each summary is the joint solve's)
  std::vector<FitMuscleValue> muscles;  ///< the fitted channels (empty without fit_muscles)
  FitSummary summary;                   ///< the joint solve, or the per-example solves summed
};

/// Fits every example. Without options.fit_muscles: FitCorrectives per example, each its own
/// problem. With it: one problem over the examples' offsets γᵉ and the values θ of the selected
/// muscle channels, shared by all examples,
///   Σ_e [Σ_v ρ(‖x_v(γᵉ, θ) − x̂ᵉ_v‖²) + λ_s ‖L γᵉ‖² + λ_m ‖γᵉ‖²],
/// linear in both (∂x/∂θ: RigLinearization::muscle_jacobian); `before` is the rig as given, `after`
/// the rig at the fitted values and offsets. The regularisers hold γ only, so a muscle explains
/// what the examples share in its direction when λ_s or λ_m > 0 (with both 0 the split between θ and
/// γ is the least-norm one).
/// @throws core::InputError as FitCorrectives, for an unknown channel in options.muscles or a rig
///   without muscles, and for fit_muscles with options.volume or options.fold > 0.
FitJointResult FitJointly(const Rig& rig, std::span<const FitPoseTarget> examples, const FitOptions& options, core::TaskRunner& runner);

/// The Rig::muscles indices options.muscles selects (every muscle when empty).
/// @throws core::InputError for a name that is no "LAYER/NAME" of the rig, or a rig without muscles.
std::vector<std::size_t> FitMuscleChannels(const Rig& rig, const FitOptions& options);

/// The closed components of the rig's skin (its triangles, core::FindClosedComponents): what the
/// volume term keeps.
std::vector<std::vector<std::array<std::int32_t, 3>>> SkinClosedComponents(const Rig& rig);

/// The smallest d = det J / det J̄ (see FitOptions::fold) over the sample points of the lattices of
/// the fitted layers, with the control points P_k = points_k + R_k γ_k of `model` at `offsets` (#K).
double MinLatticeDeterminant(const Rig& rig, const RigLinearization& model, std::span<const Eigen::Vector3d> offsets,
                             const FitOptions& options);

/// The fold-over barrier at one sample point (FitOptions::fold): what the fit's Ceres cost function
/// for that sample returns.
struct FoldBarrierSample {
  std::uint32_t layer = 0;          ///< the lattice layer
  Eigen::Vector3d parameter = Eigen::Vector3d::Zero();  ///< (s, t, u) of the sample in its lattice, [0, 1]³
  std::vector<std::size_t> points;  ///< the control points the sample's cell depends on
  double d = 0.0;                   ///< det J / det J̄
  double residual = 0.0;            ///< √λ_F (2ε − d) where d < 2ε, else 0
  std::vector<Eigen::Vector3d> jacobian;  ///< per entry of `points`, ∂residual/∂γ_k (analytic)
};

/// The barrier's residuals and analytic Jacobians at every sample point of the fitted lattices,
/// with every control point of a sample a parameter, at `offsets` (#K): the cost functions the fit
/// gives Ceres, evaluated outside a solve (what the tests check against finite differences).
/// @throws core::InputError when `offsets` or `model` do not have the rig's #K points.
std::vector<FoldBarrierSample> EvaluateFoldBarrier(const Rig& rig, const RigLinearization& model,
                                                   std::span<const Eigen::Vector3d> offsets, const FitOptions& options);

/// Per glTF mesh (Scene::meshes' order), the names of its morph targets from mesh.extras.targetNames
/// (the common convention; Blender's exporter writes it), or none (extras are free-form: anything
/// but an array of strings is ignored).
/// @throws core::InputError when the file cannot be read as glTF.
std::vector<std::vector<std::string>> ReadMorphTargetNames(const std::filesystem::path& gltf);

/// A glTF morph target of the character as a fitting target: the character at `locals` with every
/// mesh instance's morph target called `name` at `weight` (the other weights 0), morphed then
/// skinned by its own skin with `method` (as glTF does), in the rig's and exo pose's vertex order
/// (every primitive of every instance, depth-first). `target_names` holds per Scene::meshes entry
/// its targets' names (ReadMorphTargetNames).
/// @throws core::InputError, starting with `where`, when no mesh has a target of that name (the
///   message lists the names there are).
std::vector<Eigen::Vector3d> MorphTargetShape(const Scene& scene, std::span<const std::vector<std::string>> target_names,
                                              std::span<const Transform> locals, const std::string& name, double weight,
                                              SkinningMethod method, core::TaskRunner& runner, const std::string& where);

/// Pose features of a corrective set: per joint log(R̄_j⁻¹ R_j) of its local rotation relative to
/// the rest (3 numbers per joint, the shorter way round), as the runtime computes them.
std::vector<double> PoseFeatures(const Skeleton& skeleton, std::span<const Transform> locals,
                                 std::span<const std::int32_t> joints);

}  // namespace exo::rig
