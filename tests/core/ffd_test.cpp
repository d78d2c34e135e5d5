#include "exo/core/ffd.h"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include <cmath>
#include <cstring>
#include <random>

#include "core/job_checks.h"
#include "exo/core/cpu.h"
#include "exo/core/job.h"

namespace exo::core {
namespace {

// A skewed, non-orthogonal lattice.
FfdLattice Skewed(FfdBasis basis, std::array<int, 3> divisions, std::array<int, 3> degree = {3, 3, 3}) {
  FfdLattice L;
  L.origin = Vec3f(-1.0f, 0.5f, 2.0f);
  L.axes.col(0) = Vec3f(2.0f, 0.3f, 0.1f);
  L.axes.col(1) = Vec3f(-0.4f, 1.5f, 0.2f);
  L.axes.col(2) = Vec3f(0.3f, -0.2f, 1.2f);
  L.divisions = divisions;
  L.basis = basis;
  L.degree = degree;
  return L;
}

std::vector<Vec3f> RandomControlPoints(const FfdLattice& L, std::mt19937& rng, float amount) {
  std::normal_distribution<float> g(0.0f, amount);
  std::vector<Vec3f> P = L.RestControlPoints();
  for (Vec3f& p : P) p += Vec3f(g(rng), g(rng), g(rng));
  return P;
}

// Points with local coordinates in [lo, hi]³.
std::vector<Vec3f> RandomPoints(const FfdLattice& L, std::mt19937& rng, std::size_t n, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  std::vector<Vec3f> pts(n);
  for (Vec3f& p : pts) p = L.WorldFromLocal({u(rng), u(rng), u(rng)}).cast<float>();
  return pts;
}

double LatticeSize(const FfdLattice& L) { return L.axes.cast<double>().colwise().norm().sum(); }

TEST(Ffd, ValidityChecks) {
  FfdLattice L;
  EXPECT_TRUE(L.IsValid(nullptr));
  std::string why;
  L.axes.col(2) = L.axes.col(0) + L.axes.col(1);
  EXPECT_FALSE(L.IsValid(&why));
  EXPECT_NE(why.find("degenerate"), std::string::npos);
  L = FfdLattice{};
  L.basis = FfdBasis::kBSpline;
  L.divisions = {4, 2, 4};
  L.degree = {3, 3, 3};
  EXPECT_FALSE(L.IsValid(&why));
  L.degree = {3, 2, 3};
  EXPECT_TRUE(L.IsValid(&why)) << why;
  L.origin.x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(L.IsValid(nullptr));
  L = FfdLattice{};
  L.divisions = {0, 1, 1};
  EXPECT_FALSE(L.IsValid(nullptr));
  L.divisions = {8, 1, 1};  // Bezier degree 8 > kFfdMaxDegree
  EXPECT_FALSE(L.IsValid(nullptr));
  L.divisions = {1, 1, 1};
  L.outside = FfdOutside::kFalloff;
  L.falloff = 0.0f;
  EXPECT_FALSE(L.IsValid(nullptr));

  // Jobs: sizes of every span, the sub-range.
  const FfdLattice ok;
  const std::vector<Vec3f> rest = {{0.5f, 0.5f, 0.5f}, {0.1f, 0.2f, 0.3f}};
  const FfdBinding b = BindFfd(ok, rest);
  const std::vector<Vec3f> cps = ok.RestControlPoints();
  std::vector<Vec3f> out(2), out1(1), n(2), n1(1);
  EXPECT_TRUE((FfdJob{&b, cps, out, {}, {}}.Validate()));
  EXPECT_FALSE((FfdJob{nullptr, cps, out, {}, {}}.Validate()));
  EXPECT_FALSE((FfdJob{&b, std::span<const Vec3f>(cps).first(7), out, {}, {}}.Validate()));
  EXPECT_FALSE((FfdJob{&b, cps, out1, {}, {}}.Validate()));
  EXPECT_FALSE((FfdJob{&b, cps, out, n1, n}.Validate()));
  EXPECT_TRUE((FfdJob{&b, cps, out, n, n}.Validate()));
  // An invalid lattice binds to nothing and no job runs on it.
  FfdLattice bad = ok;
  bad.divisions = {0, 1, 1};
  FfdBinding empty;
  EXPECT_FALSE(BindFfd(bad, rest, &empty));
  EXPECT_FALSE((FfdJob{&empty, cps, out, {}, {}}.Validate()));
  FfdJob j{&b, cps, out, {}, {}};
  j.begin = 1;
  j.end = 3;
  EXPECT_FALSE(j.Validate());
  j.end = 2;
  EXPECT_TRUE(j.Validate());
  EXPECT_EQ(j.size(), 2u);  // the whole job's slots; the range is [begin, end)
}

TEST(Ffd, ValidateGivesItsReasons) {
  const FfdLattice L = Skewed(FfdBasis::kBSpline, {4, 4, 4}, {2, 2, 2});
  std::mt19937 rng(3);
  const std::vector<Vec3f> pts = RandomPoints(L, rng, 50, 0.0, 1.0);
  const FfdBinding b = BindFfd(L, pts);
  FfdBinding broken = b;
  broken.basis[1].pop_back();
  FfdBinding bad_lattice = b;
  bad_lattice.lattice.divisions = {0, 4, 4};
  FfdBinding short_u = b;
  short_u.u.pop_back();
  FfdBinding short_order = b;
  short_order.order.pop_back();
  const std::vector<Vec3f> cps = L.RestControlPoints();
  static std::vector<Vec3f> out, n_in, n_out, shared;
  out.assign(50, Vec3f::Zero());
  n_in.assign(50, Vec3f::UnitX());
  n_out.assign(50, Vec3f::Zero());
  shared.assign(100, Vec3f::Zero());
  const FfdJob good{&b, cps, out, n_in, n_out};
  using Bad = test::BadJob<FfdJob>;
  std::vector<Bad> bad = {
      {"binding: null", [](FfdJob& j) { j.binding = nullptr; }},
      {"binding: its lattice", [&](FfdJob& j) { j.binding = &bad_lattice; }},
      {"binding: s, t and u", [&](FfdJob& j) { j.binding = &short_u; }},
      {"binding: cell and order", [&](FfdJob& j) { j.binding = &short_order; }},
      {"binding: basis", [&](FfdJob& j) { j.binding = &broken; }},
      {"control_points:", [&](FfdJob& j) { j.control_points = std::span<const Vec3f>(cps).first(cps.size() - 1); }},
      {"out_positions: size", [](FfdJob& j) { j.out_positions = std::span<Vec3f>(out).first(49); }},
      {"in_normals, out_normals: must", [](FfdJob& j) { j.out_normals = {}; }},
      {"in_normals, out_normals: must", [](FfdJob& j) { j.in_normals = std::span<const Vec3f>(n_in).first(3); }},
      {"begin, end:", [](FfdJob& j) { j.end = 51; }},
      {"begin, end:", [](FfdJob& j) { j.begin = 7, j.end = 6; }},
      {"out_positions: stride", [](FfdJob& j) { j.out_positions = StridedSpan<Vec3f>(out.data(), 50, 10); }},
      {"in_normals, out_normals: stride", [](FfdJob& j) { j.in_normals = StridedSpan<const Vec3f>(n_in.data(), 50, 14); }},
      {"out_positions: overlaps", [](FfdJob& j) { j.out_positions = n_out; }},
      {"out_positions: overlaps", [](FfdJob& j) { j.out_positions = StridedSpan<Vec3f>(n_in.data(), 50, 12); }},
      {"out_normals: overlaps", [](FfdJob& j) {
         j.in_normals = std::span<const Vec3f>(shared).first(50);
         j.out_normals = std::span<Vec3f>(shared).subspan(1, 50);
       }},
  };
  if (!FfdHasAvx2()) bad.push_back({"kernel:", [](FfdJob& j) { j.kernel = FfdKernel::kAvx2; }});
  test::ExpectReasons(good, bad);
  // In place is no overlap.
  FfdJob in_place = good;
  in_place.in_normals = n_out;
  EXPECT_TRUE(in_place.Validate());
}

TEST(Ffd, LocalCoordinatesAreSederbergParrys) {
  const FfdLattice L = Skewed(FfdBasis::kBezier, {2, 2, 2});
  const Eigen::Vector3d S = L.axes.col(0).cast<double>(), T = L.axes.col(1).cast<double>(),
                        U = L.axes.col(2).cast<double>(), P0 = L.origin.cast<double>();
  const Eigen::Vector3d p = P0 + 0.2 * S + 0.7 * T - 0.4 * U;
  const Eigen::Vector3d stu = L.LocalFromWorld(p);
  EXPECT_NEAR(stu[0], 0.2, 1e-12);
  EXPECT_NEAR(stu[1], 0.7, 1e-12);
  EXPECT_NEAR(stu[2], -0.4, 1e-12);
  // The formula itself: s = (T×U)·(P−P0) / ((T×U)·S).
  EXPECT_NEAR(stu[0], T.cross(U).dot(p - P0) / T.cross(U).dot(S), 1e-12);
}

TEST(Ffd, RestControlPoints) {
  // Bezier: P0 + (i/l)S + (j/m)T + (k/n)U in the flattened order (i·(m+1) + j)·(n+1) + k.
  const FfdLattice L = Skewed(FfdBasis::kBezier, {2, 3, 1});
  const std::vector<Vec3f> P = L.RestControlPoints();
  ASSERT_EQ(P.size(), 3u * 4u * 2u);
  const Vec3f expect = L.origin + 0.5f * L.axes.col(0) + (2.0f / 3.0f) * L.axes.col(1) + 1.0f * L.axes.col(2);
  EXPECT_LT((P[(1 * 4 + 2) * 2 + 1] - expect).norm(), 1e-6f);
  // Cubic B-spline with 5 control points (2 cells): knots 0,0,0,0,½,1,1,1,1 → Greville 0, 1/6, ½, 5/6, 1.
  FfdLattice B;
  B.basis = FfdBasis::kBSpline;
  B.divisions = {4, 4, 4};
  const double greville[] = {0.0, 1.0 / 6.0, 0.5, 5.0 / 6.0, 1.0};
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(B.RestParameter(0, i), greville[i], 1e-15) << i;
  EXPECT_EQ(B.Knots(0), (std::vector<double>{0, 0, 0, 0, 0.5, 1, 1, 1, 1}));
  EXPECT_EQ(B.Cells(), (std::array<int, 3>{2, 2, 2}));
}

TEST(Ffd, LatticeEdgesJoinNeighbours) {
  const FfdLattice L = Skewed(FfdBasis::kBezier, {2, 3, 1});
  const auto edges = FfdLatticeEdges(L);
  EXPECT_EQ(edges.size(), static_cast<std::size_t>(2 * 4 * 2 + 3 * 3 * 2 + 3 * 4 * 1));
  const std::vector<Vec3f> P = L.RestControlPoints();
  const double lengths[] = {L.axes.col(0).norm() / 2, L.axes.col(1).norm() / 3, L.axes.col(2).norm() / 1};
  for (const auto& e : edges) {
    const double d = (P[static_cast<std::size_t>(e[0])] - P[static_cast<std::size_t>(e[1])]).norm();
    EXPECT_TRUE(std::abs(d - lengths[0]) < 1e-5 || std::abs(d - lengths[1]) < 1e-5 || std::abs(d - lengths[2]) < 1e-5) << d;
  }
}

TEST(Ffd, TrilinearHandChecked) {
  // Unit cube, divisions 1: move P_111 by d; the centre moves by d/8, (¼,½,1) by ¼·½·1·d.
  FfdLattice L;
  std::vector<Vec3f> P = L.RestControlPoints();
  const Vec3f d(0.8f, -0.4f, 1.6f);
  P[static_cast<std::size_t>(L.Index(1, 1, 1))] += d;
  const std::vector<Vec3f> pts = {{0.5f, 0.5f, 0.5f}, {0.25f, 0.5f, 1.0f}, {2.0f, 0.5f, 0.5f}};
  const FfdBinding b = BindFfd(L, pts);
  std::vector<Vec3f> out(3);
  ASSERT_TRUE((FfdJob{&b, P, out, {}, {}}.Run()));
  EXPECT_LT((out[0] - (pts[0] + d / 8)).norm(), 1e-6f);
  EXPECT_LT((out[1] - (pts[1] + d / 8)).norm(), 1e-6f);
  EXPECT_LT((out[2] - pts[2]).norm(), 1e-6f);  // outside, kept
}

TEST(Ffd, UndeformedLatticeIsTheIdentity) {
  std::mt19937 rng(7);
  for (FfdBasis basis : {FfdBasis::kBezier, FfdBasis::kBSpline})
    for (FfdOutside outside : {FfdOutside::kKeep, FfdOutside::kExtrapolate, FfdOutside::kFalloff}) {
      FfdLattice L = Skewed(basis, basis == FfdBasis::kBezier ? std::array<int, 3>{3, 2, 4}
                                                                : std::array<int, 3>{6, 4, 7},
                            {3, 2, 3});
      L.outside = outside;
      L.falloff = 0.5f;
      // Extrapolation amplifies the rounding of the float control points with the distance (as
      // x^degree): keep it to a quarter of the box beyond the faces.
      const double reach = outside == FfdOutside::kExtrapolate ? 0.25 : 0.5;
      const std::vector<Vec3f> pts = RandomPoints(L, rng, 2000, -reach, 1 + reach);
      const std::vector<Vec3f> P = L.RestControlPoints();
      const FfdBinding b = BindFfd(L, pts);
      std::vector<Vec3f> out(pts.size());
      ASSERT_TRUE((FfdJob{&b, P, out, {}, {}}.Run()));
      const double tol = (outside == FfdOutside::kExtrapolate ? 1e-5 : 2e-6) * LatticeSize(L);
      for (std::size_t v = 0; v < pts.size(); ++v) {
        EXPECT_LT((out[v] - pts[v]).norm(), tol) << static_cast<int>(basis) << static_cast<int>(outside) << " " << v;
        EXPECT_LT((EvaluateFfd(L, P, pts[v].cast<double>()) - pts[v].cast<double>()).norm(), tol);
      }
    }
}

TEST(Ffd, AffinePrecision) {
  std::mt19937 rng(11);
  Eigen::Matrix3d M;
  M << 1.2, 0.3, -0.2, 0.1, 0.8, 0.4, -0.3, 0.2, 1.1;
  const Eigen::Vector3d tr(0.5, -2.0, 3.0);
  for (FfdBasis basis : {FfdBasis::kBezier, FfdBasis::kBSpline}) {
    const FfdLattice L = Skewed(basis, basis == FfdBasis::kBezier ? std::array<int, 3>{2, 3, 4}
                                                                  : std::array<int, 3>{5, 6, 4},
                                {2, 3, 3});
    std::vector<Vec3f> P = L.RestControlPoints();
    for (Vec3f& p : P) p = (M * p.cast<double>() + tr).cast<float>();
    const std::vector<Vec3f> pts = RandomPoints(L, rng, 1000, 0.001, 0.999);
    const FfdBinding b = BindFfd(L, pts);
    std::vector<Vec3f> out(pts.size());
    ASSERT_TRUE((FfdJob{&b, P, out, {}, {}}.Run()));
    for (std::size_t v = 0; v < pts.size(); ++v) {
      const Eigen::Vector3d e = M * pts[v].cast<double>() + tr;
      EXPECT_LT((out[v].cast<double>() - e).norm(), 1e-5 * (1 + e.norm()));
      Eigen::Matrix3d J;
      EXPECT_LT((EvaluateFfd(L, P, pts[v].cast<double>(), &J) - e).norm(), 1e-5 * (1 + e.norm()));
      EXPECT_LT((J - M).cwiseAbs().maxCoeff(), 1e-5);  // the Jacobian of an affine map is its matrix
    }
  }
}

TEST(Ffd, BSplineOfDegreeEqualToDivisionsIsBezier) {
  std::mt19937 rng(13);
  const FfdLattice bez = Skewed(FfdBasis::kBezier, {3, 2, 5});
  const FfdLattice bsp = Skewed(FfdBasis::kBSpline, {3, 2, 5}, {3, 2, 5});
  const std::vector<Vec3f> Pr = bez.RestControlPoints(), Pb = bsp.RestControlPoints();
  for (std::size_t i = 0; i < Pr.size(); ++i) EXPECT_LT((Pr[i] - Pb[i]).norm(), 1e-6f);
  const std::vector<Vec3f> P = RandomControlPoints(bez, rng, 0.3f);
  const std::vector<Vec3f> pts = RandomPoints(bez, rng, 500, 0.0, 1.0);
  const FfdBinding b1 = BindFfd(bez, pts), b2 = BindFfd(bsp, pts);
  std::vector<Vec3f> o1(pts.size()), o2(pts.size());
  ASSERT_TRUE((FfdJob{&b1, P, o1, {}, {}}.Run()));
  ASSERT_TRUE((FfdJob{&b2, P, o2, {}, {}}.Run()));
  for (std::size_t v = 0; v < pts.size(); ++v) {
    EXPECT_LT((o1[v] - o2[v]).norm(), 1e-5f);
    Eigen::Matrix3d J1, J2;
    const Eigen::Vector3d r1 = EvaluateFfd(bez, P, pts[v].cast<double>(), &J1);  // Bernstein formula
    const Eigen::Vector3d r2 = EvaluateFfd(bsp, P, pts[v].cast<double>(), &J2);  // Cox–de Boor
    EXPECT_LT((r1 - r2).norm(), 1e-12);
    EXPECT_LT((J1 - J2).cwiseAbs().maxCoeff(), 1e-10);
  }
}

TEST(Ffd, LocalSupportOfBSplines) {
  // Moving one control point of a 10-cell cubic axis moves only points within 2 cells of its
  // Greville abscissa's cell range: the support of N_i is [τ_i, τ_{i+4}].
  FfdLattice L;
  L.basis = FfdBasis::kBSpline;
  L.divisions = {12, 3, 3};
  std::vector<Vec3f> P = L.RestControlPoints();
  const int i = 6;  // support [τ_6, τ_10] = [3/10, 7/10]
  P[static_cast<std::size_t>(L.Index(i, 1, 1))] += Vec3f(0, 0, 1);
  const std::vector<Vec3f> rest = L.RestControlPoints();
  for (double s = 0.01; s < 1.0; s += 0.02) {
    const Eigen::Vector3d p(s, 0.4, 0.6);
    const double moved = (EvaluateFfd(L, P, p) - EvaluateFfd(L, rest, p)).norm();
    if (s < 0.3 || s > 0.7) EXPECT_LT(moved, 1e-12) << s;
    else EXPECT_GT(moved, 0.0) << s;
  }
}

TEST(Ffd, JacobianMatchesFiniteDifferences) {
  std::mt19937 rng(17);
  for (FfdBasis basis : {FfdBasis::kBezier, FfdBasis::kBSpline})
    for (FfdOutside outside : {FfdOutside::kKeep, FfdOutside::kExtrapolate, FfdOutside::kFalloff}) {
      FfdLattice L = Skewed(basis, basis == FfdBasis::kBezier ? std::array<int, 3>{3, 3, 2}
                                                                : std::array<int, 3>{5, 6, 4},
                            {3, 2, 3});
      L.outside = outside;
      L.falloff = 1.5f;
      const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.2f);
      std::uniform_real_distribution<double> u(-0.4, 1.4);
      int checked = 0;
      for (int k = 0; k < 200; ++k) {
        const Eigen::Vector3d stu(u(rng), u(rng), u(rng));
        // Finite differences are meaningless across a face (the kept/falloff maps are only C⁰ there)
        // or a knot: skip points within h of either.
        bool near = false;
        for (int a = 0; a < 3; ++a) {
          const int c = L.Cells()[a];
          for (int j = 0; j <= c; ++j) near |= std::abs(stu[a] - static_cast<double>(j) / c) < 1e-3;
        }
        if (near) continue;
        const Eigen::Vector3d p = L.WorldFromLocal(stu);
        Eigen::Matrix3d J, Jfd;
        EvaluateFfd(L, P, p, &J);
        const double h = 1e-6;
        for (int d = 0; d < 3; ++d) {
          Eigen::Vector3d a = p, b = p;
          a[d] += h;
          b[d] -= h;
          Jfd.col(d) = (EvaluateFfd(L, P, a) - EvaluateFfd(L, P, b)) / (2 * h);
        }
        EXPECT_LT((J - Jfd).cwiseAbs().maxCoeff(), 1e-6 * (1 + J.cwiseAbs().maxCoeff()))
            << static_cast<int>(basis) << static_cast<int>(outside) << " stu " << stu.transpose();
        EXPECT_NEAR(J.determinant(), Jfd.determinant(), 1e-5 * (1 + std::abs(J.determinant())));
        ++checked;
      }
      EXPECT_GT(checked, 50);
    }
}

// The kernel against the plain double reference, positions and normals, on random lattices.
void ExpectKernelMatchesReference(const FfdLattice& L, const std::vector<Vec3f>& P, const std::vector<Vec3f>& pts,
                                  const std::vector<Vec3f>& normals, const std::vector<Vec3f>& out,
                                  const std::vector<Vec3f>& nout) {
  const double scale = LatticeSize(L);
  for (std::size_t v = 0; v < pts.size(); ++v) {
    Eigen::Matrix3d J;
    const Eigen::Vector3d r = EvaluateFfd(L, P, pts[v].cast<double>(), &J);
    ASSERT_LT((out[v].cast<double>() - r).norm(), 1e-5 * (r.norm() + scale)) << v;
    if (!nout.empty()) {
      // Relative to the conditioning: the float error of cof(J)·n is ~ |cof(J)|·ε.
      const Eigen::Vector3d cn = Cofactor(J) * normals[v].cast<double>();
      const double tol = 1e-5 * (1.0 + Cofactor(J).norm() / cn.norm());
      ASSERT_LT((nout[v].cast<double>() - cn.normalized()).norm(), tol) << v;
    }
  }
}

TEST(Ffd, KernelMatchesTheDoubleReferenceForEveryThreadCountAndSplit) {
  std::mt19937 rng(19);
  struct Case {
    FfdBasis basis;
    std::array<int, 3> div, deg;
    FfdOutside outside;
  };
  const Case cases[] = {
      {FfdBasis::kBezier, {1, 1, 1}, {1, 1, 1}, FfdOutside::kKeep},
      {FfdBasis::kBezier, {3, 3, 3}, {3, 3, 3}, FfdOutside::kFalloff},
      {FfdBasis::kBezier, {5, 5, 5}, {5, 5, 5}, FfdOutside::kExtrapolate},
      {FfdBasis::kBezier, {2, 4, 7}, {2, 4, 7}, FfdOutside::kKeep},
      {FfdBasis::kBSpline, {7, 7, 7}, {3, 3, 3}, FfdOutside::kKeep},
      {FfdBasis::kBSpline, {9, 5, 6}, {2, 3, 1}, FfdOutside::kFalloff},
      {FfdBasis::kBSpline, {2, 2, 12}, {2, 2, 3}, FfdOutside::kKeep},  // the rig's lattices
      {FfdBasis::kBSpline, {8, 8, 8}, {7, 7, 7}, FfdOutside::kExtrapolate},
  };
  std::vector<FfdKernel> kernels = {FfdKernel::kPortable};
  if (FfdHasAvx2()) kernels.push_back(FfdKernel::kAvx2);
  for (const Case& c : cases) {
    FfdLattice L = Skewed(c.basis, c.div, c.deg);
    L.outside = c.outside;
    L.falloff = 0.7f;
    ASSERT_TRUE(L.IsValid(nullptr));
    const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.15f);
    const std::vector<Vec3f> pts = RandomPoints(L, rng, 1203, -0.3, 1.3);
    std::vector<Vec3f> normals(pts.size());
    std::normal_distribution<float> g;
    for (Vec3f& n : normals) n = Vec3f(g(rng), g(rng), g(rng)).normalized();
    const FfdBinding b = BindFfd(L, pts);
    for (FfdKernel kernel : kernels) {
      std::vector<Vec3f> out(pts.size()), nout(pts.size());
      FfdJob whole{&b, P, out, normals, nout};
      whole.kernel = kernel;
      ASSERT_TRUE(whole.Run());
      ExpectKernelMatchesReference(L, P, pts, normals, out, nout);
      std::vector<Vec3f> pos_only(pts.size());
      FfdJob positions{&b, P, pos_only, {}, {}};
      positions.kernel = kernel;
      ASSERT_TRUE(positions.Run());
      EXPECT_EQ(0, std::memcmp(out.data(), pos_only.data(), out.size() * sizeof(Vec3f)));
      // Every thread count and grain: the same bits.
      for (int threads : {1, 2, 3, 4}) {
        ThreadPool pool(threads);
        for (std::size_t grain : {1u, 5u, 8u, 13u, 640u}) {
          std::vector<Vec3f> o(pts.size()), n(pts.size());
          FfdJob j{&b, P, o, normals, n};
          j.kernel = kernel;
          ASSERT_TRUE(RunParallel(j, pool, grain));
          ASSERT_EQ(0, std::memcmp(out.data(), o.data(), o.size() * sizeof(Vec3f))) << threads << " " << grain;
          ASSERT_EQ(0, std::memcmp(nout.data(), n.data(), n.size() * sizeof(Vec3f))) << threads << " " << grain;
        }
      }
      // Random sub-range partitions, run out of order.
      for (int trial = 0; trial < 5; ++trial) {
        std::vector<std::size_t> cuts = {0, pts.size()};
        std::uniform_int_distribution<std::size_t> at(0, pts.size());
        for (int k = 0; k < 9; ++k) cuts.push_back(at(rng));
        std::sort(cuts.begin(), cuts.end());
        std::vector<Vec3f> o(pts.size()), n(pts.size());
        FfdJob j{&b, P, o, normals, n};
        j.kernel = kernel;
        for (std::size_t k = cuts.size() - 1; k > 0; --k) ASSERT_TRUE(j.Slice(cuts[k - 1], cuts[k]).Run());
        ASSERT_EQ(0, std::memcmp(out.data(), o.data(), o.size() * sizeof(Vec3f)));
        ASSERT_EQ(0, std::memcmp(nout.data(), n.data(), n.size() * sizeof(Vec3f)));
      }
    }
  }
}

