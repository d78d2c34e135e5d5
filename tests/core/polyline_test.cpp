#include "exo/core/polyline.h"

#include <gtest/gtest.h>

#include <cstring>
#include <numbers>
#include <random>

#include "exo/core/job.h"
#include "exo/core/offline/polyline_bind.h"

namespace exo::core {
namespace {

/// Binds `in` to `rest` and places it along `deformed`.
std::vector<Vec3f> Deform(std::span<const Vec3f> in, std::span<const Vec3f> rest, std::span<const Vec3f> deformed,
                          PolylineBinding* binding_out = nullptr) {
  const PolylineBinding b = BindPolyline(in, rest);
  EXPECT_TRUE(b.IsValid(nullptr));
  std::vector<Eigen::Quaternionf> rotations(rest.size() - 1);
  EXPECT_TRUE(PolylineRotations(rest, deformed, rotations));
  std::vector<Vec3f> out(in.size());
  EXPECT_TRUE((PolylineJob{&b, deformed, rotations, out}.Run()));
  if (binding_out) *binding_out = b;
  return out;
}

std::vector<Vec3f> RandomPoints(std::size_t n, float lo, float hi, bool planar, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<Vec3f> p(n);
  for (auto& v : p) v = {u(rng), u(rng), planar ? 0.0f : u(rng)};
  return p;
}

// A zig-zag in the xy plane with bends of both signs.
const std::vector<Vec3f> kZigZag = {{0, 0, 0}, {1, 0, 0}, {1.5f, 1, 0}, {2.5f, 0.8f, 0}, {3, -0.5f, 0}};

TEST(Polyline, MinimalRotation) {
  const Eigen::Vector3d a = Eigen::Vector3d(1, 2, 3).normalized(), b = Eigen::Vector3d(-2, 0.5, 1).normalized();
  const Eigen::Quaterniond q = MinimalRotation(a, b);
  EXPECT_LT((q * a - b).norm(), 1e-12);
  // The axis is a × b: vectors along it do not move.
  EXPECT_LT((q * a.cross(b) - a.cross(b)).norm(), 1e-12);
  EXPECT_NEAR(q.angularDistance(Eigen::Quaterniond::Identity()), std::acos(a.dot(b)), 1e-12);
  EXPECT_TRUE(MinimalRotation(a, a).isApprox(Eigen::Quaterniond::Identity()));
  // Opposite directions: a half turn about an axis perpendicular to a.
  for (const Eigen::Vector3d& d : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 0, -1), a}) {
    const Eigen::Quaterniond h = MinimalRotation(d, -d);
    EXPECT_LT((h * d + d).norm(), 1e-12);
    EXPECT_NEAR(std::abs(h.w()), 0.0, 1e-12);
    EXPECT_NEAR(h.vec().dot(d), 0.0, 1e-12);
  }
}

TEST(Polyline, ChecksAndValidation) {
  std::string why;
  EXPECT_TRUE(IsValidPolyline(kZigZag, &why)) << why;
  const std::vector<Vec3f> one = {{0, 0, 0}};
  EXPECT_FALSE(IsValidPolyline(one, &why));
  EXPECT_NE(why.find("at least 2 points"), std::string::npos);
  EXPECT_FALSE(IsValidPolyline(one, nullptr));
  const std::vector<Vec3f> repeated = {{0, 0, 0}, {1, 0, 0}, {1, 0, 0}};
  EXPECT_FALSE(IsValidPolyline(repeated, &why));
  EXPECT_EQ(why, "segment 1 (points 1, 2) has zero length");
  std::vector<Eigen::Quaternionf> r(2);
  EXPECT_FALSE(PolylineRotations(kZigZag, repeated, r));
  EXPECT_FALSE(PolylineRotations(repeated, repeated, r));
  const auto b = BindPolyline(kZigZag, kZigZag);
  std::vector<Eigen::Quaternionf> r4(4);
  std::vector<Vec3f> out(5);
  EXPECT_FALSE((PolylineJob{&b, repeated, r4, out}.Validate()));
  EXPECT_FALSE((PolylineJob{&b, kZigZag, r, out}.Validate()));
  EXPECT_TRUE((PolylineJob{&b, kZigZag, r4, out}.Validate()));
}

