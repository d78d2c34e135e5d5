#include "exo/core/offline/ffd_manipulate.h"

#include <gtest/gtest.h>

#include <Eigen/SVD>

#include <random>

namespace exo::core {
namespace {

FfdLattice Lattice(FfdBasis basis, std::array<int, 3> div) {
  FfdLattice L;
  L.origin = Vec3f(1.0f, 2.0f, -1.0f);
  L.axes.col(0) = Vec3f(2.0f, 0.0f, 0.3f);
  L.axes.col(1) = Vec3f(0.2f, 1.0f, 0.0f);
  L.axes.col(2) = Vec3f(0.0f, -0.1f, 1.5f);
  L.basis = basis;
  L.divisions = div;
  return L;
}

std::vector<FfdConstraint> RandomConstraints(const FfdLattice& L, std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(0.05, 0.95);
  std::normal_distribution<double> g(0.0, 0.2);
  std::vector<FfdConstraint> c(static_cast<std::size_t>(n));
  for (auto& k : c) {
    k.point = L.WorldFromLocal({u(rng), u(rng), u(rng)});
    k.target = k.point + Eigen::Vector3d(g(rng), g(rng), g(rng));
  }
  return c;
}

// B⁺ from the SVD, written out: V Σ⁺ Uᵀ.
Eigen::MatrixXd PseudoInverse(const Eigen::MatrixXd& B) {
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(B, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd s = svd.singularValues();
  Eigen::VectorXd inv = Eigen::VectorXd::Zero(s.size());
  for (Eigen::Index i = 0; i < s.size(); ++i)
    if (s[i] > 1e-10 * s[0]) inv[i] = 1.0 / s[i];
  return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
}

// Checks the solve against ΔP = B⁺ ΔQ over the free columns; returns the max residual.
void ExpectPseudoInverseSolution(const FfdLattice& L, const std::vector<Vec3f>& before, const std::vector<Vec3f>& after,
                                 const std::vector<FfdConstraint>& cons, const std::vector<int>& fixed) {
  const Eigen::MatrixXd Ball = FfdConstraintMatrix(L, cons);
  std::vector<int> free;
  for (int i = 0; i < L.ControlPointCount(); ++i)
    if (std::find(fixed.begin(), fixed.end(), i) == fixed.end()) free.push_back(i);
  Eigen::MatrixXd B(Ball.rows(), static_cast<Eigen::Index>(free.size()));
  for (std::size_t j = 0; j < free.size(); ++j) B.col(static_cast<Eigen::Index>(j)) = Ball.col(free[j]);
  Eigen::MatrixXd dQ(Ball.rows(), 3);
  for (std::size_t c = 0; c < cons.size(); ++c) {
    Eigen::Vector3d q = Eigen::Vector3d::Zero();
    for (int i = 0; i < L.ControlPointCount(); ++i) q += Ball(static_cast<Eigen::Index>(c), i) * before[static_cast<std::size_t>(i)].cast<double>();
    dQ.row(static_cast<Eigen::Index>(c)) = (cons[c].target - q).transpose();
  }
  const Eigen::MatrixXd dP = PseudoInverse(B) * dQ;
  for (std::size_t j = 0; j < free.size(); ++j) {
    const Eigen::Vector3d got = (after[static_cast<std::size_t>(free[j])] - before[static_cast<std::size_t>(free[j])]).cast<double>();
    EXPECT_LT((got - dP.row(static_cast<Eigen::Index>(j)).transpose()).norm(), 1e-5) << free[j];
  }
  for (int f : fixed) EXPECT_EQ(after[static_cast<std::size_t>(f)], before[static_cast<std::size_t>(f)]);
}

TEST(FfdManipulate, MeetsTargetsWithTheLeastNormDisplacement) {
  std::mt19937 rng(1);
  for (FfdBasis basis : {FfdBasis::kBezier, FfdBasis::kBSpline}) {
    const FfdLattice L = Lattice(basis, basis == FfdBasis::kBezier ? std::array<int, 3>{3, 3, 3} : std::array<int, 3>{5, 5, 5});
    const std::vector<Vec3f> before = L.RestControlPoints();
    std::vector<Vec3f> after = before;
    const auto cons = RandomConstraints(L, rng, 5);
    const FfdManipulationSummary s = ManipulateFfd(L, after, cons, {});
    EXPECT_TRUE(s.exact);
    EXPECT_EQ(s.rank, 5);
    EXPECT_LT(s.max_residual, 1e-5);
    for (const auto& c : cons) EXPECT_LT((EvaluateFfd(L, after, c.point) - c.target).norm(), 1e-5);
    ExpectPseudoInverseSolution(L, before, after, cons, {});
  }
}

TEST(FfdManipulate, FixedControlPointsStayAndTheRestIsThePseudoInverse) {
  std::mt19937 rng(2);
  const FfdLattice L = Lattice(FfdBasis::kBezier, {2, 2, 2});
  std::vector<Vec3f> before = L.RestControlPoints();
  before[4] += Vec3f(0.1f, 0.0f, 0.0f);  // start from a deformed lattice
  std::vector<Vec3f> after = before;
  const auto cons = RandomConstraints(L, rng, 3);
  const std::vector<int> fixed = {0, 13, 26, 4};
  const FfdManipulationSummary s = ManipulateFfd(L, after, cons, fixed);
  EXPECT_TRUE(s.exact);
  EXPECT_EQ(s.free_control_points, 27 - 4);
  ExpectPseudoInverseSolution(L, before, after, cons, fixed);
}

TEST(FfdManipulate, OverdeterminedIsLeastSquares) {
  std::mt19937 rng(3);
  const FfdLattice L = Lattice(FfdBasis::kBezier, {1, 1, 1});  // 8 control points
  const std::vector<Vec3f> before = L.RestControlPoints();
  std::vector<Vec3f> after = before;
  const auto cons = RandomConstraints(L, rng, 40);
  const FfdManipulationSummary s = ManipulateFfd(L, after, cons, {});
  EXPECT_FALSE(s.exact);
  EXPECT_EQ(s.rank, 8);
  ExpectPseudoInverseSolution(L, before, after, cons, {});
  // The residual is orthogonal to the columns of B (normal equations).
  const Eigen::MatrixXd B = FfdConstraintMatrix(L, cons);
  Eigen::MatrixXd r(B.rows(), 3);
  for (std::size_t c = 0; c < cons.size(); ++c)
    r.row(static_cast<Eigen::Index>(c)) = (EvaluateFfd(L, after, cons[c].point) - cons[c].target).transpose();
  EXPECT_LT((B.transpose() * r).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(FfdManipulate, RankDeficientConstraintsStillGiveTheMinimumNorm) {
  // Two identical points with different targets: rank 1, the point goes to their mean.
  const FfdLattice L = Lattice(FfdBasis::kBezier, {2, 2, 2});
  std::vector<Vec3f> cps = L.RestControlPoints();
  const Eigen::Vector3d p = L.WorldFromLocal({0.3, 0.4, 0.5});
  const std::vector<FfdConstraint> cons = {{p, p + Eigen::Vector3d(1, 0, 0)}, {p, p + Eigen::Vector3d(0, 1, 0)}};
  const std::vector<Vec3f> before = cps;
  const FfdManipulationSummary s = ManipulateFfd(L, cps, cons, {});
  EXPECT_EQ(s.rank, 1);
  EXPECT_LT((EvaluateFfd(L, cps, p) - (p + Eigen::Vector3d(0.5, 0.5, 0))).norm(), 1e-5);
  ExpectPseudoInverseSolution(L, before, cps, cons, {});
}

}  // namespace
}  // namespace exo::core
