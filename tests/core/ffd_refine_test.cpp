#include "exo/core/ffd_refine.h"

#include <gtest/gtest.h>

#include <random>

namespace exo::core {
namespace {

FfdLattice Box(FfdBasis basis, std::array<int, 3> divisions, std::array<int, 3> degree = {3, 3, 3}) {
  FfdLattice L;
  L.origin = Vec3f(0.5f, -1.0f, 0.25f);
  L.axes.col(0) = Vec3f(1.5f, 0.2f, 0.0f);
  L.axes.col(1) = Vec3f(0.1f, 2.0f, -0.3f);
  L.axes.col(2) = Vec3f(0.0f, 0.4f, 1.0f);
  L.divisions = divisions;
  L.basis = basis;
  L.degree = degree;
  return L;
}

std::vector<Vec3f> Perturbed(const FfdLattice& L, std::mt19937& rng) {
  std::normal_distribution<float> g(0.0f, 0.2f);
  std::vector<Vec3f> P = L.RestControlPoints();
  for (Vec3f& p : P) p += Vec3f(g(rng), g(rng), g(rng));
  return P;
}

// Both maps agree on points of `where` (local coordinates of `where` in [lo, hi]), through the
// reference and through the kernel.
void ExpectSameMap(const FfdLattice& A, const std::vector<Vec3f>& PA, const FfdLattice& B, const std::vector<Vec3f>& PB,
                   std::mt19937& rng, const FfdLattice& where) {
  ASSERT_TRUE(B.IsValid(nullptr));
  ASSERT_EQ(PB.size(), static_cast<std::size_t>(B.ControlPointCount()));
  std::uniform_real_distribution<double> u(0.001, 0.999);
  std::vector<Vec3f> pts(500);
  for (Vec3f& p : pts) p = where.WorldFromLocal({u(rng), u(rng), u(rng)}).cast<float>();
  const FfdBinding ba = BindFfd(A, pts), bb = BindFfd(B, pts);
  std::vector<Vec3f> oa(pts.size()), ob(pts.size());
  ASSERT_TRUE((FfdJob{&ba, PA, oa, {}, {}}.Run()));
  ASSERT_TRUE((FfdJob{&bb, PB, ob, {}, {}}.Run()));
  for (std::size_t v = 0; v < pts.size(); ++v) {
    const Eigen::Vector3d ra = EvaluateFfd(A, PA, pts[v].cast<double>());
    const Eigen::Vector3d rb = EvaluateFfd(B, PB, pts[v].cast<double>());
    EXPECT_LT((ra - rb).norm(), 2e-6 * (1 + ra.norm())) << v;
    EXPECT_LT((oa[v] - ob[v]).norm(), 1e-5f * (1 + oa[v].norm())) << v;
  }
}

TEST(FfdRefine, BezierDegreeElevationKeepsTheMap) {
  std::mt19937 rng(1);
  const FfdLattice L = Box(FfdBasis::kBezier, {2, 3, 1});
  const std::vector<Vec3f> P = Perturbed(L, rng);
  for (int axis = 0; axis < 3; ++axis) {
    const FfdLatticePoints r = ElevateBezierDegree(L, P, axis);
    EXPECT_EQ(r.lattice.divisions[axis], L.divisions[axis] + 1);
    ExpectSameMap(L, P, r.lattice, r.control_points, rng, L);
    // Hand check on a line: elevating (0, 1) along one axis of degree 1 gives (0, ½, 1).
  }
  FfdLattice line = Box(FfdBasis::kBezier, {1, 1, 1});
  const FfdLatticePoints e = ElevateBezierDegree(line, line.RestControlPoints(), 0);
  const std::vector<Vec3f> rest = e.lattice.RestControlPoints();
  for (std::size_t i = 0; i < rest.size(); ++i) EXPECT_LT((rest[i] - e.control_points[i]).norm(), 1e-6f);
}

TEST(FfdRefine, BezierSubdivisionKeepsTheMapOnEachHalf) {
  std::mt19937 rng(2);
  const FfdLattice L = Box(FfdBasis::kBezier, {3, 2, 4});
  const std::vector<Vec3f> P = Perturbed(L, rng);
  for (int axis = 0; axis < 3; ++axis) {
    const auto halves = SubdivideBezier(L, P, axis, 0.3);
    for (const auto& h : halves) ExpectSameMap(L, P, h.lattice, h.control_points, rng, h.lattice);
    // The halves meet: the last control plane of the first is the first of the second.
    const int n = L.divisions[axis];
    std::array<int, 3> ia{0, 0, 0}, ib{0, 0, 0};
    ia[axis] = n;
    EXPECT_LT((halves[0].control_points[static_cast<std::size_t>(halves[0].lattice.Index(ia[0], ia[1], ia[2]))] -
               halves[1].control_points[static_cast<std::size_t>(halves[1].lattice.Index(ib[0], ib[1], ib[2]))])
                  .norm(),
              1e-6f);
  }
}

TEST(FfdRefine, BSplineKnotInsertionKeepsTheMap) {
  std::mt19937 rng(3);
  const FfdLattice L = Box(FfdBasis::kBSpline, {5, 4, 3}, {3, 2, 1});
  const std::vector<Vec3f> P = Perturbed(L, rng);
  for (int axis = 0; axis < 3; ++axis) {
    const FfdLatticePoints r = InsertBSplineKnots(L, P, axis);
    EXPECT_EQ(r.lattice.Cells()[axis], 2 * L.Cells()[axis]);
    ExpectSameMap(L, P, r.lattice, r.control_points, rng, L);
    // The refined rest lattice is the rest lattice of the refined shape (Greville points again).
    const FfdLatticePoints rr = InsertBSplineKnots(L, L.RestControlPoints(), axis);
    const std::vector<Vec3f> rest = rr.lattice.RestControlPoints();
    for (std::size_t i = 0; i < rest.size(); ++i) EXPECT_LT((rest[i] - rr.control_points[i]).norm(), 1e-5f) << i;
  }
  // Twice in a row along all axes.
  FfdLatticePoints r{L, P};
  for (int axis = 0; axis < 3; ++axis) r = InsertBSplineKnots(r.lattice, r.control_points, axis);
  r = InsertBSplineKnots(r.lattice, r.control_points, 0);
  ExpectSameMap(L, P, r.lattice, r.control_points, rng, L);
}

}  // namespace
}  // namespace exo::core