TEST(Polyline, HandCheckedLBend) {
  // Rest: an L turning left at J = (1, 0, 0). Deformed: straightened along +x.
  const std::vector<Vec3f> rest = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}};
  const std::vector<Vec3f> deformed = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  const Vec3f in[] = {{0.5f, 0.2f, 0}, {1.2f, 0.5f, 0.1f}, {1.3f, -0.3f, 0}, {1, -0.5f, 0}, {1.5f, 0, 0}};
  PolylineBinding b;
  const auto out = Deform(in, rest, deformed, &b);
  // Segment 0, t = 0.5, unrotated.
  EXPECT_LT((out[0] - in[0]).norm(), 1e-6f);
  // Segment 1, t = 0.5, o = (0.2, 0, 0.1); R1 turns +y to +x (−90° about z): o → (0, −0.2, 0.1).
  EXPECT_LT((out[1] - Vec3f(1.5f, -0.2f, 0.1f)).norm(), 1e-6f) << out[1].transpose();
  // The outer wedge: e = (0.3, −0.3, 0), θa = θb = π/4, w = 1/2: slerp(I, R1, 1/2) turns e by −45°.
  EXPECT_NEAR(b.wedge[2], 0.5f, 1e-6f);
  EXPECT_LT((out[2] - Vec3f(1, -0.3f * std::sqrt(2.0f), 0)).norm(), 1e-6f) << out[2].transpose();
  // On the wedge's border with segment 0 (e ⊥ â): the segment rule, w = 0.
  EXPECT_EQ(b.wedge[3], 0.0f);
  EXPECT_LT((out[3] - Vec3f(1, -0.5f, 0)).norm(), 1e-6f);
  // On the border with segment 1 (e ⊥ b̂): w = 1, e = (0.5, 0, 0) turned by R1 → (0, −0.5, 0).
  EXPECT_EQ(b.wedge[4], 1.0f);
  EXPECT_LT((out[4] - Vec3f(1, -0.5f, 0)).norm(), 1e-6f) << out[4].transpose();
}

TEST(Polyline, UndeformedPolylineIsTheIdentity) {
  const auto in = RandomPoints(3000, -1, 4, false, 1);
  const auto out = Deform(in, kZigZag, kZigZag);
  for (std::size_t i = 0; i < in.size(); ++i) EXPECT_LT((out[i] - in[i]).norm(), 2e-6f) << i;
}

TEST(Polyline, TranslationTranslatesEveryVertex) {
  const Vec3f T(0.3f, -2, 5);
  std::vector<Vec3f> moved = kZigZag;
  for (auto& p : moved) p += T;
  const auto in = RandomPoints(3000, -1, 4, false, 2);
  const auto out = Deform(in, kZigZag, moved);
  for (std::size_t i = 0; i < in.size(); ++i) EXPECT_LT((out[i] - (in[i] + T)).norm(), 1e-5f) << i;
}

TEST(Polyline, InPlaneRotationMovesEveryVertexByTheSameMotion) {
  const auto in = RandomPoints(3000, -1, 4, true, 3);
  PolylineBinding b;
  for (float angle : {0.7f, -2.5f, 3.0f}) {
    const Eigen::Matrix3f R = Eigen::AngleAxisf(angle, Vec3f::UnitZ()).toRotationMatrix();
    const Vec3f T(1, 2, 0);
    std::vector<Vec3f> moved;
    for (const auto& p : kZigZag) moved.push_back(R * p + T);
    const auto out = Deform(in, kZigZag, moved, &b);
    for (std::size_t i = 0; i < in.size(); ++i) EXPECT_LT((out[i] - (R * in[i] + T)).norm(), 1e-5f) << i << " " << angle;
  }
  EXPECT_GT(b.wedge_count(), 100u);  // the outer wedges were exercised
}

TEST(Polyline, ContinuousAcrossTheOuterWedgeBorders) {
  // A 3D deformation of the zig-zag; points straddling the borders e·â = 0 and e·b̂ = 0 of each
  // outer wedge move by nearly the same amount on both sides.
  std::vector<Vec3f> moved = {{0, 0, 0}, {1, 0.2f, 0.3f}, {1.2f, 1.1f, 0.9f}, {2.4f, 1.5f, 0.2f}, {2.6f, 0.1f, -0.8f}};
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0.05f, 0.6f), z(-0.3f, 0.3f);
  const float eps = 1e-4f;
  for (std::size_t j = 1; j + 1 < kZigZag.size(); ++j) {
    const Vec3f J = kZigZag[j];
    const Vec3f a = (kZigZag[j] - kZigZag[j - 1]).normalized(), bdir = (kZigZag[j + 1] - kZigZag[j]).normalized();
    for (const Vec3f& axis : {a, bdir}) {
      Vec3f n = Vec3f::UnitZ().cross(axis);  // in-plane, perpendicular to the segment
      if (n.dot(bdir - a) > 0) n = -n;  // the outer side: away from b̂ − â, the inside of the bend
      for (int k = 0; k < 10; ++k) {
        const Vec3f p = J + u(rng) * n + Vec3f(0, 0, z(rng));
        const Vec3f in[] = {p + eps * axis, p - eps * axis};
        PolylineBinding b;
        const auto out = Deform(in, kZigZag, moved, &b);
        EXPECT_EQ(b.wedge_count(), 1u);  // one side in the wedge, the other in a segment's region
        EXPECT_LT((out[0] - out[1]).norm(), 1e-2f) << "joint " << j << ": " << out[0].transpose() << " vs " << out[1].transpose();
      }
    }
  }
}

