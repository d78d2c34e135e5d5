#include "exo/core/grid2d.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "exo/core/job.h"
#include "exo/core/offline/grid2d_bind.h"

namespace exo::core {
namespace {

using V2 = Eigen::Vector2d;

/// A regular nu by nv grid with spacing 1 from the origin, optionally jittered.
std::vector<V2> RegularGrid(int nu, int nv, double jitter = 0, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-jitter, jitter);
  std::vector<V2> g;
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) g.emplace_back(i + u(rng), j + u(rng));
  return g;
}

std::vector<Vec2f> ToFloat(const std::vector<V2>& g) {
  std::vector<Vec2f> out;
  for (const auto& p : g) out.push_back(p.cast<float>());
  return out;
}

TEST(Grid2d, InverseBilinearRoundTripsOnRandomConvexQuads) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.3, 0.3), unit(0, 1), scale(0.01, 100);
  int tested = 0;
  for (int q = 0; q < 2000; ++q) {
    const double s = scale(rng);
    const V2 offset(jitter(rng) * 10, jitter(rng) * 10);
    const V2 p00 = s * V2(jitter(rng), jitter(rng)) + offset, p10 = s * V2(1 + jitter(rng), jitter(rng)) + offset;
    const V2 p01 = s * V2(jitter(rng), 1 + jitter(rng)) + offset, p11 = s * V2(1 + jitter(rng), 1 + jitter(rng)) + offset;
    const V2 quad[4] = {p00, p10, p01, p11};
    if (!IsValidRestGrid(quad, 2, 2, nullptr)) continue;  // not convex: no promise
    ++tested;
    for (int k = 0; k < 5; ++k) {
      const double u = unit(rng), v = unit(rng);
      const V2 p = Bilinear(p00, p10, p01, p11, u, v);
      const auto uv = InverseBilinear(p00, p10, p01, p11, p);
      ASSERT_TRUE(uv.has_value()) << q;
      EXPECT_NEAR(uv->x(), u, 1e-9) << q;
      EXPECT_NEAR(uv->y(), v, 1e-9) << q;
    }
  }
  EXPECT_GT(tested, 1500);
}

TEST(Grid2d, InverseBilinearOnParallelogramsTrapezoidsAndOutside) {
  // A parallelogram (g = 0: the equation is linear).
  const V2 a(0, 0), b(2, 1), c(0.5, 1.5), d = b + c - a;
  auto uv = InverseBilinear(a, b, c, d, Bilinear(a, b, c, d, 0.3, 0.8));
  ASSERT_TRUE(uv);
  EXPECT_NEAR(uv->x(), 0.3, 1e-12);
  EXPECT_NEAR(uv->y(), 0.8, 1e-12);
  // A trapezoid with P01P11 parallel to P00P10: hand-checked centre (0.75, 0.5) at (u, v) = (0.5, 0.5).
  uv = InverseBilinear(V2(0, 0), V2(2, 0), V2(0, 1), V2(1, 1), V2(0.75, 0.5));
  ASSERT_TRUE(uv);
  EXPECT_NEAR(uv->x(), 0.5, 1e-12);
  EXPECT_NEAR(uv->y(), 0.5, 1e-12);
  // The other pair of edges parallel (g × f = 0 with g ≠ 0).
  uv = InverseBilinear(V2(0, 0), V2(1, 0), V2(0, 2), V2(1, 1), V2(0.5, 0.75));
  ASSERT_TRUE(uv);
  EXPECT_NEAR(uv->x(), 0.5, 1e-12);
  EXPECT_NEAR(uv->y(), 0.5, 1e-12);
  EXPECT_FALSE(InverseBilinear(V2(0, 0), V2(1, 0), V2(0, 1), V2(1, 1), V2(1.5, 0.5)));
  EXPECT_FALSE(InverseBilinear(V2(0, 0), V2(1, 0), V2(0, 1), V2(1, 1), V2(0.5, -0.01)));
}

// The reason IsValidRestGrid gives ("" when it accepts the grid).
std::string RestGridReason(std::span<const V2> rest, int nu, int nv) {
  std::string why;
  const bool ok = IsValidRestGrid(rest, nu, nv, &why);
  EXPECT_EQ(ok, IsValidRestGrid(rest, nu, nv, nullptr));
  return ok ? std::string() : why.empty() ? std::string("(rejected with no reason)") : why;
}

