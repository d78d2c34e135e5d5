// Volume-preserving FFD: the squashed closed mesh gets its rest volume back, by the least-norm
// added displacement, with the held control points in place, per closed component.
#include "exo/core/offline/ffd_volume.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "exo/core/offline/deformer.h"
#include "exo/core/offline/ffd_deformer.h"
#include "exo/core/offline/obj.h"
#include "exo/core/offline/spec_node.h"
#include "exo/core/parallel.h"
#include "test_util.h"

namespace exo::core {
namespace {

// The lattice [-1.2, 1.2]³ around assets/sphere.obj (radius 1), quadratic B-splines, 4³ points;
// `copies` spheres side by side along x, 3 apart (one lattice over all of them).
FfdLattice SphereLattice(int copies = 1) {
  FfdLattice L;
  L.origin = Vec3f(-1.2f, -1.2f, -1.2f);
  L.axes = Eigen::Vector3f(2.4f + 3.0f * static_cast<float>(copies - 1), 2.4f, 2.4f).asDiagonal();
  L.basis = FfdBasis::kBSpline;
  L.divisions = {3 + 3 * (copies - 1), 3, 3};
  L.degree = {2, 2, 2};
  return L;
}

Mesh Spheres(int copies) {
  const Mesh one = ReadObj(test::AssetsDir() / "sphere.obj");
  Mesh m;
  m.positions.resize(one.positions.rows() * copies, 3);
  for (int c = 0; c < copies; ++c) {
    const Eigen::Index o = one.positions.rows() * c;
    m.positions.middleRows(o, one.positions.rows()) = one.positions;
    m.positions.middleRows(o, one.positions.rows()).col(0).array() += 3.0f * static_cast<float>(c);
    for (std::int32_t f = 0; f < one.face_count(); ++f) {
      std::vector<std::int32_t> face(one.face(f).begin(), one.face(f).end());
      for (auto& v : face) v += static_cast<std::int32_t>(o);
      m.AddFace(face);
    }
  }
  return m;
}

// Pushes the top control points (k = n) over the middle of each sphere down by `depth[c]`.
std::vector<Vec3f> Squashed(const FfdLattice& L, const std::vector<float>& depth, std::vector<std::uint8_t>* is_free) {
  std::vector<Vec3f> cps = L.RestControlPoints();
  is_free->assign(cps.size(), 1);
  for (int i = 0; i <= L.divisions[0]; ++i)
    for (int j = 1; j <= 2; ++j) {
      const int c = (i - 1) / 3, r = (i - 1) % 3;
      if (i == 0 || r == 2 || c >= static_cast<int>(depth.size())) continue;
      const int k = L.Index(i, j, L.divisions[2]);
      cps[static_cast<std::size_t>(k)].z() -= depth[static_cast<std::size_t>(c)];
      (*is_free)[static_cast<std::size_t>(k)] = 0;  // the user's moves stay
    }
  return cps;
}

// The deformed positions, double, from the control points (the FFD's definition).
std::vector<Eigen::Vector3d> Deformed(const FfdLattice& L, const Mesh& m, std::span<const Vec3f> cps) {
  std::vector<Eigen::Vector3d> x;
  for (const Vec3f& p : AsSpan(m.positions)) x.push_back(EvaluateFfd(L, cps, p.cast<double>()));
  return x;
}

// V and ∂V/∂P (the test's own formulas, dense over every control point) for one component.
double VolumeAndGradient(const FfdLattice& L, const Mesh& m, const std::vector<std::array<std::int32_t, 3>>& tris,
                         std::span<const Vec3f> cps, Eigen::VectorXd* grad) {
  const int K = L.ControlPointCount();
  const auto x = Deformed(L, m, cps);
  double V = 0.0;
  grad->setZero(3 * K);
  std::vector<double> w(static_cast<std::size_t>(K));
  for (const auto& t : tris) {
    const Eigen::Vector3d &a = x[static_cast<std::size_t>(t[0])], &b = x[static_cast<std::size_t>(t[1])],
                          &c = x[static_cast<std::size_t>(t[2])];
    V += a.dot(b.cross(c)) / 6.0;
    const Eigen::Vector3d g[3] = {b.cross(c) / 6.0, c.cross(a) / 6.0, a.cross(b) / 6.0};
    for (int i = 0; i < 3; ++i) {
      FfdControlWeights(L, m.positions.row(t[static_cast<std::size_t>(i)]).transpose().cast<double>(), w);
      for (int k = 0; k < K; ++k) grad->segment<3>(3 * k) += w[static_cast<std::size_t>(k)] * g[i];
    }
  }
  return V;
}

TEST(FfdVolume, SquashedSphereGetsItsRestVolumeBack) {
  const Mesh m = Spheres(1);
  const FfdLattice L = SphereLattice();
  const ClosedComponents comps = FindClosedComponents(m);
  ASSERT_EQ(comps.triangles.size(), 1u);
  EXPECT_EQ(comps.open_components, 0);
  std::vector<std::uint8_t> is_free;
  std::vector<Vec3f> cps = Squashed(L, {0.5f}, &is_free);
  const double rest = SignedVolume(comps.triangles[0], AsSpan(m.positions));
  EXPECT_NEAR(rest, 4.0 / 3.0 * M_PI, 0.03 * rest);  // a fine sphere of radius 1
  const double squashed = SignedVolume(comps.triangles[0], Deformed(L, m, cps));
  EXPECT_LT(squashed, 0.95 * rest);  // the squash loses volume

  const FfdVolumeSummary s = PreserveFfdVolume(L, AsSpan(m.positions), comps, cps, is_free);
  EXPECT_TRUE(s.converged) << s.message;
  EXPECT_LT(s.unreachable_component, 0);
  const double after = SignedVolume(comps.triangles[0], Deformed(L, m, cps));
  EXPECT_NEAR(after / rest, 1.0, 1e-6);
  EXPECT_NEAR(s.volume_rest[0], rest, 1e-12 * rest);
  EXPECT_NEAR(s.volume_before[0], squashed, 1e-9 * rest);
  EXPECT_NEAR(s.volume_after[0], after, 1e-9 * rest);
  EXPECT_GT(s.displacement_max, 0.01);
  EXPECT_EQ(s.free_control_points, 64 - 4);
}

// The least-norm δ subject to V(P + δ) = V̄, found independently of Ceres: Newton's projections
// of the origin onto the linearised constraint, δ ← g (V̄ − V(P + δ) + g·δ)/|g|², g = ∇V(P + δ),
// whose fixed point is the constraint's nearest point (δ ∥ ∇V).
TEST(FfdVolume, AddedDisplacementIsTheLeastNormOne) {
  const Mesh m = Spheres(1);
  const FfdLattice L = SphereLattice();
  const ClosedComponents comps = FindClosedComponents(m);
  std::vector<std::uint8_t> is_free;
  const std::vector<Vec3f> user = Squashed(L, {0.5f}, &is_free);
  std::vector<Vec3f> cps = user;
  const FfdVolumeSummary s = PreserveFfdVolume(L, AsSpan(m.positions), comps, cps, is_free);
  ASSERT_TRUE(s.converged) << s.message;

  const int K = L.ControlPointCount();
  const double target = SignedVolume(comps.triangles[0], AsSpan(m.positions));
  Eigen::VectorXd mask(3 * K), delta = Eigen::VectorXd::Zero(3 * K), g;
  for (int k = 0; k < K; ++k) mask.segment<3>(3 * k).setConstant(is_free[static_cast<std::size_t>(k)] ? 1.0 : 0.0);
  std::vector<Vec3f> probe(user.size());
  for (int it = 0; it < 30; ++it) {
    for (int k = 0; k < K; ++k)
      probe[static_cast<std::size_t>(k)] = (user[static_cast<std::size_t>(k)].cast<double>() + delta.segment<3>(3 * k)).cast<float>();
    // Double control points would be better; float ones limit the reference to ~1e-7, enough here.
    const double V = VolumeAndGradient(L, m, comps.triangles[0], probe, &g);
    g = g.cwiseProduct(mask);
    delta = g * ((target - V + g.dot(delta)) / g.squaredNorm());
  }
  Eigen::VectorXd solved(3 * K);
  for (int k = 0; k < K; ++k)
    solved.segment<3>(3 * k) = (cps[static_cast<std::size_t>(k)] - user[static_cast<std::size_t>(k)]).cast<double>();
  EXPECT_LT((solved - delta).lpNorm<Eigen::Infinity>(), 1e-4 * delta.lpNorm<Eigen::Infinity>())
      << "solved max " << solved.lpNorm<Eigen::Infinity>() << ", reference max " << delta.lpNorm<Eigen::Infinity>();
  EXPECT_NEAR(s.displacement_max, [&] {
    double d = 0.0;
    for (int k = 0; k < K; ++k) d = std::max(d, delta.segment<3>(3 * k).norm());
    return d;
  }(), 1e-4 * s.displacement_max);
  // No longer than the reference (which is on the constraint too).
  EXPECT_LT(solved.norm(), delta.norm() * (1.0 + 1e-4));
}

TEST(FfdVolume, HeldControlPointsDoNotMove) {
  const Mesh m = Spheres(1);
  const FfdLattice L = SphereLattice();
  const ClosedComponents comps = FindClosedComponents(m);
  std::vector<std::uint8_t> is_free;
  const std::vector<Vec3f> user = Squashed(L, {0.5f}, &is_free);
  for (int j = 0; j <= 3; ++j) is_free[static_cast<std::size_t>(L.Index(3, j, 1))] = 0;  // some more held
  std::vector<Vec3f> cps = user;
  const FfdVolumeSummary s = PreserveFfdVolume(L, AsSpan(m.positions), comps, cps, is_free);
  ASSERT_TRUE(s.converged) << s.message;
  EXPECT_EQ(s.free_control_points, 64 - 8);
  int moved = 0;
  for (std::size_t k = 0; k < cps.size(); ++k) {
    if (!is_free[k]) {
      EXPECT_EQ(cps[k], user[k]) << "held control point " << k << " moved";
    }
    moved += cps[k] != user[k];
  }
  EXPECT_GT(moved, 40);
  EXPECT_NEAR(SignedVolume(comps.triangles[0], Deformed(L, m, cps)) / s.volume_rest[0], 1.0, 1e-6);
}

TEST(FfdVolume, EachClosedComponentKeepsItsVolume) {
  const Mesh m = Spheres(2);
  const FfdLattice L = SphereLattice(2);
  const ClosedComponents comps = FindClosedComponents(m);
  ASSERT_EQ(comps.triangles.size(), 2u);
  std::vector<std::uint8_t> is_free;
  std::vector<Vec3f> cps = Squashed(L, {0.5f, 0.2f}, &is_free);
  const auto squashed = Deformed(L, m, cps);
  const double rest = SignedVolume(comps.triangles[0], AsSpan(m.positions));
  EXPECT_LT(SignedVolume(comps.triangles[0], squashed), 0.95 * rest);
  EXPECT_LT(SignedVolume(comps.triangles[1], squashed), 0.99 * rest);
  EXPECT_GT(SignedVolume(comps.triangles[1], squashed), SignedVolume(comps.triangles[0], squashed));
  const FfdVolumeSummary s = PreserveFfdVolume(L, AsSpan(m.positions), comps, cps, is_free);
  ASSERT_TRUE(s.converged) << s.message;
  const auto x = Deformed(L, m, cps);
  for (std::size_t c = 0; c < 2; ++c)
    EXPECT_NEAR(SignedVolume(comps.triangles[c], x) / s.volume_rest[c], 1.0, 1e-6) << "component " << c;
}

TEST(FfdVolume, ComponentsAreClosedOrCounted) {
  Mesh m = Spheres(1);
  const std::int32_t v = m.vertex_count();
  m.positions.conservativeResize(v + 3, 3);
  m.positions.bottomRows(3) << 5, 0, 0, 6, 0, 0, 5, 1, 0;
  const std::int32_t tri[3] = {v, v + 1, v + 2};
  m.AddFace(tri);  // an open triangle apart
  const ClosedComponents comps = FindClosedComponents(m);
  EXPECT_EQ(comps.triangles.size(), 1u);
  EXPECT_EQ(comps.open_components, 1);
}

// Through the spec: the entry's own moves and its "fixed" points stay, unless "volume_free" is
// "unfixed", which frees the moved ones (the fixed ones still stay).
core::Mesh RunSpec(const std::string& text, std::vector<Vec3f>* cps, std::vector<Vec3f>* rest_cps) {
  DeformStack stack = ParseDeformStack(ParseSpecText(text, "spec.json"));
  SerialRunner runner;
  const Mesh out = stack.Run(Spheres(1), runner);
  const auto bound = BoundLatticeOf(*stack.deformers[0]);
  *cps = bound->control_points;
  *rest_cps = bound->rest_control_points;
  return out;
}

std::string SquashSpec(const std::string& extra) {
  std::string disp;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k)
        disp += std::string(disp.empty() ? "" : ", ") + (k == 3 && i % 3 && j % 3 ? "[0, 0, -0.5]" : "[0, 0, 0]");
  return R"({"deformers": [{"type": "ffd", "origin": [-1.2, -1.2, -1.2], "axes": [[2.4, 0, 0], [0, 2.4, 0], [0, 0, 2.4]],
    "divisions": [3, 3, 3], "basis": "bspline", "degree": 2, "preserve_volume": true, "displacements": [)" + disp + "]" + extra + "}]}";
}