TEST(Ffd, NormalsInPlaceAndLeftHandedLattices) {
  std::mt19937 rng(23);
  FfdLattice L = Skewed(FfdBasis::kBSpline, {5, 5, 5}, {2, 2, 2});
  L.axes.col(2) = -L.axes.col(2);  // left-handed: det A < 0
  L.outside = FfdOutside::kFalloff;
  const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.1f);
  const std::vector<Vec3f> pts = RandomPoints(L, rng, 777, -0.2, 1.2);
  std::vector<Vec3f> normals(pts.size());
  std::normal_distribution<float> g;
  for (Vec3f& n : normals) n = Vec3f(g(rng), g(rng), g(rng)).normalized();
  const FfdBinding b = BindFfd(L, pts);
  std::vector<Vec3f> out(pts.size()), nout(pts.size());
  ASSERT_TRUE((FfdJob{&b, P, out, normals, nout}.Run()));
  ExpectKernelMatchesReference(L, P, pts, normals, out, nout);
  std::vector<Vec3f> inplace = normals;
  ASSERT_TRUE((FfdJob{&b, P, out, inplace, inplace}.Run()));
  EXPECT_EQ(0, std::memcmp(inplace.data(), nout.data(), nout.size() * sizeof(Vec3f)));
  // Undeformed: normals unchanged (cof of the identity), even left-handed.
  const std::vector<Vec3f> rest = L.RestControlPoints();
  ASSERT_TRUE((FfdJob{&b, rest, out, normals, nout}.Run()));
  for (std::size_t v = 0; v < pts.size(); ++v) EXPECT_LT((nout[v] - normals[v]).norm(), 1e-4f) << v;
}