TEST(Grid2d, RestGridCheckNamesNonConvexAndFlippedCells) {
  EXPECT_NE(RestGridReason(std::vector<V2>(3, V2(0, 0)), 2, 2).find("nu·nv points"), std::string::npos);
  EXPECT_EQ(RestGridReason(RegularGrid(4, 3), 4, 3), "");
  auto g = RegularGrid(4, 3);
  g[1 + 4 * 1] = V2(0.2, 0.2);  // point (1, 1) pushed inside cell (0, 0): a reflex corner there
  const std::string bad = RestGridReason(g, 4, 3);
  EXPECT_NE(bad.find("cell (0, 0) (points 0, 1, 4, 5) is not strictly convex"), std::string::npos) << bad;
  // A mirrored grid is fine as a whole; one flipped cell is not.
  auto m = RegularGrid(3, 2);
  for (auto& p : m) p.x() = -p.x();
  EXPECT_EQ(RestGridReason(m, 3, 2), "");
  auto f = RegularGrid(4, 2);
  // Cell (1, 0) flipped: swap its right column with its left (x of points 2 and 6 goes to 0.5 < 1).
  f = {V2(0, 0), V2(3, 0), V2(2, 0), V2(5, 0), V2(0, 1), V2(3, 1), V2(2, 1), V2(5, 1)};
  const std::string flipped = RestGridReason(f, 4, 2);
  EXPECT_NE(flipped.find("cell (1, 0) (points 1, 2, 5, 6) is flipped"), std::string::npos) << flipped;
  EXPECT_NE(RestGridReason(std::vector<V2>(4, V2(1, 1)), 2, 2).find("no area"), std::string::npos);
}

TEST(Grid2d, BilinearMapAtHandCheckedPoints) {
  // Rest: the unit square. Deformed: P00 = (0,0), P10 = (2,0), P01 = (0,1), P11 = (3,2).
  const std::vector<V2> rest = {V2(0, 0), V2(1, 0), V2(0, 1), V2(1, 1)};
  const std::vector<Vec2f> deformed = {Vec2f(0, 0), Vec2f(2, 0), Vec2f(0, 1), Vec2f(3, 2)};
  const Vec3f in[] = {{0.5f, 0.5f, 7}, {0.25f, 0.5f, -1}, {1, 1, 0}, {1.5f, 0.5f, 3}, {0, 0, 0}};
  const auto b = BindGrid2d(in, GridPlane::kXY, rest, 2, 2);
  ASSERT_TRUE(b.IsValid(nullptr));
  std::vector<Vec3f> out(5);
  ASSERT_TRUE((Grid2dJob{&b, deformed, in, out}.Run()));
  // (u, v) = (0.5, 0.5): all weights 1/4 → (1.25, 0.75).
  EXPECT_LT((out[0] - Vec3f(1.25f, 0.75f, 7)).norm(), 1e-6f) << out[0].transpose();
  // (0.25, 0.5): weights P00 .375, P01 .375, P10 .125, P11 .125 → (0.625, 0.625).
  EXPECT_LT((out[1] - Vec3f(0.625f, 0.625f, -1)).norm(), 1e-6f) << out[1].transpose();
  EXPECT_LT((out[2] - Vec3f(3, 2, 0)).norm(), 1e-6f);
  EXPECT_EQ(out[3], in[3]);  // outside: unchanged
  EXPECT_EQ(b.cells[3], -1);
  EXPECT_LT(out[4].norm(), 1e-7f);
}

TEST(Grid2d, PlanesPassTheThirdCoordinateThrough) {
  const std::vector<V2> rest = {V2(0, 0), V2(1, 0), V2(0, 1), V2(1, 1)};
  const std::vector<Vec2f> shifted = {Vec2f(1, 0), Vec2f(2, 0), Vec2f(1, 1), Vec2f(2, 1)};  // +1 along the first axis
  const Vec3f in[] = {{0.5f, 0.25f, 0.75f}};
  std::vector<Vec3f> out(1);
  const std::pair<GridPlane, Vec3f> cases[] = {{GridPlane::kXY, {1.5f, 0.25f, 0.75f}},   // (x, y) = (.5, .25)
                                               {GridPlane::kYZ, {0.5f, 1.25f, 0.75f}},   // (y, z) = (.25, .75)
                                               {GridPlane::kZX, {0.5f, 0.25f, 1.75f}}};  // (z, x) = (.75, .5)
  for (const auto& [plane, expected] : cases) {
    const auto b = BindGrid2d(in, plane, rest, 2, 2);
    ASSERT_TRUE((Grid2dJob{&b, shifted, in, out}.Run()));
    EXPECT_LT((out[0] - expected).norm(), 1e-6f) << static_cast<int>(plane) << " " << out[0].transpose();
  }
}

