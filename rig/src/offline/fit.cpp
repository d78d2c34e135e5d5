// Fitting pose-space correctives with Ceres (exo/rig/offline/fit.h). The project's only Ceres
// translation unit: it includes just the solver's headers it needs.
#include "exo/rig/offline/fit.h"

#include <Eigen/QR>
#include <ceres/cost_function.h>
#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/types.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <memory>

#include "exo/core/ffd.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/mesh_volume.h"

namespace exo::rig {

namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;
using SparseB = Eigen::SparseMatrix<double, Eigen::RowMajor>;

// r = c + Σ_b A_b p_b, 3n residuals, one parameter block per term (a control point's 3-vector
// offset, or a muscle's value): the data term of a group of vertices that depend on the same
// parameters (A_b: their rows of B for point b, of ∂x/∂θ for a muscle),
// the Laplacian of a control point (deg·I, −I for its neighbours) and the magnitude (I), each
// scaled by √λ. Its Jacobian blocks are the A_b themselves.
class LinearCost final : public ceres::CostFunction {
 public:
  using Block = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  LinearCost(Eigen::VectorXd c, std::vector<Block> a) : c_(std::move(c)), a_(std::move(a)) {
    set_num_residuals(static_cast<int>(c_.size()));
    for (const Block& b : a_) mutable_parameter_block_sizes()->push_back(static_cast<std::int32_t>(b.cols()));
  }
  LinearCost(const Vector3d& c, const std::vector<Matrix3d>& a) : c_(c) {
    for (const Matrix3d& m : a) a_.emplace_back(m);
    set_num_residuals(3);
    mutable_parameter_block_sizes()->assign(a_.size(), 3);
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Index n = c_.size();
    Eigen::Map<Eigen::VectorXd> r(residuals, n);
    r = c_;
    for (std::size_t b = 0; b < a_.size(); ++b) {
      if (a_[b].cols() == 3)
        r.noalias() += a_[b] * Eigen::Map<const Vector3d>(parameters[b]);
      else
        r.noalias() += a_[b] * Eigen::Map<const Eigen::VectorXd>(parameters[b], a_[b].cols());
    }
    if (jacobians)
      for (std::size_t b = 0; b < a_.size(); ++b)
        if (jacobians[b]) {
          Eigen::Map<Block> j(jacobians[b], n, a_[b].cols());
          j = a_[b];
        }
    return true;
  }

 private:
  Eigen::VectorXd c_;
  std::vector<Block> a_;
};

// The volume of one closed component of the skin on the affine model, one residual
//   r = s (V(x(γ)) − V̂),   x_v(γ) = x_v(γ₀) + Σ_k B_vk (γ_k − γ₀_k)
// over the component's vertices; ∂r/∂γ_k = s Σ_v B_vkᵀ ∂V/∂x_v (mesh_volume.h's gradient).
// `local` is B restricted to the component's vertices (rows 3i.. of its i-th vertex) and to the
// parameter blocks (columns 3b.. of block b).
class VolumeCost final : public ceres::CostFunction {
 public:
  VolumeCost(std::vector<std::array<std::int32_t, 3>> triangles, std::vector<Vector3d> x0, std::vector<Vector3d> gamma0,
             SparseB local, double target, double scale)
      : triangles_(std::move(triangles)), x0_(std::move(x0)), gamma0_(std::move(gamma0)), local_(std::move(local)),
        target_(target), scale_(scale) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->assign(gamma0_.size(), 3);
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    Eigen::VectorXd d(static_cast<Eigen::Index>(3 * gamma0_.size()));
    for (std::size_t b = 0; b < gamma0_.size(); ++b)
      d.segment<3>(static_cast<Eigen::Index>(3 * b)) = Eigen::Map<const Vector3d>(parameters[b]) - gamma0_[b];
    const Eigen::VectorXd moved = local_ * d;
    std::vector<Vector3d> x(x0_.size());
    for (std::size_t i = 0; i < x.size(); ++i) x[i] = x0_[i] + moved.segment<3>(static_cast<Eigen::Index>(3 * i));
    residuals[0] = scale_ * (core::SignedVolume(triangles_, x) - target_);
    if (!jacobians) return true;
    std::vector<Vector3d> g(x.size(), Vector3d::Zero());
    core::AddVolumeGradient(triangles_, x, g);
    Eigen::VectorXd gv(static_cast<Eigen::Index>(3 * g.size()));
    for (std::size_t i = 0; i < g.size(); ++i) gv.segment<3>(static_cast<Eigen::Index>(3 * i)) = g[i];
    const Eigen::VectorXd j = scale_ * (local_.transpose() * gv);
    for (std::size_t b = 0; b < gamma0_.size(); ++b)
      if (jacobians[b]) {
        Eigen::Map<Vector3d> jb(jacobians[b]);
        jb = j.segment<3>(static_cast<Eigen::Index>(3 * b));
      }
    return true;
  }

 private:
  std::vector<std::array<std::int32_t, 3>> triangles_;  // indices into x0_
  std::vector<Vector3d> x0_, gamma0_;
  SparseB local_;
  double target_, scale_;
};

// A sample point of a lattice cell: its control points' weight gradients ∇w_k = ∂w_k/∂(s,t,u).
struct LatticeSample {
  Vector3d parameter;               // (s, t, u) in the lattice, [0, 1]³
  std::vector<std::size_t> points;  // rig control point indices
  std::vector<Vector3d> gradients;
  double rest_det = 0.0;            // det ∂X̄/∂(s,t,u) with the rest control points
};

// M = Σ_k P_k ∇w_kᵀ, the posed lattice's ∂X/∂(s,t,u) at the sample.
Matrix3d SampleJacobian(const LatticeSample& sample, const std::function<Vector3d(std::size_t)>& point) {
  Matrix3d m = Matrix3d::Zero();
  for (std::size_t i = 0; i < sample.points.size(); ++i) m += point(sample.points[i]) * sample.gradients[i].transpose();
  return m;
}

// det's gradient: cof(M), columns m1×m2, m2×m0, m0×m1.
Matrix3d Cofactor(const Matrix3d& m) {
  Matrix3d c;
  c.col(0) = m.col(1).cross(m.col(2));
  c.col(1) = m.col(2).cross(m.col(0));
  c.col(2) = m.col(0).cross(m.col(1));
  return c;
}