TEST(Polyline, AnySplitGivesTheSameBits) {
  std::vector<Vec3f> moved = {{0, 0, 0}, {1, 0.2f, 0.3f}, {1.2f, 1.1f, 0.9f}, {2.4f, 1.5f, 0.2f}, {2.6f, 0.1f, -0.8f}};
  const auto in = RandomPoints(10007, -1, 4, false, 5);
  const PolylineBinding b = BindPolyline(in, kZigZag);
  std::vector<Eigen::Quaternionf> rotations(4);
  ASSERT_TRUE(PolylineRotations(kZigZag, moved, rotations));
  std::vector<Vec3f> a(in.size()), c(in.size());
  ASSERT_TRUE((PolylineJob{&b, moved, rotations, a}.Run()));
  ThreadPool pool(4);
  ASSERT_TRUE(RunParallel(PolylineJob{&b, moved, rotations, c}, pool, 333));
  EXPECT_EQ(0, std::memcmp(a.data(), c.data(), a.size() * sizeof(Vec3f)));
}

}  // namespace
}  // namespace exo::core

namespace exo::core {
namespace {

void ExpectSameBinding(const PolylineBinding& a, const PolylineBinding& b, const char* what) {
  EXPECT_EQ(a.point_count, b.point_count) << what;
  EXPECT_EQ(a.segments, b.segments) << what;
  ASSERT_EQ(a.t.size(), b.t.size()) << what;
  EXPECT_EQ(std::memcmp(a.t.data(), b.t.data(), a.t.size() * sizeof(float)), 0) << what;
  EXPECT_EQ(std::memcmp(a.wedge.data(), b.wedge.data(), a.wedge.size() * sizeof(float)), 0) << what;
  EXPECT_EQ(std::memcmp(a.offsets.data(), b.offsets.data(), a.offsets.size() * sizeof(Vec3f)), 0) << what;
}

TEST(PolylineBind, HierarchyGivesTheScansBitsOnLongPolylines) {
  // A tentacle: a 1,200-segment helix tightening along z, points around it and far away.
  std::vector<Vec3f> helix;
  for (int k = 0; k <= 1200; ++k) {
    const float u = static_cast<float>(k) / 1200.0f, a = 40.0f * u;
    helix.emplace_back((0.3f - 0.2f * u) * std::cos(a), (0.3f - 0.2f * u) * std::sin(a), 2.0f * u);
  }
  std::mt19937 rng(8);
  std::uniform_real_distribution<float> u(-0.6f, 0.6f), z(-0.3f, 2.3f);
  std::vector<Vec3f> pts;
  for (int i = 0; i < 6000; ++i) pts.emplace_back(u(rng), u(rng), z(rng));
  for (int i = 0; i < 200; ++i) pts.push_back(helix[static_cast<std::size_t>(i * 6)]);  // on joints
  pts.emplace_back(0.0f, 0.0f, 1.0f);  // on the axis
  pts.emplace_back(50.0f, -20.0f, 7.0f);
  const PolylineBinding fast = BindPolyline(pts, helix), scan = BindPolylineReference(pts, helix);
  ExpectSameBinding(fast, scan, "helix");
  EXPECT_GT(fast.wedge_count(), 0u);
  // Exact ties: a zig-zag on integer coordinates, points at integer and half-integer places
  // equidistant from several segments; the first of them wins either way.
  std::vector<Vec3f> zig;
  for (int k = 0; k <= 64; ++k) zig.emplace_back(static_cast<float>(k), static_cast<float>(k % 2), 0.0f);
  std::vector<Vec3f> ties;
  for (int i = 0; i <= 128; ++i)
    for (int j = -2; j <= 3; ++j) ties.emplace_back(0.5f * static_cast<float>(i), 0.5f * static_cast<float>(j), 0.0f);
  const PolylineBinding zf = BindPolyline(ties, zig), zs = BindPolylineReference(ties, zig);
  ExpectSameBinding(zf, zs, "zig-zag");
  // And through the hierarchy on a short polyline too (BindPolyline scans below 16 segments).
  const std::vector<Vec3f> shortline(zig.begin(), zig.begin() + 6);
  ExpectSameBinding(BindPolylineWith(ties, shortline, true), BindPolylineReference(ties, shortline), "short");
}

}  // namespace
}  // namespace exo::core