TEST(Ffd, MovingObjectsAndLatticesRebindWithoutAllocating) {
  // Mouse under the rug: the object moves through a static deformed lattice; it is re-embedded in
  // the reference lattice every frame. Then the reference lattice itself moves.
  std::mt19937 rng(29);
  FfdLattice L = Skewed(FfdBasis::kBSpline, {6, 6, 6}, {3, 3, 3});
  const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.2f);
  std::vector<Vec3f> pts = RandomPoints(L, rng, 1000, 0.1, 0.5);
  FfdBinding b = BindFfd(L, pts);
  std::vector<Vec3f> out(pts.size());
  for (int frame = 0; frame < 5; ++frame) {
    for (Vec3f& p : pts) p += 0.1f * L.axes.col(0);
    if (frame == 3) L.origin += Vec3f(0.05f, 0.0f, -0.02f);  // the lattice moves too
    {
      const exo::test::AllocationCounter count;
      BindFfd(L, pts, &b);
      ASSERT_TRUE((FfdJob{&b, P, out, {}, {}}.Run()));
      EXPECT_EQ(count.allocations(), 0u) << frame;
    }
    for (std::size_t v = 0; v < pts.size(); ++v) {
      const Eigen::Vector3d r = EvaluateFfd(L, P, pts[v].cast<double>());
      ASSERT_LT((out[v].cast<double>() - r).norm(), 1e-5 * LatticeSize(L));
    }
  }
}