std::vector<LatticeSample> LatticeSamples(const Rig& rig, std::uint32_t l, int n) {
  std::vector<LatticeSample> out;
  const RigLayer& layer = rig.layers[l];
  if (layer.kind != LayerKind::kLattice || !layer.ffd) return out;
  const core::FfdLattice& lattice = layer.ffd->lattice;
  const std::array<int, 3> cells = lattice.Cells();
  n = std::max(1, n);
  for (int ci = 0; ci < cells[0]; ++ci)
    for (int cj = 0; cj < cells[1]; ++cj)
      for (int ck = 0; ck < cells[2]; ++ck)
        for (int a = 0; a < n; ++a)
          for (int b = 0; b < n; ++b)
            for (int c = 0; c < n; ++c) {
              const double x[3] = {(ci + (a + 0.5) / n) / cells[0], (cj + (b + 0.5) / n) / cells[1], (ck + (c + 0.5) / n) / cells[2]};
              const core::FfdAxisWeights ws = core::EvaluateFfdAxis(lattice, 0, x[0]);
              const core::FfdAxisWeights wt = core::EvaluateFfdAxis(lattice, 1, x[1]);
              const core::FfdAxisWeights wu = core::EvaluateFfdAxis(lattice, 2, x[2]);
              LatticeSample sample;
              sample.parameter = Vector3d(x[0], x[1], x[2]);
              for (int i = 0; i < ws.order; ++i)
                for (int j = 0; j < wt.order; ++j)
                  for (int k = 0; k < wu.order; ++k) {
                    const Vector3d g(ws.derivative[i] * wt.value[j] * wu.value[k], ws.value[i] * wt.derivative[j] * wu.value[k],
                                     ws.value[i] * wt.value[j] * wu.derivative[k]);
                    if (g.isZero(0.0)) continue;
                    sample.points.push_back(layer.point_begin + static_cast<std::size_t>(lattice.Index(ws.first + i, wt.first + j, wu.first + k)));
                    sample.gradients.push_back(g);
                  }
              sample.rest_det = SampleJacobian(sample, [&](std::size_t k) { return Vector3d(rig.point_rest[k].cast<double>()); }).determinant();
              if (sample.rest_det != 0.0) out.push_back(std::move(sample));
            }
  return out;
}

// The fold-over barrier at one sample: r = w (τ − d) where d = det M / det M̄ < τ, else 0, with
// M = M_c + Σ_b (points_b + R_b γ_b) ∇w_bᵀ over the parameter blocks b (M_c: the sample's points
// that are not parameters, at their fixed offsets); ∂d/∂γ_b = R_bᵀ cof(M) ∇w_b / det M̄.
class FoldCost final : public ceres::CostFunction {
 public:
  FoldCost(Matrix3d fixed, std::vector<Vector3d> points, std::vector<Matrix3d> linear, std::vector<Vector3d> gradients, double rest_det,
           double threshold, double weight)
      : fixed_(fixed), points_(std::move(points)), linear_(std::move(linear)), gradients_(std::move(gradients)), rest_det_(rest_det),
        threshold_(threshold), weight_(weight) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->assign(points_.size(), 3);
  }
  // M at the parameters.
  Matrix3d Map(double const* const* parameters) const {
    Matrix3d m = fixed_;
    for (std::size_t b = 0; b < points_.size(); ++b)
      m += (points_[b] + linear_[b] * Eigen::Map<const Vector3d>(parameters[b])) * gradients_[b].transpose();
    return m;
  }
  double Ratio(double const* const* parameters) const { return Map(parameters).determinant() / rest_det_; }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Matrix3d m = Map(parameters);
    const double d = m.determinant() / rest_det_;
    const bool on = d < threshold_;
    residuals[0] = on ? weight_ * (threshold_ - d) : 0.0;
    if (!jacobians) return true;
    const Matrix3d cof = Cofactor(m);
    for (std::size_t b = 0; b < points_.size(); ++b)
      if (jacobians[b]) {
        Eigen::Map<Vector3d> j(jacobians[b]);
        if (on)
          j = -(weight_ / rest_det_) * (linear_[b].transpose() * (cof * gradients_[b]));
        else
          j.setZero();
      }
    return true;
  }

 private:
  Matrix3d fixed_;
  std::vector<Vector3d> points_;
  std::vector<Matrix3d> linear_;
  std::vector<Vector3d> gradients_;
  double rest_det_, threshold_, weight_;
};

// The barrier's cost at one sample: the sample's control points that are parameters (`active`)
// become its parameter blocks (`params`: their offsets in `gamma`, 3 per point), the others enter
// M at `fixed_offsets`.
FoldCost* MakeFoldCost(const LatticeSample& sample, const RigLinearization& model, const std::vector<char>& active,
                       std::span<const Vector3d> fixed_offsets, double* gamma, double threshold, double weight,
                       std::vector<double*>* params) {
  Matrix3d fixed = Matrix3d::Zero();
  std::vector<Vector3d> points, gradients;
  std::vector<Matrix3d> linear;
  params->clear();
  for (std::size_t i = 0; i < sample.points.size(); ++i) {
    const std::size_t k = sample.points[i];
    if (active[k]) {
      points.push_back(model.points[k]);
      linear.push_back(model.point_linear[k]);
      gradients.push_back(sample.gradients[i]);
      params->push_back(gamma + 3 * k);
    } else {
      fixed += (model.points[k] + model.point_linear[k] * fixed_offsets[k]) * sample.gradients[i].transpose();
    }
  }
  if (params->empty()) return nullptr;
  return new FoldCost(fixed, std::move(points), std::move(linear), std::move(gradients), sample.rest_det, threshold, weight);
}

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
bool Fittable(LayerKind k) { return k == LayerKind::kLattice || k == LayerKind::kCage || k == LayerKind::kPolyline; }

