// Fitting pose-space correctives with Ceres (exo/rig/offline/fit.h). The project's only Ceres
// translation unit: it includes just the solver's headers it needs.
#include "exo/rig/offline/fit.h"

#include <ceres/cost_function.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/types.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>

#include "exo/core/ffd.h"
#include "exo/core/offline/error.h"

namespace exo::rig {

namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using SparseB = Eigen::SparseMatrix<double, Eigen::RowMajor>;

// r = c + Σ_b A_b p_b, 3 residuals, one 3-vector parameter block per term: the data term of a
// vertex (A_b = B_vk), the Laplacian of a control point (deg·I, −I for its neighbours) and the
// magnitude (I), each scaled by √λ. Its Jacobian blocks are the A_b themselves.
class LinearCost final : public ceres::CostFunction {
 public:
  LinearCost(const Vector3d& c, std::vector<Matrix3d> a) : c_(c), a_(std::move(a)) {
    set_num_residuals(3);
    mutable_parameter_block_sizes()->assign(a_.size(), 3);
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    Eigen::Map<Vector3d> r(residuals);
    r = c_;
    for (std::size_t b = 0; b < a_.size(); ++b) r += a_[b] * Eigen::Map<const Vector3d>(parameters[b]);
    if (jacobians)
      for (std::size_t b = 0; b < a_.size(); ++b)
        if (jacobians[b]) {
          Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> j(jacobians[b]);
          j = a_[b];
        }
    return true;
  }

 private:
  Vector3d c_;
  std::vector<Matrix3d> a_;
};

ceres::LinearSolverType CeresSolver(FitLinearSolver s) {
  switch (s) {
    case FitLinearSolver::kDenseQr: return ceres::DENSE_QR;
    case FitLinearSolver::kDenseNormalCholesky: return ceres::DENSE_NORMAL_CHOLESKY;
    case FitLinearSolver::kConjugateGradients: return ceres::CGNR;
    case FitLinearSolver::kSparseNormalCholesky: break;
  }
  return ceres::SPARSE_NORMAL_CHOLESKY;
}

// The fitted control points: those of the named lattice layers (every lattice layer by default).
std::vector<std::uint32_t> FittedLayers(const Rig& rig, const FitOptions& options) {
  std::vector<std::uint32_t> out;
  if (options.layers.empty()) {
    for (std::size_t l = 0; l < rig.layers.size(); ++l)
      if (rig.layers[l].kind == LayerKind::kLattice) out.push_back(static_cast<std::uint32_t>(l));
    return out;
  }
  for (const std::string& name : options.layers) {
    auto it = std::find_if(rig.layers.begin(), rig.layers.end(), [&](const RigLayer& l) { return l.name == name; });
    if (it == rig.layers.end()) throw core::InputError("fit: no layer named \"" + name + "\"");
    if (it->kind != LayerKind::kLattice)
      throw core::InputError("fit: layer \"" + name + "\" is a " + ToString(it->kind) + "; only lattice layers are fitted");
    out.push_back(static_cast<std::uint32_t>(it - rig.layers.begin()));
  }
  return out;
}

// log(q) as a rotation vector (angle · axis), the shorter way round: the runtime's formula in double.
Vector3d RotationLog(Eigen::Quaterniond q) {
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Vector3d v = q.vec();
  const double n = v.norm();
  return n > 0.0 ? (2.0 * std::atan2(n, q.w()) / n) * v : Vector3d(2.0 * v);
}

}  // namespace

const char* ToString(FitLinearSolver s) {
  switch (s) {
    case FitLinearSolver::kSparseNormalCholesky: return "sparse_normal_cholesky";
    case FitLinearSolver::kDenseQr: return "dense_qr";
    case FitLinearSolver::kDenseNormalCholesky: return "dense_normal_cholesky";
    case FitLinearSolver::kConjugateGradients: return "cgnr";
  }
  return "?";
}

