// Volume-preserving FFD (exo/core/offline/ffd_volume.h): exo_core_offline's one Ceres translation
// unit, compiled apart (core/CMakeLists.txt) so that Ceres' and glog's usage requirements stay out
// of the other sources.
#include "exo/core/offline/ffd_volume.h"

#include <ceres/cost_function.h>
#include <ceres/problem.h>
#include <ceres/sized_cost_function.h>
#include <ceres/solver.h>
#include <ceres/types.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace exo::core {
namespace {

using Eigen::Vector3d;

// One closed component: its vertices (local numbering), its triangles over them, and per vertex the
// sparse affine map x_v = o_v + Σ w P_k (FfdControlWeights), each weight with the parameter block
// of its control point (−1: held, the base position is used).
struct Component {
  std::vector<std::array<std::int32_t, 3>> triangles;  // local vertex numbers
  std::vector<Vector3d> offset;                        // o_v
  std::vector<std::int32_t> begin;                     // #local + 1 ranges into the weights
  std::vector<std::int32_t> point, block;              // control point, block (−1 held)
  std::vector<double> weight;
  std::vector<std::int32_t> blocks;  // the parameter blocks this component depends on, in order
  double target = 0.0;               // V̄
};

// x_v for the base control points plus the blocks' displacements.
void Positions(const Component& c, std::span<const Vector3d> base, const std::vector<const double*>& delta,
               std::vector<Vector3d>& x) {
  const std::size_t n = c.offset.size();
  x.resize(n);
  for (std::size_t v = 0; v < n; ++v) {
    Vector3d p = c.offset[v];
    for (std::int32_t e = c.begin[v]; e < c.begin[v + 1]; ++e) {
      const std::size_t k = static_cast<std::size_t>(e);
      Vector3d q = base[static_cast<std::size_t>(c.point[k])];
      if (c.block[k] >= 0) q += Eigen::Map<const Vector3d>(delta[static_cast<std::size_t>(c.block[k])]);
      p += c.weight[k] * q;
    }
    x[v] = p;
  }
}

// r = √μ (h + λ/μ), h = (V(P + δ) − V̄)/|V̄|, over the component's blocks (3 each); its Jacobian
// is √μ/|V̄| Σ_v w_vk ∂V/∂x_v per block.
class VolumeCost final : public ceres::CostFunction {
 public:
  VolumeCost(const Component& c, std::span<const Vector3d> base, const std::vector<std::int32_t>& slot_of_block)
      : c_(c), base_(base), slot_of_block_(slot_of_block) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->assign(c.blocks.size(), 3);
  }
  void Set(double mu, double lambda) {
    mu_ = mu;
    lambda_ = lambda;
  }
  double H(const std::vector<const double*>& delta) const {
    std::vector<Vector3d> x;
    Positions(c_, base_, delta, x);
    return (SignedVolume(c_.triangles, x) - c_.target) / std::abs(c_.target);
  }
  // ∂h/∂δ_b per block of the component (in the component's block order).
  double HAndGradient(const std::vector<const double*>& delta, std::vector<Vector3d>* grad) const {
    std::vector<Vector3d> x;
    Positions(c_, base_, delta, x);
    const double scale = 1.0 / std::abs(c_.target);
    const double h = (SignedVolume(c_.triangles, x) - c_.target) * scale;
    if (grad) {
      std::vector<Vector3d> gx(x.size(), Vector3d::Zero());
      AddVolumeGradient(c_.triangles, x, gx);
      grad->assign(c_.blocks.size(), Vector3d::Zero());
      for (std::size_t v = 0; v < x.size(); ++v)
        for (std::int32_t e = c_.begin[v]; e < c_.begin[v + 1]; ++e) {
          const std::size_t k = static_cast<std::size_t>(e);
          if (c_.block[k] >= 0)
            (*grad)[static_cast<std::size_t>(slot_of_block_[static_cast<std::size_t>(c_.block[k])])] +=
                (c_.weight[k] * scale) * gx[v];
        }
    }
    return h;
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    // The block pointers in the global block numbering the weights use.
    std::vector<const double*> delta(slot_of_block_.size(), nullptr);
    for (std::size_t s = 0; s < c_.blocks.size(); ++s) delta[static_cast<std::size_t>(c_.blocks[s])] = parameters[s];
    std::vector<Vector3d> grad;
    const double h = HAndGradient(delta, jacobians ? &grad : nullptr);
    const double root = std::sqrt(mu_);
    residuals[0] = root * (h + lambda_ / mu_);
    if (jacobians)
      for (std::size_t s = 0; s < c_.blocks.size(); ++s)
        if (jacobians[s])
          for (int i = 0; i < 3; ++i) jacobians[s][i] = root * grad[s][i];
    return std::isfinite(residuals[0]);
  }