TEST(Ffd, ControlWeightsReproduceTheMap) {
  std::mt19937 rng(31);
  for (FfdOutside outside : {FfdOutside::kKeep, FfdOutside::kExtrapolate, FfdOutside::kFalloff}) {
    FfdLattice L = Skewed(FfdBasis::kBSpline, {5, 4, 4}, {2, 3, 2});
    L.outside = outside;
    const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.2f);
    std::vector<double> w(static_cast<std::size_t>(L.ControlPointCount()));
    for (const Vec3f& p : RandomPoints(L, rng, 100, -0.3, 1.3)) {
      Eigen::Vector3d q = FfdControlWeights(L, p.cast<double>(), w);
      for (std::size_t i = 0; i < w.size(); ++i) q += w[i] * P[i].cast<double>();
      EXPECT_LT((q - EvaluateFfd(L, P, p.cast<double>())).norm(), 1e-12);
    }
  }
}


// The cases of the strided and split tests: one cell with the identity order, many cells (sorted
// slots, a scattered output), every outside policy.
struct JobCase {
  FfdBasis basis;
  std::array<int, 3> div, deg;
  FfdOutside outside;
};
const JobCase kJobCases[] = {
    {FfdBasis::kBezier, {3, 3, 3}, {3, 3, 3}, FfdOutside::kFalloff},
    {FfdBasis::kBSpline, {7, 6, 5}, {3, 2, 3}, FfdOutside::kKeep},
    {FfdBasis::kBSpline, {8, 8, 8}, {2, 2, 2}, FfdOutside::kExtrapolate},
    {FfdBasis::kBSpline, {6, 6, 6}, {3, 3, 3}, FfdOutside::kFalloff},
};

