#include "exo/core/offline/ffd_manipulate.h"

#include <Eigen/QR>

#include <algorithm>

namespace exo::core {

Eigen::MatrixXd FfdConstraintMatrix(const FfdLattice& lattice, std::span<const FfdConstraint> constraints) {
  const int n = lattice.ControlPointCount();
  Eigen::MatrixXd B(static_cast<Eigen::Index>(constraints.size()), n);
  std::vector<double> w(static_cast<std::size_t>(n));
  for (std::size_t c = 0; c < constraints.size(); ++c) {
    FfdControlWeights(lattice, constraints[c].point, w);
    for (int i = 0; i < n; ++i) B(static_cast<Eigen::Index>(c), i) = w[static_cast<std::size_t>(i)];
  }
  return B;
}

FfdManipulationSummary ManipulateFfd(const FfdLattice& lattice, std::span<Vec3f> cps,
                                     std::span<const FfdConstraint> constraints, std::span<const int> fixed) {
  FfdManipulationSummary summary;
  const int n = lattice.ControlPointCount();
  summary.constraints = static_cast<int>(constraints.size());
  std::vector<bool> is_free(static_cast<std::size_t>(n), true);
  for (int f : fixed) is_free[static_cast<std::size_t>(f)] = false;
  std::vector<int> free;
  for (int i = 0; i < n; ++i)
    if (is_free[static_cast<std::size_t>(i)]) free.push_back(i);
  summary.free_control_points = static_cast<int>(free.size());
  if (constraints.empty()) return summary;

  // ΔQ = targets − current images; B restricted to the free columns.
  const Eigen::Index m = static_cast<Eigen::Index>(constraints.size());
  const Eigen::MatrixXd Ball = FfdConstraintMatrix(lattice, constraints);
  // Only free control points that some constraint sees: the minimum-norm solution leaves the others
  // (zero columns of B) in place anyway, and B-spline lattices have local support.
  std::vector<int> seen;
  for (int i : free)
    if (Ball.col(i).cwiseAbs().maxCoeff() > 0.0) seen.push_back(i);
  free.swap(seen);
  Eigen::MatrixXd B(m, static_cast<Eigen::Index>(free.size()));
  for (std::size_t j = 0; j < free.size(); ++j) B.col(static_cast<Eigen::Index>(j)) = Ball.col(free[j]);
  Eigen::MatrixXd dQ(m, 3);
  for (Eigen::Index c = 0; c < m; ++c)
    dQ.row(c) = (constraints[static_cast<std::size_t>(c)].target -
                 EvaluateFfd(lattice, cps, constraints[static_cast<std::size_t>(c)].point))
                    .transpose();

  Eigen::MatrixXd dP = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(free.size()), 3);
  if (!free.empty()) {
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(B);
    dP = cod.solve(dQ);  // minimum-norm least-squares solution: B⁺ ΔQ
    summary.rank = static_cast<int>(cod.rank());
  }
  for (std::size_t j = 0; j < free.size(); ++j) {
    Vec3f& p = cps[static_cast<std::size_t>(free[j])];
    p = (p.cast<double>() + dP.row(static_cast<Eigen::Index>(j)).transpose()).cast<float>();
  }
  summary.displacement_norm = dP.norm();
  for (const FfdConstraint& c : constraints)
    summary.max_residual = std::max(summary.max_residual, (EvaluateFfd(lattice, cps, c.point) - c.target).norm());
  const double size = lattice.axes.cast<double>().colwise().norm().maxCoeff();
  summary.exact = summary.max_residual <= 1e-5 * std::max(1.0, size);
  return summary;
}

}  // namespace exo::core