TEST(Grid2d, UndeformedGridIsTheIdentity) {
  const auto rest = RegularGrid(7, 5, 0.25, 3);
  ASSERT_TRUE(IsValidRestGrid(rest, 7, 5, nullptr));
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> x(-1, 7), y(-1, 5);
  std::vector<Vec3f> in(2000), out(2000);
  for (auto& p : in) p = {x(rng), y(rng), x(rng)};
  const auto b = BindGrid2d(in, GridPlane::kXY, rest, 7, 5);
  EXPECT_GT(b.inside_count(), 800u);
  ASSERT_TRUE((Grid2dJob{&b, ToFloat(rest), in, out}.Run()));
  for (std::size_t i = 0; i < in.size(); ++i) EXPECT_LT((out[i] - in[i]).norm(), 2e-6f) << i;
}

TEST(Grid2d, BucketSearchAgreesWithBruteForce) {
  const int nu = 12, nv = 9;
  const auto rest = RegularGrid(nu, nv, 0.3, 11);
  ASSERT_TRUE(IsValidRestGrid(rest, nu, nv, nullptr));
  std::mt19937 rng(13);
  std::uniform_real_distribution<float> x(-0.5f, nu - 0.5f), y(-0.5f, nv - 0.5f);
  std::vector<Vec3f> in(5000);
  for (auto& p : in) p = {x(rng), y(rng), 0};
  const auto b = BindGrid2d(in, GridPlane::kXY, rest, nu, nv);
  auto at = [&](int i, int j) { return rest[static_cast<std::size_t>(i + nu * j)]; };
  for (std::size_t k = 0; k < in.size(); ++k) {
    int found = -1;
    std::optional<V2> uv;
    for (int c = 0; c < (nu - 1) * (nv - 1) && found < 0; ++c) {
      const int i = c % (nu - 1), j = c / (nu - 1);
      uv = InverseBilinear(at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1), V2(in[k].x(), in[k].y()));
      if (uv) found = c;
    }
    ASSERT_EQ(b.cells[k], found) << k;
    if (found >= 0) {
      EXPECT_LT((b.uv[k] - uv->cast<float>()).norm(), 1e-6f);
    }
  }
}

TEST(Grid2d, AnySplitGivesTheSameBits) {
  const int nu = 30, nv = 20;
  const auto rest = RegularGrid(nu, nv, 0.2, 5);
  const auto deformed = ToFloat(RegularGrid(nu, nv, 0.6, 6));
  std::mt19937 rng(15);
  std::uniform_real_distribution<float> x(-1, nu), y(-1, nv);
  const std::size_t n = 10007;
  // Outputs start as NaN: a point a run does not write shows.
  const Vec3f nan = Vec3f::Constant(std::numeric_limits<float>::quiet_NaN());
  std::vector<Vec3f> in(n), a(n, nan), c(n, nan);
  for (auto& p : in) p = {x(rng), y(rng), x(rng)};
  const auto b = BindGrid2d(in, GridPlane::kXY, rest, nu, nv);
  ASSERT_TRUE((Grid2dJob{&b, deformed, in, a}.Run()));
  for (std::size_t i = 0; i < n; ++i) ASSERT_FALSE(std::isnan(a[i].x())) << i;
  ThreadPool pool(4);
  ASSERT_TRUE(RunParallel(Grid2dJob{&b, deformed, in, c}, pool, 333));
  EXPECT_EQ(0, std::memcmp(a.data(), c.data(), n * sizeof(Vec3f)));
  EXPECT_FALSE((Grid2dJob{&b, std::span<const Vec2f>(deformed).first(5), in, c}.Validate()));
}

}  // namespace
}  // namespace exo::core