std::vector<FfdKernel> Kernels() {
  std::vector<FfdKernel> k = {FfdKernel::kPortable, FfdKernel::kAuto};
  if (FfdHasAvx2()) k.push_back(FfdKernel::kAvx2);
  return k;
}

TEST(Ffd, StridedBuffersGiveThePackedBits) {
  std::mt19937 rng(41);
  for (const JobCase& c : kJobCases) {
    FfdLattice L = Skewed(c.basis, c.div, c.deg);
    L.outside = c.outside;
    L.falloff = 0.6f;
    const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.15f);
    const std::vector<Vec3f> pts = RandomPoints(L, rng, 517, -0.3, 1.3);
    std::vector<Vec3f> normals(pts.size());
    std::normal_distribution<float> g;
    for (Vec3f& n : normals) n = Vec3f(g(rng), g(rng), g(rng)).normalized();
    const FfdBinding b = BindFfd(L, pts);
    for (FfdKernel kernel : Kernels()) {
      std::vector<Vec3f> out(pts.size()), nout(pts.size());
      FfdJob packed{&b, P, out, normals, nout};
      packed.kernel = kernel;
      ASSERT_TRUE(packed.Run());
      // Positions and normals of one interleaved vertex (stride 7 floats), normals 6 floats apart.
      test::Interleaved ip(pts.size(), 7, 0), in_n(normals, 6, 1), on(pts.size(), 7, 3);
      FfdJob strided{&b, P, ip.span(), in_n.cspan(), on.span()};
      strided.kernel = kernel;
      ASSERT_TRUE(strided.Run());
      EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(out), std::span<const Vec3f>(nout)) ==
                  test::Bytes(std::span<const Vec3f>(ip.Packed()), std::span<const Vec3f>(on.Packed())))
          << static_cast<int>(kernel);
      EXPECT_TRUE(ip.GapsUntouched());
      EXPECT_TRUE(on.GapsUntouched());
      // Normals in place in an interleaved buffer.
      test::Interleaved inplace(normals, 8, 4);
      FfdJob in_place{&b, P, ip.span(), inplace.cspan(), inplace.span()};
      in_place.kernel = kernel;
      ASSERT_TRUE(in_place.Run());
      EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(nout)) == test::Bytes(std::span<const Vec3f>(inplace.Packed())));
      // Any split of the strided job: the same bits, outputs poisoned before every run.
      test::ExpectAnySplitGivesTheSameBits(
          strided, [&] { ip.Poison(), on.Poison(); },
          [&] { return test::Bytes(std::span<const Vec3f>(ip.Packed()), std::span<const Vec3f>(on.Packed())); });
    }
  }
}