std::vector<std::uint32_t> FittedLayers(const Rig& rig, const FitOptions& options) {
  std::vector<std::uint32_t> out;
  if (options.layers.empty()) {
    for (std::size_t l = 0; l < rig.layers.size(); ++l)
      if (Fittable(rig.layers[l].kind)) out.push_back(static_cast<std::uint32_t>(l));
    return out;
  }
  for (const std::string& name : options.layers) {
    auto it = std::find_if(rig.layers.begin(), rig.layers.end(), [&](const RigLayer& l) { return l.name == name; });
    if (it == rig.layers.end()) throw core::InputError("fit: no layer named \"" + name + "\"");
    if (!Fittable(it->kind))
      throw core::InputError("fit: layer \"" + name + "\" is a " + ToString(it->kind) + " layer; lattice, cage and polyline layers are fitted");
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

std::vector<std::vector<std::array<std::int32_t, 3>>> SkinClosedComponents(const Rig& rig) {
  core::Mesh mesh;
  mesh.positions.resize(static_cast<Eigen::Index>(rig.vertex_count), 3);
  for (std::size_t v = 0; v < rig.vertex_count; ++v) mesh.positions.row(static_cast<Eigen::Index>(v)) = rig.rest_positions[v].transpose();
  const std::size_t F = rig.triangles.size() / 3;
  mesh.face_offsets.resize(F + 1);
  for (std::size_t f = 0; f <= F; ++f) mesh.face_offsets[f] = static_cast<std::int32_t>(3 * f);
  mesh.face_vertices.assign(rig.triangles.begin(), rig.triangles.end());
  return core::FindClosedComponents(mesh).triangles;
}

double MinLatticeDeterminant(const Rig& rig, const RigLinearization& model, std::span<const Vector3d> offsets, const FitOptions& options) {
  double lowest = 1.0;
  bool any = false;
  for (std::uint32_t l : FittedLayers(rig, options))
    for (const LatticeSample& sample : LatticeSamples(rig, l, options.fold_samples)) {
      const Matrix3d m = SampleJacobian(sample, [&](std::size_t k) { return Vector3d(model.points[k] + model.point_linear[k] * offsets[k]); });
      const double d = m.determinant() / sample.rest_det;
      lowest = any ? std::min(lowest, d) : d;
      any = true;
    }
  return lowest;
}

std::vector<FoldBarrierSample> EvaluateFoldBarrier(const Rig& rig, const RigLinearization& model, std::span<const Vector3d> offsets,
                                                   const FitOptions& options) {
  const std::size_t K = rig.point_count();
  if (offsets.size() != K || model.points.size() != K || model.point_linear.size() != K)
    throw core::InputError("fold-over barrier: " + std::to_string(offsets.size()) + " offsets and a model of " +
                           std::to_string(model.points.size()) + " points for a rig of " + std::to_string(K));
  std::vector<double> gamma(3 * K);
  for (std::size_t k = 0; k < K; ++k) Eigen::Map<Vector3d>{&gamma[3 * k]} = offsets[k];
  const std::vector<char> active(K, 1);
  std::vector<FoldBarrierSample> out;
  std::vector<double*> params;
  for (std::uint32_t l : FittedLayers(rig, options))
    for (const LatticeSample& sample : LatticeSamples(rig, l, options.fold_samples)) {
      const std::unique_ptr<FoldCost> cost(
          MakeFoldCost(sample, model, active, offsets, gamma.data(), 2.0 * options.fold_epsilon, std::sqrt(options.fold), &params));
      if (!cost) continue;
      FoldBarrierSample s;
      s.layer = l;
      s.parameter = sample.parameter;
      s.points = sample.points;
      s.jacobian.assign(params.size(), Vector3d::Zero());
      std::vector<double*> jacobians;
      for (Vector3d& j : s.jacobian) jacobians.push_back(j.data());
      if (!cost->Evaluate(params.data(), &s.residual, jacobians.data())) continue;
      s.d = cost->Ratio(params.data());
      out.push_back(std::move(s));
    }
  return out;
}

const char* ToString(FitLinearSolver s) {
  switch (s) {
    case FitLinearSolver::kSparseNormalCholesky: return "sparse_normal_cholesky";
    case FitLinearSolver::kDenseQr: return "dense_qr";
    case FitLinearSolver::kDenseNormalCholesky: return "dense_normal_cholesky";
    case FitLinearSolver::kConjugateGradients: return "cgnr";
  }
  return "?";
}

namespace {

// The rig's skin at `locals` with the given offsets (#K, or empty for zero).
bool EvaluateSkin(const Rig& rig, std::span<const Transform> locals, std::span<const Vector3d> correctives, core::TaskRunner& runner,
                  std::vector<Vector3d>* positions) {
  const std::size_t K = rig.point_count();
  if (locals.size() != static_cast<std::size_t>(rig.skeleton.joint_count())) return false;
  if (!correctives.empty() && correctives.size() != K) return false;
  if (!rig.correctives.empty()) return false;  // its own sets would replace the offsets
  RigInstance in;
  in.Resize(rig, /*with_normals=*/false);
  in.locals.assign(locals.begin(), locals.end());
  in.correctives.assign(K, core::Vec3f::Zero());
  for (std::size_t k = 0; k < correctives.size(); ++k) in.correctives[k] = correctives[k].cast<float>();
  if (!EvaluateRig(rig, in, 0.0, runner)) return false;
  positions->resize(rig.vertex_count);
  for (std::size_t v = 0; v < rig.vertex_count; ++v) (*positions)[v] = in.positions()[v].cast<double>();
  return true;
}

}  // namespace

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
  out->points.resize(K);
  out->point_linear.resize(K);
  for (std::size_t k = 0; k < K; ++k) {
    out->points[k] = points[k].cast<double>();
    out->point_linear[k] = linear[k].cast<double>();
  }

  // Layer buffer slot → (vertex, β) of the blend.
  std::vector<std::vector<std::pair<std::uint32_t, double>>> slot_vertices(rig.layer_buffer_size);
  const RigBlendTable& blend = rig.blend;
  for (std::size_t b = 0; b < blend.vertices.size(); ++b)
    for (std::uint32_t e = blend.offsets[b]; e < blend.offsets[b + 1]; ++e)
      slot_vertices[blend.slots[e]].push_back({blend.vertices[b], blend.weights[e]});

  std::vector<Eigen::Triplet<double>> triplets;
  // ∂x_v/∂γ_k += w R_k for a combined buffer entry (a vertex, or a layer slot blended by β).
  auto add = [&](std::uint32_t entry, std::size_t k, double w) {
    if (w == 0.0) return;
    auto emit = [&](std::uint32_t v, double beta) {
      const Matrix3d r = linear[k].cast<double>();
      for (int row = 0; row < 3; ++row)
        for (int col = 0; col < 3; ++col)
          if (r(row, col) != 0.0)
            triplets.emplace_back(static_cast<int>(3 * v + static_cast<std::size_t>(row)), static_cast<int>(3 * k + static_cast<std::size_t>(col)),
                                  beta * w * r(row, col));
    };
    if (entry < V)
      emit(entry, 1.0);
    else
      for (const auto& [v, beta] : slot_vertices[entry - V]) emit(v, beta);
  };
  for (const RigLayer& layer : rig.layers) {
    // Cages: x_i = r_i + Σ_k W_ik (P'_k − P_k), the bound table's W = B·S.
    if (layer.kind == LayerKind::kCage && layer.cage) {
      const core::CageTable& table = *layer.cage;
      for (std::size_t i = 0; i < table.point_count(); ++i) {
        const auto entry = static_cast<std::uint32_t>(layer.output_offset + i);
        if (table.compressed()) {  // the row as α·F + U·Vᵀ (CageTable::Weight)
          for (std::size_t c = 0; c < table.cage_point_count(); ++c) add(entry, layer.point_begin + c, table.Weight(i, c));
        } else if (table.dense) {
          for (std::size_t c = 0; c < table.cage_point_count(); ++c) add(entry, layer.point_begin + c, table.weights[table.DenseIndex(i, c)]);
        } else {
          for (auto e = table.row_offsets[i]; e < table.row_offsets[i + 1]; ++e)
            add(entry, layer.point_begin + static_cast<std::size_t>(table.columns[static_cast<std::size_t>(e)]), table.weights[static_cast<std::size_t>(e)]);
        }
      }
      continue;
    }
    // Polylines (the segments turn with their bones, not with the points): A' + t (B' − A') + R o,
    // or J' + R o in a joint's wedge.
    if (layer.kind == LayerKind::kPolyline && layer.polyline) {
      const core::PolylineBinding& b = *layer.polyline;
      for (std::size_t i = 0; i < b.vertex_count(); ++i) {
        const auto entry = static_cast<std::uint32_t>(layer.output_offset + i);
        const std::size_t s = layer.point_begin + static_cast<std::size_t>(b.segments[i]);
        if (b.wedge[i] < 0.0f) {
          add(entry, s, 1.0 - static_cast<double>(b.t[i]));
          add(entry, s + 1, static_cast<double>(b.t[i]));
        } else {
          add(entry, s + 1, 1.0);
        }
      }
      continue;
    }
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

  // ∂x/∂value_m = Σ_k B_vk d_m basis_mk: the muscle's offsets d_m basis_mk are carried like γ_k.
  out->drives.assign(in.drives.begin(), in.drives.end());
  out->muscle_jacobian.resize(static_cast<Eigen::Index>(3 * V), static_cast<Eigen::Index>(rig.muscles.size()));
  if (!rig.muscles.empty()) {
    // Per control point, its muscles' (m, d_m basis_mk).
    std::vector<std::vector<std::pair<int, Vector3d>>> of_point(K);
    for (const RigLayer& layer : rig.layers)
      for (std::uint32_t m = layer.muscle_begin; m < layer.muscle_end; ++m) {
        const RigMuscle& muscle = rig.muscles[m];
        const double drive = muscle.driver < 0 ? 1.0 : static_cast<double>(in.drives[static_cast<std::size_t>(muscle.driver)]);
        if (drive == 0.0) continue;
        for (std::uint32_t k = layer.point_begin; k < layer.point_end; ++k) {
          const Vector3d u = drive * rig.muscle_basis[muscle.basis_offset + (k - layer.point_begin)].cast<double>();
          if (!u.isZero(0.0)) of_point[k].push_back({static_cast<int>(m), u});
        }
      }
    std::vector<Eigen::Triplet<double>> mt;
    const SparseB& B = out->jacobian;
    for (Eigen::Index r = 0; r < B.outerSize(); ++r)
      for (SparseB::InnerIterator it(B, r); it; ++it)
        for (const auto& [m, u] : of_point[static_cast<std::size_t>(it.col()) / 3])
          mt.emplace_back(static_cast<int>(r), m, it.value() * u[static_cast<int>(it.col() % 3)]);
    out->muscle_jacobian.setFromTriplets(mt.begin(), mt.end());  // duplicates summed
  }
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

namespace {

// The muscle channels fitted jointly with the examples' offsets: their Rig::muscles indices, and
// their values (the models' linearisation point in, the solution out).
struct JointMuscles {
  std::vector<std::size_t> channels;
  std::vector<double> values;
};

// One Ceres problem over the examples: per example e its offsets γᵉ (its own parameter blocks and
// terms), and with `muscles` one 1-parameter block per fitted channel shared by every example
// (∂xᵉ/∂θ_m = models[e].muscle_jacobian's column: the data terms see it, the regularisers hold γ
// only). One example without muscles is the per-example fit.
std::vector<FitResult> SolveLinearized(const Rig& rig, std::span<const RigLinearization* const> models,
                                       std::span<const std::span<const Vector3d>> targets, const FitOptions& options,
                                       JointMuscles* muscles, int outer_iteration, FitSummary* summary) {
  const std::size_t V = rig.vertex_count, K = rig.point_count(), E = models.size();
  const std::size_t M = muscles ? muscles->channels.size() : 0;
  std::vector<FitResult> results(E);

  const std::vector<std::uint32_t> layers = FittedLayers(rig, options);
  std::vector<char> fitted(K, 0);
  for (std::uint32_t l : layers)
    for (std::uint32_t k = rig.layers[l].point_begin; k < rig.layers[l].point_end; ++k) fitted[k] = 1;
  const bool regularised = options.smoothness > 0.0 || options.magnitude > 0.0 || options.fold > 0.0;

  // Squared column norms: a point no vertex depends on is left out unless a regulariser holds it.
  std::vector<std::vector<char>> actives(E);
  double scale = 0.0;
  std::size_t reached = 0;
  for (std::size_t e = 0; e < E; ++e) {
    const auto& B = models[e]->jacobian;
    std::vector<double> column(K, 0.0);
    for (Eigen::Index r = 0; r < B.outerSize(); ++r)
      for (SparseB::InnerIterator it(B, r); it; ++it) column[static_cast<std::size_t>(it.col()) / 3] += it.value() * it.value();
    std::vector<char>& active = actives[e];
    active.assign(K, 0);
    for (std::size_t k = 0; k < K; ++k) {
      active[k] = fitted[k] && (regularised || column[k] > 0.0);
      if (fitted[k] && column[k] > 0.0) {
        scale += column[k] / 3.0;
        ++reached;
      }
    }
  }
  scale = reached ? scale / static_cast<double>(reached) : 1.0;

  std::vector<std::vector<double>> gammas(E, std::vector<double>(3 * K));
  for (std::size_t e = 0; e < E; ++e) {
    results[e].offsets = models[e]->correctives;
    results[e].offsets.resize(K, Vector3d::Zero());
    results[e].before = MeasureFitError(models[e]->positions, targets[e]);
    for (std::size_t k = 0; k < K; ++k) Eigen::Map<Vector3d>{&gammas[e][3 * k]} = results[e].offsets[k];
  }
  std::vector<double> theta = muscles ? muscles->values : std::vector<double>{};
  const std::vector<double> theta0 = theta;

  ceres::Problem::Options problem_options;
  ceres::Problem problem(problem_options);
  std::size_t residuals = 0;
  double dropped_cost = 0.0;  // ½‖(Qᵀc)₂‖² of the compressed groups
  std::vector<std::vector<std::vector<std::array<std::int32_t, 3>>>> components_of(E);
  for (std::size_t e = 0; e < E; ++e) {
    const RigLinearization& model = *models[e];
    const std::span<const Vector3d> target = targets[e];
    const auto& B = model.jacobian;
    const std::vector<char>& active = actives[e];
    double* gamma = gammas[e].data();
    FitResult& result = results[e];
    // ∂x/∂θ of the fitted channels, rows of vertices (3v + row), when muscles are fitted.
    Eigen::SparseMatrix<double, Eigen::RowMajor> C;
    if (M > 0) {
      if (model.muscle_jacobian.cols() != static_cast<Eigen::Index>(rig.muscles.size()))
        throw core::InputError("fit: the linearisation has no muscle Jacobian");
      std::vector<Eigen::Triplet<double>> t;
      for (Eigen::Index r = 0; r < model.muscle_jacobian.outerSize(); ++r)
        for (SparseB::InnerIterator it(model.muscle_jacobian, r); it; ++it)
          for (std::size_t m = 0; m < M; ++m)
            if (static_cast<std::size_t>(it.col()) == muscles->channels[m] && it.value() != 0.0)
              t.emplace_back(static_cast<int>(r), static_cast<int>(m), it.value());
      C.resize(static_cast<Eigen::Index>(3 * V), static_cast<Eigen::Index>(M));
      C.setFromTriplets(t.begin(), t.end());
    }
    // Data: per vertex, r_v = x_v(γ₀, θ₀) − x̂_v + Σ_k B_vk (γ_k − γ₀_k) [+ Σ_m C_vm (θ_m − θ₀_m)].
    // With Huber's loss one residual block per vertex (the loss acts on each vertex's error);
    // without, one per group of vertices that depend on the same parameters (the vertices of one
    // lattice cell, of one cage...): the same least squares, but Ceres' normal equations are
    // formed from a few hundred blocks instead of one per vertex (most of the solve's time
    // otherwise). A group's key lists its control points k and its muscles as K + m.
    struct Group {
      std::vector<std::size_t> points;
      std::vector<std::size_t> vertices;
    };
    std::vector<Group> groups;
    std::map<std::vector<std::size_t>, std::size_t> group_of;
    for (std::size_t v = 0; v < V; ++v) {
      std::vector<std::size_t> points;
      for (int row = 0; row < 3; ++row) {
        const auto r = static_cast<Eigen::Index>(3 * v + static_cast<std::size_t>(row));
        for (SparseB::InnerIterator it(B, r); it; ++it)
          if (active[static_cast<std::size_t>(it.col()) / 3]) points.push_back(static_cast<std::size_t>(it.col()) / 3);
        if (M > 0)
          for (SparseB::InnerIterator it(C, r); it; ++it) points.push_back(K + static_cast<std::size_t>(it.col()));
      }
      if (points.empty()) continue;
      std::sort(points.begin(), points.end());
      points.erase(std::unique(points.begin(), points.end()), points.end());
      if (options.huber > 0.0) {
        groups.push_back({std::move(points), {v}});
        continue;
      }
      auto [it, added] = group_of.try_emplace(points, groups.size());
      if (added) groups.push_back({std::move(points), {}});
      groups[it->second].vertices.push_back(v);
    }
    for (const Group& g : groups) {
      const Eigen::Index n = static_cast<Eigen::Index>(3 * g.vertices.size());
      Eigen::VectorXd c(n);
      std::vector<LinearCost::Block> a;
      std::vector<double*> params;
      for (std::size_t k : g.points) {
        a.push_back(LinearCost::Block::Zero(n, k < K ? 3 : 1));
        params.push_back(k < K ? gamma + 3 * k : &theta[k - K]);
      }
      const auto block_of = [&](std::size_t key) {
        return static_cast<std::size_t>(std::lower_bound(g.points.begin(), g.points.end(), key) - g.points.begin());
      };
      for (std::size_t i = 0; i < g.vertices.size(); ++i) {
        const std::size_t v = g.vertices[i];
        const Eigen::Index r0 = static_cast<Eigen::Index>(3 * i);
        c.segment<3>(r0) = model.positions[v] - target[v];
        for (int row = 0; row < 3; ++row) {
          const auto r = static_cast<Eigen::Index>(3 * v + static_cast<std::size_t>(row));
          for (SparseB::InnerIterator it(B, r); it; ++it) {
            const std::size_t k = static_cast<std::size_t>(it.col()) / 3;
            if (!active[k]) continue;
            a[block_of(k)](r0 + row, static_cast<int>(it.col() % 3)) = it.value();
          }
          if (M > 0)
            for (SparseB::InnerIterator it(C, r); it; ++it) a[block_of(K + static_cast<std::size_t>(it.col()))](r0 + row, 0) = it.value();
        }
        for (std::size_t b = 0; b < g.points.size(); ++b) {
          const std::size_t k = g.points[b];
          if (k < K)
            c.segment<3>(r0) -= a[b].middleRows<3>(r0) * model.correctives[k];
          else
            c.segment<3>(r0) -= a[b].middleRows<3>(r0) * theta0[k - K];
        }
      }
      Eigen::Index cols = 0;
      for (const LinearCost::Block& block : a) cols += block.cols();
      // (Not under check_gradients: R's round-off zeros would read as mismatches.)
      if (options.huber == 0.0 && n > cols && !options.check_gradients) {
        // ‖A γ + c‖² = ‖R γ + (Qᵀc)₁‖² + ‖(Qᵀc)₂‖² with A = QR: the group's residuals compressed to
        // its columns. JᵀJ and Jᵀr are unchanged, so are Levenberg–Marquardt's steps (and the
        // least-norm solution); the constant is added back to the reported costs.
        Eigen::MatrixXd dense(n, cols);
        Eigen::Index col = 0;
        for (const LinearCost::Block& block : a) {
          dense.middleCols(col, block.cols()) = block;
          col += block.cols();
        }
        const Eigen::HouseholderQR<Eigen::MatrixXd> qr(dense);
        const Eigen::VectorXd qtc = qr.householderQ().transpose() * c;
        const Eigen::MatrixXd r = qr.matrixQR().topRows(cols).triangularView<Eigen::Upper>();
        dropped_cost += 0.5 * qtc.tail(n - cols).squaredNorm();
        col = 0;
        for (LinearCost::Block& block : a) {
          const Eigen::Index w = block.cols();
          block = r.middleCols(col, w);
          col += w;
        }
        c = qtc.head(cols);
      }
      ceres::LossFunction* loss = options.huber > 0.0 ? new ceres::HuberLoss(options.huber) : nullptr;
      problem.AddResidualBlock(new LinearCost(std::move(c), std::move(a)), loss, params);
      residuals += static_cast<std::size_t>(n);
    }
    // Smoothness: (L γ)_k = Σ_n (γ_k − γ_n) over the lattice grid's neighbours.
    if (options.smoothness > 0.0) {
      const double w = std::sqrt(options.smoothness);
      for (std::uint32_t l : layers) {
        const RigLayer& layer = rig.layers[l];
        if (layer.kind == LayerKind::kPolyline) {  // the chain's neighbours
          for (std::uint32_t k = layer.point_begin; k < layer.point_end; ++k) {
            std::vector<Matrix3d> a{Matrix3d::Zero()};
            std::vector<double*> params{gamma + 3 * k};
            for (std::uint32_t n : {k - 1, k + 1}) {
              if (n < layer.point_begin || n >= layer.point_end || (n == k - 1 && k == 0)) continue;
              a[0] += w * Matrix3d::Identity();
              a.push_back(-w * Matrix3d::Identity());
              params.push_back(gamma + 3 * n);
            }
            if (params.size() == 1) continue;
            problem.AddResidualBlock(new LinearCost(Vector3d::Zero(), std::move(a)), nullptr, params);
            residuals += 3;
          }
          continue;
        }
        if (layer.kind != LayerKind::kLattice || !layer.ffd) continue;  // cages: no grid (the magnitude term holds them)
        const core::FfdLattice& lattice = layer.ffd->lattice;
        const auto& d = lattice.divisions;
        for (int i = 0; i <= d[0]; ++i)
          for (int j = 0; j <= d[1]; ++j)
            for (int k = 0; k <= d[2]; ++k) {
              std::vector<Matrix3d> a{Matrix3d::Zero()};
              std::vector<double*> params{gamma + 3 * (layer.point_begin + static_cast<std::size_t>(lattice.Index(i, j, k)))};
              const int n[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k}, {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
              for (const auto& q : n) {
                if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] > d[0] || q[1] > d[1] || q[2] > d[2]) continue;
                a[0] += w * Matrix3d::Identity();
                a.push_back(-w * Matrix3d::Identity());
                params.push_back(gamma + 3 * (layer.point_begin + static_cast<std::size_t>(lattice.Index(q[0], q[1], q[2]))));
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
          problem.AddResidualBlock(new LinearCost(Vector3d::Zero(), std::vector<Matrix3d>{w * Matrix3d::Identity()}), nullptr, gamma + 3 * k);
          residuals += 3;
        }
    }
    // Volume: one residual per closed component of the skin, over the active points its vertices
    // depend on.
    std::vector<std::vector<std::array<std::int32_t, 3>>>& components = components_of[e];
    if (options.volume > 0.0) components = SkinClosedComponents(rig);
    for (const auto& triangles : components) {
      const double target_volume = core::SignedVolume(triangles, target);
      if (!(std::abs(target_volume) > 0.0)) continue;
      std::vector<std::int32_t> local_of(V, -1);
      std::vector<std::uint32_t> vertices;
      std::vector<std::array<std::int32_t, 3>> local;
      for (const auto& t : triangles) {
        std::array<std::int32_t, 3> l{};
        for (int c = 0; c < 3; ++c) {
          const auto v = static_cast<std::size_t>(t[static_cast<std::size_t>(c)]);
          if (local_of[v] < 0) {
            local_of[v] = static_cast<std::int32_t>(vertices.size());
            vertices.push_back(static_cast<std::uint32_t>(v));
          }
          l[static_cast<std::size_t>(c)] = local_of[v];
        }
        local.push_back(l);
      }
      std::map<std::size_t, int> block_of;
      for (std::uint32_t v : vertices)
        for (int row = 0; row < 3; ++row)
          for (SparseB::InnerIterator it(B, static_cast<Eigen::Index>(3 * v + static_cast<std::uint32_t>(row))); it; ++it)
            if (active[static_cast<std::size_t>(it.col()) / 3]) block_of.emplace(static_cast<std::size_t>(it.col()) / 3, 0);
      if (block_of.empty()) continue;
      std::vector<Vector3d> gamma0;
      std::vector<double*> params;
      for (auto& [k, b] : block_of) {
        b = static_cast<int>(params.size());
        params.push_back(gamma + 3 * k);
        gamma0.push_back(model.correctives[k]);
      }
      std::vector<Eigen::Triplet<double>> triplets;
      std::vector<Vector3d> x0(vertices.size());
      for (std::size_t i = 0; i < vertices.size(); ++i) {
        x0[i] = model.positions[vertices[i]];
        for (int row = 0; row < 3; ++row)
          for (SparseB::InnerIterator it(B, static_cast<Eigen::Index>(3 * vertices[i] + static_cast<std::uint32_t>(row))); it; ++it) {
            const auto found = block_of.find(static_cast<std::size_t>(it.col()) / 3);
            if (found == block_of.end()) continue;
            triplets.emplace_back(static_cast<int>(3 * i) + row, 3 * found->second + static_cast<int>(it.col() % 3), it.value());
          }
      }
      SparseB sub(static_cast<Eigen::Index>(3 * vertices.size()), static_cast<Eigen::Index>(3 * params.size()));
      sub.setFromTriplets(triplets.begin(), triplets.end());
      const double scale_v = std::sqrt(options.volume) / std::cbrt(target_volume * target_volume);
      problem.AddResidualBlock(new VolumeCost(std::move(local), std::move(x0), std::move(gamma0), std::move(sub), target_volume, scale_v),
                               nullptr, params);
      residuals += 1;
    }
    // Fold-over barrier: one residual per sample point of each fitted lattice's cells.
    if (options.fold > 0.0) {
      const double threshold = 2.0 * options.fold_epsilon, weight = std::sqrt(options.fold);
      std::vector<double*> params;
      for (std::uint32_t l : layers)
        for (const LatticeSample& sample : LatticeSamples(rig, l, options.fold_samples))
          if (FoldCost* cost = MakeFoldCost(sample, model, active, result.offsets, gamma, threshold, weight, &params)) {
            problem.AddResidualBlock(cost, nullptr, params);
            residuals += 1;
          }
    }
  }
  summary->residuals = residuals;
  summary->parameters = M;
  for (const std::vector<char>& active : actives) summary->parameters += 3 * static_cast<std::size_t>(std::count(active.begin(), active.end(), 1));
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
    // μ starts at 1e-8 of D: the data terms are linear, so the first step is all but the
    // Gauss–Newton one and the solve converges after it (1 iteration on assets/fit where 1e4 took
    // 3; the least-norm tests still hold to 1e-6); a nonlinear term's rejected steps shrink it.
    o.initial_trust_region_radius = 1e8;
    o.max_trust_region_radius = 1e10;
    o.max_num_iterations = options.max_iterations;
    o.function_tolerance = options.function_tolerance;
    o.gradient_tolerance = options.gradient_tolerance;
    o.parameter_tolerance = options.parameter_tolerance;
    o.num_threads = std::max(1, options.threads);
    o.check_gradients = options.check_gradients;
    o.gradient_check_relative_precision = 1e-6;
    o.logging_type = ceres::SILENT;
    o.minimizer_progress_to_stdout = false;
    // Progress and cancel (FitOptions::on_iteration), after every iteration.
    struct Progress final : ceres::IterationCallback {
      const FitOptions* options = nullptr;
      int outer = 0;
      bool stopped = false;
      ceres::CallbackReturnType operator()(const ceres::IterationSummary& it) override {
        FitIteration f;
        f.iteration = it.iteration;
        f.outer_iteration = outer;
        f.cost = it.cost;
        if (options->on_iteration(f)) return ceres::SOLVER_CONTINUE;
        stopped = true;
        return ceres::SOLVER_ABORT;
      }
    } progress;
    progress.options = &options;
    progress.outer = outer_iteration;
    if (options.on_iteration) o.callbacks.push_back(&progress);
    ceres::Solver::Summary s;
    ceres::Solve(o, &problem, &s);
    summary->cancelled = progress.stopped;
    summary->iterations = static_cast<int>(s.iterations.size()) - 1;
    summary->termination = ceres::TerminationTypeToString(s.termination_type);
    summary->converged = s.termination_type == ceres::CONVERGENCE;
    summary->initial_cost = s.initial_cost + dropped_cost;
    summary->final_cost = s.final_cost + dropped_cost;
    summary->seconds = s.total_time_in_seconds;
    summary->report = s.BriefReport();
    if (s.termination_type == ceres::FAILURE) summary->report += " (" + s.message + ")";
  } else {
    summary->termination = "CONVERGENCE";
    summary->converged = true;
    summary->report = "nothing to fit: no fitted control point reaches the skin";
  }
  summary->outer_iterations = 1;
  if (muscles) muscles->values = theta;

  for (std::size_t e = 0; e < E; ++e) {
    const RigLinearization& model = *models[e];
    FitResult& result = results[e];
    result.summary = *summary;
    for (std::size_t k = 0; k < K; ++k) result.offsets[k] = Eigen::Map<const Vector3d>(&gammas[e][3 * k]);
    // The affine model at the result.
    Eigen::VectorXd delta(static_cast<Eigen::Index>(3 * K));
    for (std::size_t k = 0; k < K; ++k) delta.segment<3>(static_cast<Eigen::Index>(3 * k)) = result.offsets[k] - model.correctives[k];
    Eigen::VectorXd moved = model.jacobian * delta;
    for (std::size_t m = 0; m < M; ++m) moved += model.muscle_jacobian.col(static_cast<Eigen::Index>(muscles->channels[m])) * (theta[m] - theta0[m]);
    std::vector<Vector3d> x(V);
    for (std::size_t v = 0; v < V; ++v) x[v] = model.positions[v] + moved.segment<3>(static_cast<Eigen::Index>(3 * v));
    result.after = MeasureFitError(x, targets[e]);
    result.min_det_before = MinLatticeDeterminant(rig, model, model.correctives, options);
    result.min_det_after = MinLatticeDeterminant(rig, model, result.offsets, options);
    for (const auto& triangles : components_of[e])
      result.volumes.push_back({triangles.size(), core::SignedVolume(triangles, targets[e]), core::SignedVolume(triangles, model.positions),
                                core::SignedVolume(triangles, x)});
  }
  return results;
}

}  // namespace

namespace {
FitResult FitLinearizedStep(const Rig& rig, const RigLinearization& model, std::span<const Vector3d> target,
                            const FitOptions& options, int outer_iteration) {
  const RigLinearization* models[] = {&model};
  const std::span<const Vector3d> targets[] = {target};
  FitSummary summary;
  std::vector<FitResult> results = SolveLinearized(rig, models, targets, options, nullptr, outer_iteration, &summary);
  return std::move(results[0]);
}
}  // namespace

FitResult FitLinearized(const Rig& rig, const RigLinearization& model, std::span<const Vector3d> target,
                        const FitOptions& options) {
  return FitLinearizedStep(rig, model, target, options, 0);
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
    FitResult step = FitLinearizedStep(rig, model, target, options, n);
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
    total.cancelled = step.summary.cancelled;
    result.offsets = std::move(step.offsets);
    if (n == 0) {
      result.volumes = std::move(step.volumes);
      result.min_det_before = step.min_det_before;
    }
    // Without contacts the model is exact: one solve is the answer. After the last solve only the
    // skin is needed (not B).
    if (rig.contacts.empty() || n + 1 == outer || total.cancelled) {
      if (!EvaluateSkin(rig, locals, result.offsets, runner, &model.positions))
        throw core::InputError(where + ": the pose does not fit the rig's skeleton");
      model.correctives = result.offsets;
      break;
    }
    if (!LinearizeRig(rig, locals, result.offsets, runner, &model)) throw core::InputError(where + ": the pose does not fit the rig's skeleton");
  }
  result.summary = total;
  result.before = before;
  result.after = MeasureFitError(model.positions, target);
  result.min_det_after = MinLatticeDeterminant(rig, model, result.offsets, options);
  if (!result.volumes.empty()) {
    const auto components = SkinClosedComponents(rig);
    for (std::size_t c = 0; c < components.size() && c < result.volumes.size(); ++c)
      result.volumes[c].after = core::SignedVolume(components[c], model.positions);
  }
  return result;
}

std::vector<std::size_t> FitMuscleChannels(const Rig& rig, const FitOptions& options) {
  std::vector<std::size_t> out;
  if (options.muscles.empty()) {
    for (std::size_t m = 0; m < rig.muscles.size(); ++m) out.push_back(m);
    if (out.empty()) throw core::InputError("fit: muscles: the rig has no muscles to fit");
    return out;
  }
  for (const std::string& name : options.muscles) {
    const std::size_t slash = name.rfind('/');
    bool found = false;
    for (const RigLayer& layer : rig.layers)
      for (std::uint32_t m = layer.muscle_begin; m < layer.muscle_end; ++m)
        if (slash != std::string::npos && layer.name == name.substr(0, slash) && rig.muscles[m].name == name.substr(slash + 1)) {
          if (std::find(out.begin(), out.end(), m) == out.end()) out.push_back(m);
          found = true;
        }
    if (!found) {
      std::string list;
      for (const RigLayer& layer : rig.layers)
        for (std::uint32_t m = layer.muscle_begin; m < layer.muscle_end; ++m)
          list += (list.empty() ? "\"" : ", \"") + layer.name + "/" + rig.muscles[m].name + "\"";
      throw core::InputError("fit: muscles: no muscle \"" + name + "\" (LAYER/NAME; " + (list.empty() ? "the rig has none" : "the rig has " + list) + ")");
    }
  }
  return out;
}

FitJointResult FitJointly(const Rig& rig, std::span<const FitPoseTarget> examples, const FitOptions& options, core::TaskRunner& runner) {
  FitJointResult out;
  if (!options.fit_muscles) {
    // The per-example fits, one problem each.
    for (const FitPoseTarget& e : examples) {
      out.examples.push_back(FitCorrectives(rig, e.locals, e.target, options, runner, e.where));
      const FitSummary& s = out.examples.back().summary;
      out.summary.iterations += s.iterations;
      out.summary.outer_iterations = std::max(out.summary.outer_iterations, s.outer_iterations);
      out.summary.initial_cost += s.initial_cost;
      out.summary.final_cost += s.final_cost;
      out.summary.seconds += s.seconds;
      out.summary.parameters += s.parameters;
      out.summary.residuals += s.residuals;
      out.summary.cancelled = out.summary.cancelled || s.cancelled;
      // Converged when every solve did; otherwise the termination and report of the last that did not.
      if (out.examples.size() == 1 || (out.summary.converged && !s.converged)) {
        out.summary.converged = s.converged;
        out.summary.termination = s.termination;
        out.summary.report = s.report;
      }
      if (s.cancelled) break;
    }
    return out;
  }
  for (const FitPoseTarget& e : examples) {
    if (e.target.size() != rig.vertex_count)
      throw core::InputError(e.where + ": " + std::to_string(e.target.size()) + " vertices, the rig's skin has " + std::to_string(rig.vertex_count));
    for (std::size_t v = 0; v < e.target.size(); ++v)
      if (!e.target[v].allFinite()) throw core::InputError(e.where + ": vertex " + std::to_string(v) + " is not finite");
  }
  if (!rig.correctives.empty()) throw core::InputError("fit: the rig already has corrective sets; fit the rig without them");
  if (options.volume > 0.0 || options.fold > 0.0)
    throw core::InputError("fit: muscles are fitted without the volume term and the fold-over barrier (weights.volume and weights.fold must be 0)");
  JointMuscles jm;
  jm.channels = FitMuscleChannels(rig, options);
  for (std::size_t m : jm.channels) jm.values.push_back(static_cast<double>(rig.muscles[m].value));
  Rig work = rig;  // the rig at the current muscle values
  const std::size_t E = examples.size();
  std::vector<RigLinearization> models(E);
  std::vector<std::vector<Vector3d>> offsets(E);
  std::vector<FitError> before(E);
  std::vector<double> min_det_before(E, 1.0);
  const int outer = std::max(1, options.outer_iterations);
  for (int n = 0; n < outer; ++n) {
    for (std::size_t e = 0; e < E; ++e) {
      if (!LinearizeRig(work, examples[e].locals, offsets[e], runner, &models[e]))
        throw core::InputError(examples[e].where + ": the pose does not fit the rig's skeleton");
      if (n == 0) {
        before[e] = MeasureFitError(models[e].positions, examples[e].target);
        min_det_before[e] = MinLatticeDeterminant(rig, models[e], models[e].correctives, options);
      }
    }
    std::vector<const RigLinearization*> pointers;
    std::vector<std::span<const Vector3d>> targets;
    for (std::size_t e = 0; e < E; ++e) {
      pointers.push_back(&models[e]);
      targets.push_back(examples[e].target);
    }
    FitSummary step;
    std::vector<FitResult> results = SolveLinearized(work, pointers, targets, options, &jm, n, &step);
    for (std::size_t e = 0; e < E; ++e) offsets[e] = std::move(results[e].offsets);
    for (std::size_t i = 0; i < jm.channels.size(); ++i) work.muscles[jm.channels[i]].value = static_cast<float>(jm.values[i]);
    out.summary.iterations += step.iterations;
    out.summary.seconds += step.seconds;
    if (n == 0) out.summary.initial_cost = step.initial_cost;
    out.summary.final_cost = step.final_cost;
    out.summary.termination = step.termination;
    out.summary.converged = step.converged;
    out.summary.report = step.report;
    out.summary.parameters = step.parameters;
    out.summary.residuals = step.residuals;
    out.summary.outer_iterations = n + 1;
    out.summary.cancelled = step.cancelled;
    // Without contacts the model is exact (linear in γ and θ): one solve is the answer.
    if (work.contacts.empty() || step.cancelled) break;
  }
  // The rig re-evaluated at the fitted values and offsets.
  for (std::size_t e = 0; e < E; ++e) {
    RigLinearization at;
    if (!LinearizeRig(work, examples[e].locals, offsets[e], runner, &at)) throw core::InputError(examples[e].where + ": the pose does not fit the rig's skeleton");
    FitResult r;
    r.offsets = offsets[e];
    r.before = before[e];
    r.after = MeasureFitError(at.positions, examples[e].target);
    r.min_det_before = min_det_before[e];
    r.min_det_after = MinLatticeDeterminant(work, at, offsets[e], options);
    r.summary = out.summary;
    out.examples.push_back(std::move(r));
  }
  for (std::size_t i = 0; i < jm.channels.size(); ++i) {
    const std::size_t m = jm.channels[i];
    FitMuscleValue v;
    v.muscle = m;
    v.name = rig.muscles[m].name;
    for (const RigLayer& layer : rig.layers)
      if (m >= layer.muscle_begin && m < layer.muscle_end) v.layer = layer.name;
    v.before = static_cast<double>(rig.muscles[m].value);
    v.after = jm.values[i];
    out.muscles.push_back(std::move(v));
  }
  return out;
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
