#include "exo/core/twist.h"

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

TEST(Twist, ValidateRejectsBadInput) {
  TwistParams p;
  EXPECT_TRUE(p.IsValid(nullptr));
  p.rate = std::numeric_limits<float>::quiet_NaN();
  std::string why;
  EXPECT_FALSE(p.IsValid(&why));
  EXPECT_NE(why.find("rate"), std::string::npos);
  p.rate = 1;
  p.axis = -1;
  EXPECT_FALSE(p.IsValid(nullptr));
  TwistParams ok;
  std::vector<Vec3f> in(3), out(2), out3(3);
  EXPECT_FALSE((TwistJob{&ok, in, out, {}, {}}.Validate()));
  EXPECT_FALSE((TwistJob{nullptr, in, out3, {}, {}}.Validate()));
  EXPECT_FALSE((TwistJob{&ok, in, out3, in, out}.Validate()));
  EXPECT_TRUE((TwistJob{&ok, in, out3, {}, {}}.Validate()));
}

TEST(Twist, FormulaAtHandCheckedPoints) {
  struct Case {
    int axis;
    float rate;
    Vec3f in, expected;
  };
  const Case cases[] = {
      {2, kPi / 2, {1, 0, 1}, {0, 1, 1}},                       // θ = π/2: (x, y) = (1, 0) → (0, 1)
      {2, 1.0f, {1, 2, 0.5f}, {-0.0812685f, 2.2345906f, 0.5f}},  // cos .5 − 2 sin .5, sin .5 + 2 cos .5
      {0, kPi, {1, 0, 1}, {1, 0, -1}},                           // axis x turns (y, z) by π
      {1, kPi, {1, 0.5f, 0}, {0, 0.5f, -1}},                     // axis y turns (z, x) by π/2
      {2, 3.0f, {0, 0, 7}, {0, 0, 7}},                           // the axis itself stays
  };
  for (const auto& c : cases) {
    TwistParams p;
    p.axis = c.axis;
    p.rate = c.rate;
    const Vec3f in[] = {c.in};
    std::vector<Vec3f> out(1);
    ASSERT_TRUE((TwistJob{&p, in, out, {}, {}}.Run()));
    EXPECT_LT((out[0] - c.expected).norm(), 1e-5f) << c.axis << " " << out[0].transpose();
  }
}

TEST(Twist, LocalFrame) {
  // Local x = world y, local y = world z, local z = world x, origin (1, 1, 0).
  TwistParams p;
  p.rate = kPi / 2;
  p.frame.origin = Vec3f(1, 1, 0);
  p.frame.axes.col(0) = Vec3f(0, 1, 0);
  p.frame.axes.col(1) = Vec3f(0, 0, 1);
  p.frame.axes.col(2) = Vec3f(1, 0, 0);
  // World (2, 2, 0) is local (1, 0, 1); θ = π/2 takes it to local (0, 1, 1) = world (2, 1, 1).
  const Vec3f in[] = {{2, 2, 0}};
  std::vector<Vec3f> out(1);
  ASSERT_TRUE((TwistJob{&p, in, out, {}, {}}.Run()));
  EXPECT_LT((out[0] - Vec3f(2, 1, 1)).norm(), 1e-6f) << out[0].transpose();
}

TEST(Twist, RateZeroIsTheIdentity) {
  TwistParams p;
  p.rate = 0;
  test::ExpectIdentity(p);
}

TEST(Twist, JacobianMatchesFiniteDifferencesAndPreservesVolume) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1, 1);
  for (int axis = 0; axis < 3; ++axis) {
    TwistParams p;
    p.axis = axis;
    p.rate = 2.3f;
    for (int k = 0; k < 30; ++k) {
      const Eigen::Vector3d q(u(rng), u(rng), u(rng));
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
      EXPECT_LT((J.cast<double>() - Jfd).cwiseAbs().maxCoeff(), 3e-3) << axis << " " << k;
      EXPECT_NEAR(J.determinant(), 1.0, 1e-5);
    }
  }
}

TEST(Twist, NormalsStayPerpendicularToTheTwistedSurface) {
  // A plane y = 0 patch: tangents (1,0,0), (0,0,1), normal (0,1,0). After the twist the normal must be
  // perpendicular to the images of both tangents (the columns J·t).
  TwistParams p;
  p.rate = 1.7f;
  const Vec3f in[] = {{0.3f, 0, 0.4f}};
  const Vec3f n[] = {{0, 1, 0}};
  std::vector<Vec3f> out(1), nout(1, Vec3f::Constant(std::numeric_limits<float>::quiet_NaN()));
  ASSERT_TRUE((TwistJob{&p, in, out, n, nout}.Run()));
  // The tangents' images by central differences of the map (not the Jacobian the job uses).
  auto image = [&](const Vec3f& t) {
    const double h = 1e-3;
    return Eigen::Vector3d(((p.Map(in[0] + static_cast<float>(h) * t) - p.Map(in[0] - static_cast<float>(h) * t)).cast<double>() / (2 * h)).normalized());
  };
  EXPECT_NEAR(nout[0].cast<double>().dot(image(Vec3f(1, 0, 0))), 0.0, 1e-3);
  EXPECT_NEAR(nout[0].cast<double>().dot(image(Vec3f(0, 0, 1))), 0.0, 1e-3);
  EXPECT_NEAR(nout[0].norm(), 1.0f, 1e-6f);
  EXPECT_GT(nout[0].y(), 0.5f);  // still facing +y mostly (the twist turns it by rate·z about z)
}

TEST(Twist, AnySplitGivesTheSameBits) {
  TwistParams p;
  p.rate = 0.9f;
  p.axis = 1;
  test::ExpectAnySplitGivesTheSameBits(p);
}

}  // namespace
}  // namespace exo::core