TEST(Ffd, AnySplitGivesTheSameBitsIntoAScatteredBuffer) {
  // The rig's use: the bound points scattered into a larger buffer (output_count > size()).
  std::mt19937 rng(43);
  for (const JobCase& c : kJobCases) {
    FfdLattice L = Skewed(c.basis, c.div, c.deg);
    L.outside = c.outside;
    const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.15f);
    const std::vector<Vec3f> pts = RandomPoints(L, rng, 400, -0.2, 1.2);
    FfdBinding b = BindFfd(L, pts);
    if (b.order.empty()) {
      b.order.resize(b.size());
      for (std::size_t i = 0; i < b.size(); ++i) b.order[i] = static_cast<std::uint32_t>(i);
    }
    for (std::uint32_t& o : b.order) o = 2 * o + 1;  // odd entries of a buffer of 2·#V + 1
    b.output_count = 2 * b.size() + 1;
    std::vector<Vec3f> nin(b.output_count), out(b.output_count), nout(b.output_count);
    std::normal_distribution<float> g;
    for (Vec3f& n : nin) n = Vec3f(g(rng), g(rng), g(rng)).normalized();
    for (FfdKernel kernel : Kernels()) {
      FfdJob job{&b, P, out, nin, nout};
      job.kernel = kernel;
      test::ExpectAnySplitGivesTheSameBits(
          job,
          [&] {
            test::Poison({out.data()->data(), 3 * out.size()});
            test::Poison({nout.data()->data(), 3 * nout.size()});
          },
          [&] { return test::Bytes(std::span<const Vec3f>(out), std::span<const Vec3f>(nout)); });
      // Only the odd entries are written: the even ones keep the poison.
      for (std::size_t i = 0; i < out.size(); i += 2) EXPECT_TRUE(std::isnan(out[i].x())) << i;
      for (std::size_t i = 1; i < out.size(); i += 2) EXPECT_FALSE(std::isnan(out[i].x())) << i;
    }
  }
}

TEST(Ffd, RunParallelAllocatesNothing) {
  std::mt19937 rng(47);
  FfdLattice L = Skewed(FfdBasis::kBSpline, {6, 6, 6}, {3, 3, 3});
  L.outside = FfdOutside::kFalloff;
  const std::vector<Vec3f> P = RandomControlPoints(L, rng, 0.15f);
  const std::vector<Vec3f> pts = RandomPoints(L, rng, 5000, -0.2, 1.2);
  const FfdBinding b = BindFfd(L, pts);
  std::vector<Vec3f> normals(pts.size(), Vec3f::UnitY());
  test::Interleaved ip(pts.size()), on(pts.size(), 7, 3);
  ThreadPool pool(3);
  std::vector<Vec3f> out(pts.size()), nout(pts.size());
  test::ExpectNoAllocation([&] {
    EXPECT_TRUE(RunParallel(FfdJob{&b, P, out, normals, nout}, pool, 64));
    EXPECT_TRUE((FfdJob{&b, P, ip.span(), normals, on.span()}.Run()));
    EXPECT_TRUE(RunParallel(FfdJob{&b, P, ip.span(), normals, on.span()}, pool, 100));
  });
}

}  // namespace
}  // namespace exo::core