bool LinearizeRig(const Rig& rig, std::span<const Transform> locals, std::span<const Vector3d> correctives,
                  core::TaskRunner& runner, RigLinearization* out) {
  const std::size_t V = rig.vertex_count, K = rig.point_count();
  if (locals.size() != static_cast<std::size_t>(rig.skeleton.joint_count())) return false;
  if (!correctives.empty() && correctives.size() != K) return false;
  if (!rig.correctives.empty()) return false;  // its own sets would replace the offsets
  RigInstance in;
  in.Resize(rig);
  in.locals.assign(locals.begin(), locals.end());
  in.correctives.assign(K, core::Vec3f::Zero());
  for (std::size_t k = 0; k < correctives.size(); ++k) in.correctives[k] = correctives[k].cast<float>();
  if (!EvaluateRig(rig, in, 0.0, runner)) return false;
  out->positions.resize(V);
  for (std::size_t v = 0; v < V; ++v) out->positions[v] = in.positions()[v].cast<double>();
  out->correctives.assign(K, Vector3d::Zero());
  std::copy(correctives.begin(), correctives.end(), out->correctives.begin());

  // R_k at this pose.
  std::vector<Eigen::Matrix3f> linear(K);
  std::vector<core::Vec3f> points(K);
  RigControlPointJob job;
  job.rig = &rig;
  job.deltas = in.deltas;
  job.delta_dual_quats = in.delta_dual_quats;
  job.drives = in.drives;
  job.out_points = points;
  job.out_linear = linear;
  if (!job.Run()) return false;

  // Layer buffer slot → (vertex, β) of the blend.
  std::vector<std::vector<std::pair<std::uint32_t, double>>> slot_vertices(rig.layer_buffer_size);
  const RigBlendTable& blend = rig.blend;
  for (std::size_t b = 0; b < blend.vertices.size(); ++b)
    for (std::uint32_t e = blend.offsets[b]; e < blend.offsets[b + 1]; ++e)
      slot_vertices[blend.slots[e]].push_back({blend.vertices[b], blend.weights[e]});

  std::vector<Eigen::Triplet<double>> triplets;
  for (const RigLayer& layer : rig.layers) {
    if (layer.kind != LayerKind::kLattice || !layer.ffd) continue;
    const core::FfdBinding& f = *layer.ffd;
    const core::FfdLattice& lattice = f.lattice;
    for (std::size_t i = 0; i < f.size(); ++i) {
      const std::uint32_t entry = f.order.empty() ? static_cast<std::uint32_t>(i) : f.order[i];
      const core::FfdAxisWeights ws = core::EvaluateFfdAxis(lattice, 0, f.s[i]);
      const core::FfdAxisWeights wt = core::EvaluateFfdAxis(lattice, 1, f.t[i]);
      const core::FfdAxisWeights wu = core::EvaluateFfdAxis(lattice, 2, f.u[i]);
      auto emit = [&](std::uint32_t v, double beta) {
        for (int a = 0; a < ws.order; ++a)
          for (int b = 0; b < wt.order; ++b)
            for (int c = 0; c < wu.order; ++c) {
              const double w = beta * ws.value[a] * wt.value[b] * wu.value[c];
              if (w == 0.0) continue;
              const std::size_t k = layer.point_begin + static_cast<std::size_t>(lattice.Index(ws.first + a, wt.first + b, wu.first + c));
              const Matrix3d r = linear[k].cast<double>();
              for (int row = 0; row < 3; ++row)
                for (int col = 0; col < 3; ++col)
                  if (r(row, col) != 0.0)
                    triplets.emplace_back(static_cast<int>(3 * v + static_cast<std::size_t>(row)),
                                          static_cast<int>(3 * k + static_cast<std::size_t>(col)), w * r(row, col));
            }
      };
      if (entry < V)
        emit(entry, 1.0);
      else
        for (const auto& [v, beta] : slot_vertices[entry - V]) emit(v, beta);
    }
  }
  out->jacobian.resize(static_cast<Eigen::Index>(3 * V), static_cast<Eigen::Index>(3 * K));
  out->jacobian.setFromTriplets(triplets.begin(), triplets.end());
  return true;
}

FitError MeasureFitError(std::span<const Vector3d> positions, std::span<const Vector3d> target) {
  FitError e;
  const std::size_t n = std::min(positions.size(), target.size());
  double sum = 0.0;
  for (std::size_t v = 0; v < n; ++v) {
    const double d = (positions[v] - target[v]).norm();
    sum += d * d;
    e.max = std::max(e.max, d);
  }
  e.rms = n ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
  return e;
}