 private:
  const Component& c_;
  std::span<const Vector3d> base_;
  // Global block → its slot in this component's block list (−1: not one of them).
  const std::vector<std::int32_t>& slot_of_block_;
  double mu_ = 1.0, lambda_ = 0.0;
};

// r = δ / L: the least-norm term.
class NormCost final : public ceres::SizedCostFunction<3, 3> {
 public:
  explicit NormCost(double inv_length) : s_(inv_length) {}
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    for (int i = 0; i < 3; ++i) residuals[i] = s_ * parameters[0][i];
    if (jacobians && jacobians[0])
      for (int i = 0; i < 9; ++i) jacobians[0][i] = i % 4 == 0 ? s_ : 0.0;
    return true;
  }

 private:
  double s_;
};

}  // namespace

FfdVolumeSummary PreserveFfdVolume(const FfdLattice& lattice, std::span<const Vec3f> rest,
                                   const ClosedComponents& components, std::span<Vec3f> control_points,
                                   std::span<const std::uint8_t> is_free, const FfdVolumeOptions& options) {
  FfdVolumeSummary summary;
  const std::size_t K = static_cast<std::size_t>(lattice.ControlPointCount());
  const std::size_t C = components.triangles.size();
  std::vector<Vector3d> base(K);
  for (std::size_t k = 0; k < K; ++k) base[k] = control_points[k].cast<double>();

  // Per component: its vertices' sparse weights; blocks numbered in order of first use.
  std::vector<std::int32_t> block_of_point(K, -1);
  std::vector<std::int32_t> point_of_block;
  std::vector<Component> comps(C);
  std::vector<double> w(K);
  std::vector<std::int32_t> local(rest.size(), -1);
  for (std::size_t ci = 0; ci < C; ++ci) {
    Component& c = comps[ci];
    std::vector<std::int32_t> verts;
    for (const auto& t : components.triangles[ci]) {
      std::array<std::int32_t, 3> lt;
      for (int i = 0; i < 3; ++i) {
        std::int32_t& l = local[static_cast<std::size_t>(t[static_cast<std::size_t>(i)])];
        if (l < 0) {
          l = static_cast<std::int32_t>(verts.size());
          verts.push_back(t[static_cast<std::size_t>(i)]);
        }
        lt[static_cast<std::size_t>(i)] = l;
      }
      c.triangles.push_back(lt);
    }
    std::vector<Vector3d> rest_x(verts.size());
    c.begin.push_back(0);
    std::vector<std::uint8_t> uses(K, 0);
    for (std::size_t v = 0; v < verts.size(); ++v) {
      rest_x[v] = rest[static_cast<std::size_t>(verts[v])].cast<double>();
      c.offset.push_back(FfdControlWeights(lattice, rest_x[v], w));
      for (std::size_t k = 0; k < K; ++k) {
        if (w[k] == 0.0) continue;
        std::int32_t b = -1;
        if (is_free[k]) {
          if (block_of_point[k] < 0) {
            block_of_point[k] = static_cast<std::int32_t>(point_of_block.size());
            point_of_block.push_back(static_cast<std::int32_t>(k));
          }
          b = block_of_point[k];
          if (!uses[k]) c.blocks.push_back(b);
          uses[k] = 1;
        }
        c.point.push_back(static_cast<std::int32_t>(k));
        c.block.push_back(b);
        c.weight.push_back(w[k]);
      }
      c.begin.push_back(static_cast<std::int32_t>(c.point.size()));
    }
    for (std::int32_t vtx : verts) local[static_cast<std::size_t>(vtx)] = -1;
    c.target = SignedVolume(c.triangles, rest_x);
    summary.volume_rest.push_back(c.target);
  }
  const std::size_t B = point_of_block.size();
  summary.free_control_points = static_cast<int>(B);

  std::vector<double> delta(3 * B, 0.0);
  std::vector<const double*> delta_ptr(B);
  for (std::size_t b = 0; b < B; ++b) delta_ptr[b] = delta.data() + 3 * b;
  std::vector<std::vector<std::int32_t>> slots(C, std::vector<std::int32_t>(B, -1));
  for (std::size_t ci = 0; ci < C; ++ci)
    for (std::size_t s = 0; s < comps[ci].blocks.size(); ++s)
      slots[ci][static_cast<std::size_t>(comps[ci].blocks[s])] = static_cast<std::int32_t>(s);

  // The problem: ½‖δ/L‖² + the components' augmented terms. The problem owns the costs.
  ceres::Problem problem;
  const double length = std::max(1e-30, static_cast<double>(lattice.axes.colwise().norm().maxCoeff()));
  for (std::size_t b = 0; b < B; ++b) problem.AddResidualBlock(new NormCost(1.0 / length), nullptr, delta.data() + 3 * b);
  std::vector<VolumeCost*> costs(C, nullptr);
  std::vector<double> mu(C, 1.0), lambda(C, 0.0), h(C, 0.0);
  for (std::size_t ci = 0; ci < C; ++ci) {
    const Component& c = comps[ci];
    if (c.target == 0.0) {
      summary.message = "component " + std::to_string(ci) + " has zero volume at rest";
      summary.unreachable_component = static_cast<int>(ci);
    }
    costs[ci] = new VolumeCost(c, base, slots[ci]);
    std::vector<Vector3d> grad;
    h[ci] = c.target == 0.0 ? 0.0 : costs[ci]->HAndGradient(delta_ptr, &grad);
    summary.volume_before.push_back(c.target + h[ci] * std::abs(c.target));
    double g2 = 0.0;  // |∂h/∂(δ/L)|²
    for (const Vector3d& g : grad) g2 += g.squaredNorm() * length * length;
    if (c.blocks.empty() || !(g2 > 0.0)) {
      if (std::abs(h[ci]) > options.tolerance && summary.unreachable_component < 0) {
        summary.unreachable_component = static_cast<int>(ci);
        summary.message = "component " + std::to_string(ci) + ": no free control point changes its volume";
      }
      delete costs[ci];
      costs[ci] = nullptr;
      continue;
    }
    // Each round shrinks the constraint's error by about 1/(1 + μ|∇h|²) (linear case).
    mu[ci] = 1e4 / g2;
    std::vector<double*> blocks;
    for (std::int32_t b : c.blocks) blocks.push_back(delta.data() + 3 * static_cast<std::size_t>(b));
    problem.AddResidualBlock(costs[ci], nullptr, blocks);
  }
  if (summary.unreachable_component >= 0) return summary;

  auto worst = [&] {
    double e = 0.0;
    for (std::size_t ci = 0; ci < C; ++ci) e = std::max(e, std::abs(h[ci]));
    return e;
  };
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::CGNR;
  so.preconditioner_type = ceres::JACOBI;
  so.eta = 1e-12;
  so.max_linear_solver_iterations = 200;
  so.max_num_iterations = options.max_iterations;
  so.function_tolerance = 1e-16;
  so.gradient_tolerance = 1e-16;
  so.parameter_tolerance = 1e-14;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  summary.converged = worst() <= options.tolerance;
  if (B == 0) summary.message = "no free control point";
  while (!summary.converged && summary.rounds < options.max_rounds) {
    for (std::size_t ci = 0; ci < C; ++ci)
      if (costs[ci]) costs[ci]->Set(mu[ci], lambda[ci]);
    ceres::Solver::Summary s;
    ceres::Solve(so, &problem, &s);
    ++summary.rounds;
    summary.iterations += static_cast<int>(s.iterations.size());
    summary.message = s.message;
    for (std::size_t ci = 0; ci < C; ++ci)
      if (costs[ci]) {
        h[ci] = costs[ci]->H(delta_ptr);
        lambda[ci] += mu[ci] * h[ci];
      }
    summary.converged = worst() <= options.tolerance;
    if (!s.IsSolutionUsable()) break;
  }

  // Apply (float control points), then measure what they give.
  double sum2 = 0.0;
  for (std::size_t b = 0; b < B; ++b) {
    const std::size_t k = static_cast<std::size_t>(point_of_block[b]);
    const Vec3f before = control_points[k];
    control_points[k] = (base[k] + Eigen::Map<const Vector3d>(delta.data() + 3 * b)).cast<float>();
    const double d = (control_points[k] - before).cast<double>().norm();
    summary.displacement_max = std::max(summary.displacement_max, d);
    sum2 += d * d;
  }
  summary.displacement_rms = B ? std::sqrt(sum2 / static_cast<double>(B)) : 0.0;
  std::vector<Vector3d> after(K);
  for (std::size_t k = 0; k < K; ++k) after[k] = control_points[k].cast<double>();
  std::vector<double> zero(3 * B, 0.0);
  std::vector<const double*> zero_ptr(B);
  for (std::size_t b = 0; b < B; ++b) zero_ptr[b] = zero.data() + 3 * b;
  for (std::size_t ci = 0; ci < C; ++ci) {
    VolumeCost probe(comps[ci], after, slots[ci]);
    summary.volume_after.push_back(comps[ci].target + probe.H(zero_ptr) * std::abs(comps[ci].target));
  }
  return summary;
}

}  // namespace exo::core
