#include "exo/core/bend.h"

#include <gtest/gtest.h>

#include <cstring>
#include <limits>
#include <numbers>
#include <random>

#include "core/global_deformation_checks.h"
#include "exo/core/job.h"

namespace exo::core {
namespace {

constexpr float kPi = std::numbers::pi_v<float>;

BendParams QuarterTurn() {
  // [0, 1] bends by π/2 about the centre line y = 1, z = 0.
  BendParams p;
  p.zmin = 0;
  p.zmax = 1;
  p.y0 = 1;
  p.rate = kPi / 2;
  return p;
}

TEST(Bend, ValidateRejectsBadInput) {
  BendParams p = QuarterTurn();
  EXPECT_TRUE(p.IsValid(nullptr));
  p.zmax = p.zmin;
  std::string why;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_NE(why.find("zmax"), std::string::npos);
  p = QuarterTurn();
  p.rate = 0;
  EXPECT_FALSE(p.IsValid(nullptr));
  p = QuarterTurn();
  p.y0 = std::numeric_limits<float>::infinity();
  EXPECT_FALSE(p.IsValid(nullptr));
  std::vector<Vec3f> in(3), out(2);
  const BendParams ok = QuarterTurn();
  EXPECT_FALSE((BendJob{&ok, in, out, {}, {}}.Validate()));
}

TEST(Bend, SeedFormulaAtHandCheckedPoints) {
  const BendParams p = QuarterTurn();
  const float h = std::sqrt(0.5f);
  const Vec3f in[] = {{3, 0.5f, -1}, {0, 0, 0}, {0, 0, 0.5f}, {0, 0, 1}, {0, 0.5f, 1}, {0, 0, 2}, {0.7f, 0.5f, 3}};
  const Vec3f expected[] = {
      {3, 0.5f, -1},    // z < zmin: unchanged
      {0, 0, 0},        // θ = 0
      {0, 1 - h, h},    // θ = π/4, R = 1: y' = 1 − cos θ, z' = sin θ
      {0, 1, 1},        // θ = π/2
      {0, 1, 0.5f},     // R = 0.5
      {0, 2, 1},        // beyond zmax: y' = y0 − R cos θ + (z − zmax) sin θ = 2, z' = R sin θ + 0 = 1
      {0.7f, 3, 0.5f},  // R = 0.5, z − zmax = 2: y' = 1 + 2, z' = 0.5
  };
  std::vector<Vec3f> out(7);
  ASSERT_TRUE((BendJob{&p, in, out, {}, {}}.Run()));
  for (int i = 0; i < 7; ++i) EXPECT_LT((out[i] - expected[i]).norm(), 1e-6f) << i << ": " << out[i].transpose();
}

TEST(Bend, ContinuousAtZminAndZmax) {
  BendParams p;
  p.zmin = -0.3f;
  p.zmax = 0.6f;
  p.y0 = 0.8f;
  p.rate = 2.2f;
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(-1, 1);
  for (float z : {p.zmin, p.zmax}) {
    for (int k = 0; k < 20; ++k) {
      const float x = u(rng), y = u(rng);
      const float eps = 1e-4f;
      const Vec3f below = p.Map(Vec3f(x, y, z - eps)), at = p.Map(Vec3f(x, y, z)), above = p.Map(Vec3f(x, y, z + eps));
      // A jump would show as a gap of order 1; continuity leaves O(eps·|J|).
      EXPECT_LT((below - at).norm(), 1e-3f) << z;
      EXPECT_LT((above - at).norm(), 1e-3f) << z;
    }
  }
  // At zmin the bend is the identity; at zmax the bent-region and beyond-zmax formulas agree.
  EXPECT_LT((p.Map(Vec3f(0.2f, 0.1f, p.zmin)) - Vec3f(0.2f, 0.1f, p.zmin)).norm(), 1e-6f);
  const float theta = p.rate * (p.zmax - p.zmin), R = p.y0 - 0.1f;
  EXPECT_LT((p.Map(Vec3f(0.2f, 0.1f, p.zmax)) - Vec3f(0.2f, p.y0 - R * std::cos(theta), p.zmin + R * std::sin(theta))).norm(), 1e-6f);
}

TEST(Bend, KeepsLengthAlongTheCentreRadiusLine) {
  // With k·R = 1 (y = y0 − 1/k) the bent region is an arc of radius 1/k: points at equal z steps
  // stay at equal arc-length steps, and the part beyond zmax keeps its length.
  BendParams p = QuarterTurn();
  p.y0 = 1.0f / p.rate;
  const Vec3f a = p.Map(Vec3f(0, 0, 0.25f)), b = p.Map(Vec3f(0, 0, 0.5f));
  const float chord = 2.0f / p.rate * std::sin(p.rate * 0.25f / 2.0f);
  EXPECT_NEAR((b - a).norm(), chord, 1e-6f);
  EXPECT_NEAR((p.Map(Vec3f(0, 0, 3)) - p.Map(Vec3f(0, 0, 1))).norm(), 2.0f, 1e-5f);
}

TEST(Bend, JacobianMatchesFiniteDifferences) {
  BendParams p;
  p.zmin = 0;
  p.zmax = 1;
  p.y0 = 0.7f;
  p.rate = 1.9f;
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(-1, 1), z(-0.9f, 1.9f);
  int n = 0;
  while (n < 60) {
    const Eigen::Vector3d q(u(rng), u(rng), z(rng));
    if (std::abs(q.z() - p.zmin) < 0.01 || std::abs(q.z() - p.zmax) < 0.01) continue;  // the kinks
    ++n;
    Eigen::Matrix3f J;
    p.Map(q.cast<float>(), &J);
    Eigen::Matrix3d Jfd;
    const double h = 1e-3;
    for (int d = 0; d < 3; ++d) {
      Eigen::Vector3d a = q, b = q;
      a[d] += h;
      b[d] -= h;
      Jfd.col(d) = (p.Map(a.cast<float>()).cast<double>() - p.Map(b.cast<float>()).cast<double>()) / (2 * h);
    }
    EXPECT_LT((J.cast<double>() - Jfd).cwiseAbs().maxCoeff(), 3e-3) << q.transpose();
    const double det = q.z() < p.zmin ? 1.0 : q.z() <= p.zmax ? p.rate * (p.y0 - q.y()) : 1.0;
    EXPECT_NEAR(J.determinant(), det, 1e-5);
    // The job's normals: n' ∝ cof(J) n = det(J) J^-T n, with J by finite differences.
    const Eigen::Vector3d nd = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const Vec3f in[] = {q.cast<float>()}, nin[] = {nd.cast<float>()};
    std::vector<Vec3f> out(1), nout(1, Vec3f::Constant(std::numeric_limits<float>::quiet_NaN()));
    ASSERT_TRUE((BendJob{&p, in, out, nin, nout}.Run()));
    const Eigen::Vector3d expected = (Jfd.determinant() * Jfd.inverse().transpose() * nd).normalized();
    EXPECT_LT((nout[0].cast<double>() - expected).norm(), 1e-2) << q.transpose();
  }
}

TEST(Bend, AnySplitGivesTheSameBits) { test::ExpectAnySplitGivesTheSameBits(QuarterTurn()); }

}  // namespace
}  // namespace exo::core