FitResult FitLinearized(const Rig& rig, const RigLinearization& model, std::span<const Vector3d> target,
                        const FitOptions& options) {
  const std::size_t V = rig.vertex_count, K = rig.point_count();
  const auto& B = model.jacobian;
  FitResult result;
  result.offsets = model.correctives;
  result.offsets.resize(K, Vector3d::Zero());
  result.before = MeasureFitError(model.positions, target);

  const std::vector<std::uint32_t> layers = FittedLayers(rig, options);
  std::vector<char> fitted(K, 0);
  for (std::uint32_t l : layers)
    for (std::uint32_t k = rig.layers[l].point_begin; k < rig.layers[l].point_end; ++k) fitted[k] = 1;
  const bool regularised = options.smoothness > 0.0 || options.magnitude > 0.0;

  // Squared column norms: a point no vertex depends on is left out unless a regulariser holds it.
  std::vector<double> column(K, 0.0);
  for (Eigen::Index r = 0; r < B.outerSize(); ++r)
    for (SparseB::InnerIterator it(B, r); it; ++it) column[static_cast<std::size_t>(it.col()) / 3] += it.value() * it.value();
  std::vector<char> active(K, 0);
  double scale = 0.0;
  std::size_t reached = 0;
  for (std::size_t k = 0; k < K; ++k) {
    active[k] = fitted[k] && (regularised || column[k] > 0.0);
    if (fitted[k] && column[k] > 0.0) {
      scale += column[k] / 3.0;
      ++reached;
    }
  }
  scale = reached ? scale / static_cast<double>(reached) : 1.0;

  std::vector<double> gamma(3 * K);
  for (std::size_t k = 0; k < K; ++k) Eigen::Map<Vector3d>{&gamma[3 * k]} = result.offsets[k];

  ceres::Problem::Options problem_options;
  ceres::Problem problem(problem_options);
  std::size_t residuals = 0;
  // Data: per vertex, r_v = x_v(γ₀) − x̂_v + Σ_k B_vk (γ_k − γ₀_k). Per vertex (not one big block)
  // so that the robust loss acts on each vertex's error and Ceres sees the sparsity block by block.
  for (std::size_t v = 0; v < V; ++v) {
    std::map<std::size_t, Matrix3d> blocks;
    for (int row = 0; row < 3; ++row)
      for (SparseB::InnerIterator it(B, static_cast<Eigen::Index>(3 * v + static_cast<std::size_t>(row))); it; ++it) {
        const std::size_t k = static_cast<std::size_t>(it.col()) / 3;
        if (!active[k]) continue;
        auto [b, added] = blocks.try_emplace(k, Matrix3d::Zero());
        b->second(row, static_cast<int>(it.col() % 3)) = it.value();
      }
    if (blocks.empty()) continue;
    Vector3d c = model.positions[v] - target[v];
    std::vector<Matrix3d> a;
    std::vector<double*> params;
    for (const auto& [k, m] : blocks) {
      c -= m * model.correctives[k];
      a.push_back(m);
      params.push_back(&gamma[3 * k]);
    }
    ceres::LossFunction* loss = options.huber > 0.0 ? new ceres::HuberLoss(options.huber) : nullptr;
    problem.AddResidualBlock(new LinearCost(c, std::move(a)), loss, params);
    residuals += 3;
  }
  // Smoothness: (L γ)_k = Σ_n (γ_k − γ_n) over the lattice grid's neighbours.
  if (options.smoothness > 0.0) {
    const double w = std::sqrt(options.smoothness);
    for (std::uint32_t l : layers) {
      const RigLayer& layer = rig.layers[l];
      const core::FfdLattice& lattice = layer.ffd->lattice;
      const auto& d = lattice.divisions;
      for (int i = 0; i <= d[0]; ++i)
        for (int j = 0; j <= d[1]; ++j)
          for (int k = 0; k <= d[2]; ++k) {
            std::vector<Matrix3d> a{Matrix3d::Zero()};
            std::vector<double*> params{&gamma[3 * (layer.point_begin + static_cast<std::size_t>(lattice.Index(i, j, k)))]};
            const int n[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k}, {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
            for (const auto& q : n) {
              if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] > d[0] || q[1] > d[1] || q[2] > d[2]) continue;
              a[0] += w * Matrix3d::Identity();
              a.push_back(-w * Matrix3d::Identity());
              params.push_back(&gamma[3 * (layer.point_begin + static_cast<std::size_t>(lattice.Index(q[0], q[1], q[2])))]);
            }
            if (params.size() == 1) continue;
            problem.AddResidualBlock(new LinearCost(Vector3d::Zero(), std::move(a)), nullptr, params);
            residuals += 3;
          }
    }
  }
  if (options.magnitude > 0.0) {
    const double w = std::sqrt(options.magnitude);
    for (std::size_t k = 0; k < K; ++k)
      if (active[k]) {
        problem.AddResidualBlock(new LinearCost(Vector3d::Zero(), {w * Matrix3d::Identity()}), nullptr, &gamma[3 * k]);
        residuals += 3;
      }
  }
  result.summary.residuals = residuals;
  result.summary.parameters = 3 * static_cast<std::size_t>(std::count(active.begin(), active.end(), 1));
  if (problem.NumResidualBlocks() > 0) {
    ceres::Solver::Options o;
    o.minimizer_type = ceres::TRUST_REGION;
    o.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    o.linear_solver_type = CeresSolver(options.linear_solver);
    if (o.linear_solver_type == ceres::SPARSE_NORMAL_CHOLESKY)
      o.sparse_linear_algebra_library_type = ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)
                                                 ? ceres::SUITE_SPARSE
                                                 : ceres::EIGEN_SPARSE;
    // Least norm: from γ₀ every Levenberg–Marquardt step (JᵀJ + μD)⁻¹Jᵀr stays in γ₀ + range(Jᵀ)
    // when D is a multiple of the identity, so the iterates converge to the minimiser nearest γ₀
    // (B⁺(x̂ − x) from zero) even when B is rank deficient. Hence no Jacobi scaling and a constant
    // LM diagonal (the mean squared column norm, so μ scales with the problem).
    o.jacobi_scaling = false;
    o.min_lm_diagonal = o.max_lm_diagonal = scale;
    o.initial_trust_region_radius = 1e4;
    o.max_trust_region_radius = 1e10;
    o.max_num_iterations = options.max_iterations;
    o.function_tolerance = options.function_tolerance;
    o.gradient_tolerance = options.gradient_tolerance;
    o.parameter_tolerance = options.parameter_tolerance;
    o.num_threads = std::max(1, options.threads);
    o.logging_type = ceres::SILENT;
    o.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary s;
    ceres::Solve(o, &problem, &s);
    result.summary.iterations = static_cast<int>(s.iterations.size()) - 1;
    result.summary.termination = ceres::TerminationTypeToString(s.termination_type);
    result.summary.converged = s.termination_type == ceres::CONVERGENCE;
    result.summary.initial_cost = s.initial_cost;
    result.summary.final_cost = s.final_cost;
    result.summary.seconds = s.total_time_in_seconds;
    result.summary.report = s.BriefReport();
  } else {
    result.summary.termination = "CONVERGENCE";
    result.summary.converged = true;
    result.summary.report = "nothing to fit: no fitted control point reaches the skin";
  }
  result.summary.outer_iterations = 1;
  for (std::size_t k = 0; k < K; ++k) result.offsets[k] = Eigen::Map<const Vector3d>(&gamma[3 * k]);

  // The affine model at the result.
  Eigen::VectorXd delta(static_cast<Eigen::Index>(3 * K));
  for (std::size_t k = 0; k < K; ++k) delta.segment<3>(static_cast<Eigen::Index>(3 * k)) = result.offsets[k] - model.correctives[k];
  const Eigen::VectorXd moved = B * delta;
  std::vector<Vector3d> x(V);
  for (std::size_t v = 0; v < V; ++v) x[v] = model.positions[v] + moved.segment<3>(static_cast<Eigen::Index>(3 * v));
  result.after = MeasureFitError(x, target);
  return result;
}