TEST(FfdVolume, SpecKeepsTheUsersMovesAndTheFixedPoints) {
  const FfdLattice L = SphereLattice();
  std::vector<Vec3f> cps, rest;
  const Mesh out = RunSpec(SquashSpec(R"(, "fixed": [0, 63])"), &cps, &rest);
  const ClosedComponents comps = FindClosedComponents(out);
  const double rest_volume = SignedVolume(comps.triangles[0], AsSpan(Spheres(1).positions));
  EXPECT_NEAR(SignedVolume(comps.triangles[0], AsSpan(out.positions)) / rest_volume, 1.0, 1e-6);
  for (int i = 1; i <= 2; ++i)
    for (int j = 1; j <= 2; ++j) {
      const std::size_t k = static_cast<std::size_t>(L.Index(i, j, 3));
      EXPECT_EQ(cps[k], Vec3f(rest[k] - Vec3f(0.0f, 0.0f, 0.5f))) << "moved point " << k;
    }
  EXPECT_EQ(cps[0], rest[0]);
  EXPECT_EQ(cps[63], rest[63]);
  EXPECT_NE(cps[1], rest[1]);

  // "unfixed": the moved points give way too (the squash is partly undone), the fixed ones stay.
  std::vector<Vec3f> cps2, rest2;
  const Mesh out2 = RunSpec(SquashSpec(R"(, "fixed": [0, 63], "volume_free": "unfixed")"), &cps2, &rest2);
  EXPECT_NEAR(SignedVolume(comps.triangles[0], AsSpan(out2.positions)) / rest_volume, 1.0, 1e-6);
  const std::size_t top = static_cast<std::size_t>(L.Index(1, 1, 3));
  EXPECT_GT(cps2[top].z(), cps[top].z() + 0.01f);
  EXPECT_EQ(cps2[0], rest2[0]);
  EXPECT_EQ(cps2[63], rest2[63]);
}

}  // namespace
}  // namespace exo::core
