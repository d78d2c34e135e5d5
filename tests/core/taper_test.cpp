#include "exo/core/taper.h"

#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "core/global_deformation_checks.h"
#include "exo/core/job.h"

namespace exo::core {
namespace {

TEST(Taper, ValidateRejectsBadInput) {
  TaperParams p;
  p.z0 = p.z1 = 1.0f;
  EXPECT_FALSE(p.IsValid(nullptr));
  p.z1 = 2.0f;
  EXPECT_TRUE(p.IsValid(nullptr));
  p.s0 = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(p.IsValid(nullptr));
  p.s0 = 1.0f;
  p.axis = 3;
  EXPECT_FALSE(p.IsValid(nullptr));
  TaperParams ok;
  std::vector<Vec3f> in(3), out(2), out3(3);
  EXPECT_FALSE((TaperJob{&ok, in, out, {}, {}}.Validate()));
  EXPECT_FALSE((TaperJob{nullptr, in, out3, {}, {}}.Validate()));
  EXPECT_FALSE((TaperJob{&ok, in, out3, in, out}.Validate()));
  EXPECT_TRUE((TaperJob{&ok, in, out3, {}, {}}.Validate()));
}

TEST(Taper, SeedFormulaAtHandCheckedPoints) {
  // Range [0, 2], scale [1, 0]: s(z) = (2 − z)/2, the classic (max z − z)/(max z − min z).
  TaperParams p;
  p.z0 = 0;
  p.z1 = 2;
  const Vec3f in[] = {{1, 2, 0}, {1, 2, 1}, {1, 2, 2}, {1, -2, 0.5f}, {3, 3, -1}, {3, 3, 5}};
  const Vec3f expected[] = {{1, 2, 0}, {0.5f, 1, 1}, {0, 0, 2}, {0.75f, -1.5f, 0.5f}, {3, 3, -1}, {0, 0, 5}};
  std::vector<Vec3f> out(6);
  ASSERT_TRUE((TaperJob{&p, in, out, {}, {}}.Run()));
  for (int i = 0; i < 6; ++i) EXPECT_LT((out[i] - expected[i]).norm(), 1e-6f) << i;
}

TEST(Taper, AxisXAndLocalFrame) {
  TaperParams p;
  p.axis = 0;
  p.z0 = 0;
  p.z1 = 1;
  p.s0 = 1;
  p.s1 = 3;
  // Local frame rotated 90° about z and shifted: local x = world y.
  p.frame.origin = Vec3f(1, 0, 0);
  p.frame.axes << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  // World point origin + 0.5·(local x) + 1·(local y) + 2·(local z).
  const Vec3f q(0.5f, 1, 2);
  const Vec3f w = p.frame.WorldFromLocal(q);
  std::vector<Vec3f> out(1);
  const Vec3f in[] = {w};
  ASSERT_TRUE((TaperJob{&p, in, out, {}, {}}.Run()));
  const Vec3f expected = p.frame.WorldFromLocal(Vec3f(0.5f, 2, 4));  // s = 2
  EXPECT_LT((out[0] - expected).norm(), 1e-5f);
}

TEST(Taper, IdentityWhenScaleIsOne) {
  TaperParams p;
  p.z0 = -1;
  p.z1 = 1;
  p.s0 = p.s1 = 1;
  test::ExpectIdentity(p);
}

TEST(Taper, NormalsFollowTheCofactorOfAFiniteDifferenceJacobian) {
  TaperParams p;
  p.z0 = 0;
  p.z1 = 1;
  p.s0 = 1.5f;
  p.s1 = 0.25f;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.05f, 0.95f);
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d q(u(rng) - 0.5, u(rng) - 0.5, u(rng));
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
    EXPECT_LT((J.cast<double>() - Jfd).cwiseAbs().maxCoeff(), 2e-3) << k;
    // det J = s².
    const double s = p.s0 + (p.s1 - p.s0) * q.z();
    EXPECT_NEAR(J.determinant(), s * s, 1e-5);
    // The job's normals: n' ∝ cof(J) n = det(J) J^-T n, with J by finite differences.
    const Eigen::Vector3d n = Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized();
    const Vec3f in[] = {q.cast<float>()}, nin[] = {n.cast<float>()};
    std::vector<Vec3f> out(1), nout(1, Vec3f::Constant(std::numeric_limits<float>::quiet_NaN()));
    ASSERT_TRUE((TaperJob{&p, in, out, nin, nout}.Run()));
    const Eigen::Vector3d expected = (Jfd.determinant() * Jfd.inverse().transpose() * n).normalized();
    EXPECT_LT((nout[0].cast<double>() - expected).norm(), 5e-3) << k;
  }
}

TEST(Taper, AnySplitGivesTheSameBits) {
  TaperParams p;
  p.z0 = 0;
  p.z1 = 1;
  test::ExpectAnySplitGivesTheSameBits(p);
}

}  // namespace
}  // namespace exo::core