FitResult FitCorrectives(const Rig& rig, std::span<const Transform> locals, std::span<const Vector3d> target,
                         const FitOptions& options, core::TaskRunner& runner, const std::string& where) {
  if (target.size() != rig.vertex_count)
    throw core::InputError(where + ": " + std::to_string(target.size()) + " vertices, the rig's skin has " +
                           std::to_string(rig.vertex_count));
  for (std::size_t v = 0; v < target.size(); ++v)
    if (!target[v].allFinite()) throw core::InputError(where + ": vertex " + std::to_string(v) + " is not finite");
  if (!rig.correctives.empty()) throw core::InputError("fit: the rig already has corrective sets; fit the rig without them");
  RigLinearization model;
  if (!LinearizeRig(rig, locals, {}, runner, &model)) throw core::InputError(where + ": the pose does not fit the rig's skeleton");
  const FitError before = MeasureFitError(model.positions, target);
  FitResult result;
  FitSummary total;
  const int outer = std::max(1, options.outer_iterations);
  for (int n = 0; n < outer; ++n) {
    FitResult step = FitLinearized(rig, model, target, options);
    total.iterations += step.summary.iterations;
    total.seconds += step.summary.seconds;
    if (n == 0) total.initial_cost = step.summary.initial_cost;
    total.final_cost = step.summary.final_cost;
    total.termination = step.summary.termination;
    total.converged = step.summary.converged;
    total.report = step.summary.report;
    total.parameters = step.summary.parameters;
    total.residuals = step.summary.residuals;
    total.outer_iterations = n + 1;
    result.offsets = std::move(step.offsets);
    if (!LinearizeRig(rig, locals, result.offsets, runner, &model)) throw core::InputError(where + ": the pose does not fit the rig's skeleton");
    // Without contacts the model is exact: one solve is the answer.
    if (rig.contacts.empty()) break;
  }
  result.summary = total;
  result.before = before;
  result.after = MeasureFitError(model.positions, target);
  return result;
}

std::vector<double> PoseFeatures(const Skeleton& skeleton, std::span<const Transform> locals, std::span<const std::int32_t> joints) {
  std::vector<double> f;
  f.reserve(3 * joints.size());
  for (std::int32_t j : joints) {
    const auto J = static_cast<std::size_t>(j);
    const Eigen::Quaterniond q = skeleton.rest[J].rotation.cast<double>().conjugate() * locals[J].rotation.cast<double>();
    const Vector3d l = RotationLog(q);
    f.insert(f.end(), {l.x(), l.y(), l.z()});
  }
  return f;
}

}  // namespace exo::rig
