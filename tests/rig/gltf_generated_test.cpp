// glTF import, sampling, skinning, morphs and malformed files on the repository's own characters
// (assets/gltf/, made by exo-gen-assets; docs/testing.md lists what each holds). These run on any
// checkout; gltf_test.cpp and sampling_test.cpp run the same categories on the Khronos samples.
// The expected values come from the recipe's geometry (joint positions, blend zones, key values),
// never from the loader or the skinning code.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <functional>
#include <map>
#include <numbers>
#include <set>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/scene.h"
#include "test_util.h"

namespace exo::rig {
namespace {

namespace fs = std::filesystem;
using ::exo::test::GltfAsset;
constexpr double kPi = std::numbers::pi;

// The arm's recipe: radius 0.1 along +x over [0, 1.25], joints at x = 0, 0.5, 1.0, blends over ±r.
constexpr double kR = 0.1, kElbow = 0.5, kWrist = 1.0, kLength = 1.25;

double Smoothstep(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

Eigen::Vector3d Row(const core::Points3f& m, int v) { return m.row(v).transpose().cast<double>(); }

Eigen::Matrix3d Rot(const Eigen::Vector3d& axis, double degrees) {
  return Eigen::AngleAxisd(degrees * kPi / 180, axis.normalized()).toRotationMatrix();
}

/// Every undirected edge of `tris` is shared by exactly two triangles that use it in opposite
/// directions (a closed, consistently oriented surface).
::testing::AssertionResult ClosedAndOriented(const std::vector<std::uint32_t>& tris) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
  for (std::size_t f = 0; f + 2 < tris.size(); f += 3)
    for (int k = 0; k < 3; ++k) ++directed[{tris[f + static_cast<std::size_t>(k)], tris[f + static_cast<std::size_t>((k + 1) % 3)]}];
  for (const auto& [e, n] : directed) {
    if (n != 1) return ::testing::AssertionFailure() << "edge " << e.first << "→" << e.second << " used " << n << " times";
    if (!directed.count({e.second, e.first})) return ::testing::AssertionFailure() << "edge " << e.first << "-" << e.second << " is open";
  }
  return ::testing::AssertionSuccess();
}

TEST(GeneratedGltf, TheArmLoadsAsTheRecipeDescribesIt) {
  const LoadedCharacter c = LoadGltf(GltfAsset("arm.glb"));
  const Scene& s = c.scene;
  EXPECT_TRUE(c.warnings.empty()) << c.warnings.front();
  ASSERT_EQ(s.meshes.size(), 1u);
  ASSERT_EQ(s.meshes[0].primitives.size(), 1u);
  const Primitive& p = s.meshes[0].primitives[0];
  EXPECT_EQ(p.vertex_count(), 41 * 16 + 2);
  EXPECT_EQ(p.triangle_count(), 40 * 16 * 2 + 2 * 16);
  EXPECT_TRUE(ClosedAndOriented(p.triangles));
  EXPECT_EQ(p.influences, 4);
  ASSERT_EQ(p.normals.rows(), p.vertex_count());
  ASSERT_EQ(p.tangents.rows(), p.vertex_count());
  ASSERT_EQ(p.texcoords.rows(), p.vertex_count());
  EXPECT_EQ(p.material, 0);
  ASSERT_EQ(c.materials.size(), 1u);
  EXPECT_EQ(c.materials[0].name, "skin");
  ASSERT_EQ(s.skins.size(), 1u);
  ASSERT_EQ(s.skins[0].joints.size(), 3u);
  const char* names[] = {"shoulder", "elbow", "wrist"};
  for (int k = 0; k < 3; ++k) EXPECT_EQ(s.skeleton.names[static_cast<std::size_t>(s.skins[0].joints[static_cast<std::size_t>(k)])], names[k]);
  EXPECT_EQ(s.joint_of_node.size(), 4u);
  ASSERT_EQ(s.instances.size(), 1u);
  EXPECT_EQ(s.instances[0].skin, 0);
  ASSERT_EQ(s.animations.size(), 3u);
  EXPECT_EQ(s.animations[0].name, "bend");
  EXPECT_FLOAT_EQ(s.animations[0].duration, 2.0f);
  EXPECT_EQ(s.animations[1].name, "step");
  EXPECT_FLOAT_EQ(s.animations[1].duration, 1.0f);
  EXPECT_EQ(s.animations[2].name, "cubic");
  EXPECT_EQ(s.animations[2].samplers[0].interpolation, Interpolation::kCubicSpline);
  std::string why;
  EXPECT_TRUE(s.skeleton.IsValid(&why)) << why;
  // Geometry and weights, vertex by vertex: on the tube (radius 0.1 about the x axis, unit radial
  // normals, tangents ⊥ normals with w = 1) or a cap centre; weights from the smoothstep blends.
  int blended = 0;
  for (int v = 0; v < p.vertex_count(); ++v) {
    const Eigen::Vector3d x = Row(p.positions, v), n = Row(p.normals, v);
    ASSERT_GE(x.x(), -1e-7);
    ASSERT_LE(x.x(), kLength + 1e-6);
    const double radial = std::hypot(x.y(), x.z());
    if (radial < 1e-6) {
      ASSERT_TRUE(std::abs(x.x()) < 1e-7 || std::abs(x.x() - kLength) < 1e-6) << v;
      EXPECT_NEAR(std::abs(n.x()), 1.0, 1e-6) << v;
    } else {
      EXPECT_NEAR(radial, kR, 1e-6) << v;
      EXPECT_LT((n - Eigen::Vector3d(0, x.y(), x.z()) / radial).norm(), 1e-6) << v;
    }
    const Eigen::Vector4d t = p.tangents.row(v).transpose().cast<double>();
    EXPECT_NEAR(t.head<3>().norm(), 1.0, 1e-6);
    EXPECT_NEAR(t.head<3>().dot(n), 0.0, 1e-6);
    EXPECT_EQ(t.w(), 1.0);
    std::array<double, 3> expected = {1, 0, 0};
    if (x.x() > kElbow - kR && x.x() < kElbow + kR) {
      const double b = Smoothstep((x.x() - (kElbow - kR)) / (2 * kR));
      expected = {1 - b, b, 0};
    } else if (x.x() >= kElbow + kR && x.x() <= kWrist - kR) {
      expected = {0, 1, 0};
    } else if (x.x() > kWrist - kR && x.x() < kWrist + kR) {
      const double b = Smoothstep((x.x() - (kWrist - kR)) / (2 * kR));
      expected = {0, 1 - b, b};
    } else if (x.x() >= kWrist + kR) {
      expected = {0, 0, 1};
    }
    std::array<double, 3> got = {0, 0, 0};
    for (int i = 0; i < p.influences; ++i) {
      const std::size_t k = static_cast<std::size_t>(v * p.influences + i);
      if (p.weights[k] != 0.0f) got[p.joints[k]] += p.weights[k];
    }
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(got[static_cast<std::size_t>(j)], expected[static_cast<std::size_t>(j)], 1e-6) << "vertex " << v << " joint " << j;
    if (expected[0] * expected[1] > 0 || expected[1] * expected[2] > 0) ++blended;
  }
  EXPECT_EQ(blended, 2 * 7 * 16);  // seven rings inside each ±r blend (0.03125 apart)
}

TEST(GeneratedGltf, TheMorphBlobAndTheTwoSkinsLoad) {
  const LoadedCharacter blob = LoadGltf(GltfAsset("morph_blob.gltf"));
  EXPECT_TRUE(blob.warnings.empty());
  ASSERT_EQ(blob.scene.meshes.size(), 1u);
  const Primitive& b = blob.scene.meshes[0].primitives.at(0);
  EXPECT_EQ(b.vertex_count(), 7 * 16 + 2);
  EXPECT_EQ(b.triangle_count(), 16 * (2 * 6 + 2));
  EXPECT_TRUE(ClosedAndOriented(b.triangles));
  EXPECT_EQ(b.influences, 0);
  EXPECT_EQ(b.target_count, 2);
  EXPECT_EQ(b.morph_positions.rows(), 2 * b.vertex_count());
  EXPECT_EQ(b.morph_normals.rows(), 2 * b.vertex_count());
  EXPECT_EQ(blob.scene.meshes[0].default_weights, (std::vector<float>{0.25f, 0.0f}));
  EXPECT_EQ(blob.scene.rest_weights, (std::vector<float>{0.25f, 0.0f}));
  ASSERT_EQ(blob.scene.animations.size(), 1u);
  EXPECT_EQ(blob.scene.animations[0].channels.at(0).path, ChannelPath::kWeights);

  const LoadedCharacter two = LoadGltf(GltfAsset("two_skins.glb"));
  const Scene& s = two.scene;
  EXPECT_TRUE(two.warnings.empty());
  ASSERT_EQ(s.meshes.size(), 2u);
  ASSERT_EQ(s.meshes[0].primitives.size(), 2u);
  ASSERT_EQ(s.meshes[1].primitives.size(), 1u);
  EXPECT_EQ(s.meshes[0].primitives[0].material, 0);
  EXPECT_EQ(s.meshes[0].primitives[1].material, 1);
  EXPECT_EQ(s.meshes[1].primitives[0].material, 2);
  ASSERT_EQ(two.materials.size(), 3u);
  EXPECT_EQ(two.materials[0].name, "red");
  EXPECT_TRUE(two.materials[1].double_sided);
  EXPECT_FALSE(two.materials[0].double_sided);
  EXPECT_EQ(two.materials[2].name, "green");
  // Left: 17 rings of 12 split at the ninth ring (in both halves), a cap centre each.
  EXPECT_EQ(s.meshes[0].primitives[0].vertex_count(), 9 * 12 + 1);
  EXPECT_EQ(s.meshes[0].primitives[1].vertex_count(), 9 * 12 + 1);
  const Primitive& right = s.meshes[1].primitives[0];
  EXPECT_EQ(right.vertex_count(), 19 * 12 + 2);
  EXPECT_TRUE(ClosedAndOriented(right.triangles));
  // COLOR_0 on the right leg only: normalised bytes, red falling and green rising with height.
  EXPECT_EQ(s.meshes[0].primitives[0].colors.rows(), 0);
  ASSERT_EQ(right.colors.rows(), right.vertex_count());
  for (int v = 0; v < right.vertex_count(); ++v) {
    const float h = right.positions(v, 1) / 1.2f;
    EXPECT_NEAR(right.colors(v, 1), h, 0.5f / 255 + 1e-6f) << v;
    EXPECT_NEAR(right.colors(v, 0) + right.colors(v, 1), 1.0f, 1e-6f) << v;
    EXPECT_FLOAT_EQ(right.colors(v, 3), 1.0f);
  }
  ASSERT_EQ(s.skins.size(), 2u);
  EXPECT_EQ(s.skins[0].joints.size(), 2u);
  EXPECT_EQ(s.skins[1].joints.size(), 3u);
  std::set<std::int32_t> shared;
  for (const auto j : s.skins[0].joints) shared.insert(j);
  for (const auto j : s.skins[1].joints) EXPECT_EQ(shared.count(j), 0u) << "the skins share no joint";
  ASSERT_EQ(s.instances.size(), 2u);
  EXPECT_EQ(s.instances[0].skin, 0);
  EXPECT_EQ(s.instances[1].skin, 1);
  EXPECT_EQ(s.joint_of_node.size(), 8u);
}

// Sampling: LINEAR rotations (slerp about one axis is linear in the angle), STEP and CUBICSPLINE
// translations, clamping outside the keys.
class GeneratedArm : public ::testing::Test {
 protected:
  void SetUp() override {
    scene = LoadGltf(GltfAsset("arm.glb")).scene;
    pose.Resize(scene);
  }
  const Transform& Local(const char* animation, float t, const char* joint) {
    const std::int32_t a = scene.FindAnimation(animation);
    EXPECT_GE(a, 0) << animation;
    EvaluatePose(scene, &scene.animations[static_cast<std::size_t>(a)], t, pose);
    return pose.locals[static_cast<std::size_t>(scene.skeleton.Find(joint))];
  }
  /// The signed angle in degrees of a rotation about `axis`, and how far it is from one.
  static double Angle(const Eigen::Quaternionf& q, const Eigen::Vector3f& axis, double* off_axis = nullptr) {
    const Eigen::Vector3f v = q.vec();
    if (off_axis) *off_axis = (v - v.dot(axis) * axis).norm();
    return 2 * std::atan2(static_cast<double>(v.dot(axis)), static_cast<double>(q.w())) * 180 / kPi;
  }
  Scene scene;
  ScenePose pose;
};

TEST_F(GeneratedArm, LinearRotationsStepAndCubicTranslations) {
  double off = 0;
  const struct {
    float t;
    double elbow, wrist;
  } bend[] = {{0.0f, 0, 0}, {0.25f, 22.5, 30}, {0.5f, 45, 60}, {0.8f, 72, 96}, {1.0f, 90, 120}, {1.75f, 22.5, 30}, {2.0f, 0, 0}, {5.0f, 0, 0}, {-1.0f, 0, 0}};
  for (const auto& k : bend) {
    SCOPED_TRACE(k.t);
    EXPECT_NEAR(Angle(Local("bend", k.t, "elbow").rotation, Eigen::Vector3f::UnitZ(), &off), k.elbow, 1e-3);
    EXPECT_LT(off, 1e-6);
    EXPECT_NEAR(Angle(Local("bend", k.t, "wrist").rotation, Eigen::Vector3f::UnitX(), &off), k.wrist, 1e-3);
    EXPECT_LT(off, 1e-6);
    // Unanimated paths keep the rest values: the elbow stays 0.5 along the upper arm.
    EXPECT_LT((Local("bend", k.t, "elbow").translation - Eigen::Vector3f(0.5f, 0, 0)).norm(), 1e-7);
    EXPECT_NEAR(Local("bend", k.t, "elbow").rotation.norm(), 1.0f, 1e-6f);
  }
  const struct {
    float t;
    float y;
  } step[] = {{0.0f, 0.0f}, {0.49f, 0.0f}, {0.5f, 0.25f}, {0.99f, 0.25f}, {1.0f, 0.5f}, {3.0f, 0.5f}, {-2.0f, 0.0f}};
  for (const auto& k : step) {
    const Eigen::Vector3f x = Local("step", k.t, "shoulder").translation;
    EXPECT_EQ(x, Eigen::Vector3f(0, k.y, 0)) << k.t;
  }
  // CUBICSPLINE over one second: p(s) = h00 v0 + h10 b0 + h01 v1 + h11 a1 with v0 = 0,
  // b0 = (0.6, 0, 0), a1 = (0, 0.3, 0), v1 = (0, 0.5, 0).
  for (const float t : {0.0f, 0.125f, 0.25f, 0.5f, 0.7f, 1.0f}) {
    const double s = t, h10 = s * s * s - 2 * s * s + s, h01 = -2 * s * s * s + 3 * s * s, h11 = s * s * s - s * s;
    const Eigen::Vector3d expected = h10 * Eigen::Vector3d(0.6, 0, 0) + h01 * Eigen::Vector3d(0, 0.5, 0) + h11 * Eigen::Vector3d(0, 0.3, 0);
    EXPECT_LT((Local("cubic", t, "shoulder").translation.cast<double>() - expected).norm(), 1e-6) << t;
  }
  EXPECT_LT((Local("cubic", 4.0f, "shoulder").translation - Eigen::Vector3f(0, 0.5f, 0)).norm(), 1e-7);
}

// LBS and DQS on the arm at "bend" t = 1 (elbow 90° about +z, wrist twisted 120° about the
// forearm): rigid where one joint holds a vertex, the same under both methods there, LBS's candy
// wrapper in the twisted wrist blend and DQS keeping the radius; normals through the same job.
TEST_F(GeneratedArm, SkinningInvariantsOfLbsAndDqs) {
  core::SerialRunner serial;
  const Primitive& p = scene.meshes[0].primitives[0];
  // At rest both methods give the bind mesh (positions and normals).
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    EvaluatePose(scene, nullptr, 0.0f, pose);
    core::Points3f out, nrm;
    DeformPrimitive(scene, pose, 0, 0, m, out, &nrm, serial);
    EXPECT_LT((out - p.positions).cwiseAbs().maxCoeff(), 1e-6) << ToString(m);
    EXPECT_LT((nrm - p.normals).cwiseAbs().maxCoeff(), 1e-6) << ToString(m);
  }
  EvaluatePose(scene, &scene.animations[static_cast<std::size_t>(scene.FindAnimation("bend"))], 1.0f, pose);
  core::Points3f lbs, dqs, lbs_n, dqs_n;
  lbs_n.setConstant(p.vertex_count(), 3, NAN);
  dqs_n.setConstant(p.vertex_count(), 3, NAN);
  DeformPrimitive(scene, pose, 0, 0, SkinningMethod::kLinear, lbs, &lbs_n, serial);
  DeformPrimitive(scene, pose, 0, 0, SkinningMethod::kDualQuaternion, dqs, &dqs_n, serial);
  ASSERT_TRUE(lbs_n.allFinite());
  ASSERT_TRUE(dqs_n.allFinite());
  // The recipe's transforms: the forearm turned 90° about +z at the elbow, the hand turned too and
  // twisted 120° about its own axis (the forearm's, +x before the bend).
  const Eigen::Vector3d elbow(kElbow, 0, 0);
  const Eigen::Matrix3d bend = Rot(Eigen::Vector3d::UnitZ(), 90), twist = Rot(Eigen::Vector3d::UnitX(), 120);
  const Eigen::Vector3d wrist = elbow + bend * Eigen::Vector3d(kWrist - kElbow, 0, 0);
  auto forearm = [&](const Eigen::Vector3d& x) -> Eigen::Vector3d { return elbow + bend * (x - elbow); };
  auto hand = [&](const Eigen::Vector3d& x) -> Eigen::Vector3d { return wrist + bend * twist * (x - Eigen::Vector3d(kWrist, 0, 0)); };
  int upper = 0, fore = 0, palm = 0;
  double lbs_min_radius = 1, dqs_radius_error = 0;
  const Eigen::Vector3d axis = bend * Eigen::Vector3d::UnitX();  // the posed forearm's direction
  for (int v = 0; v < p.vertex_count(); ++v) {
    const Eigen::Vector3d x = Row(p.positions, v), n = Row(p.normals, v);
    Eigen::Vector3d expected, expected_n;
    if (x.x() <= kElbow - kR) {
      expected = x, expected_n = n, ++upper;
    } else if (x.x() >= kElbow + kR && x.x() <= kWrist - kR) {
      expected = forearm(x), expected_n = bend * n, ++fore;
    } else if (x.x() >= kWrist + kR) {
      expected = hand(x), expected_n = bend * twist * n, ++palm;
    } else {
      if (x.x() > kWrist - kR && std::hypot(x.y(), x.z()) > 0.5 * kR) {
        // In the wrist blend: distance from the posed forearm axis through the wrist.
        auto radius = [&](const Eigen::Vector3d& y) { return ((y - wrist) - (y - wrist).dot(axis) * axis).norm(); };
        lbs_min_radius = std::min(lbs_min_radius, radius(Row(lbs, v)));
        dqs_radius_error = std::max(dqs_radius_error, std::abs(radius(Row(dqs, v)) - kR));
      }
      continue;
    }
    for (const auto* m : {&lbs, &dqs}) ASSERT_LT((Row(*m, v) - expected).norm(), 2e-6) << (m == &lbs ? "LBS" : "DQS") << " vertex " << v;
    ASSERT_LT((Row(lbs_n, v) - expected_n).norm(), 2e-6) << "LBS normal " << v;
    ASSERT_LT((Row(dqs_n, v) - expected_n).norm(), 2e-6) << "DQS normal " << v;
  }
  EXPECT_EQ(upper, 13 * 16 + 1);  // rings at x ≤ 0.4 and the shoulder cap
  EXPECT_EQ(fore, 9 * 16);        // x in [0.6, 0.9]: rings 20..28 (0.03125 apart)
  EXPECT_EQ(palm, 5 * 16 + 1);    // x ≥ 1.1 and the hand cap
  // The 120° twist at the wrist ring (weights ½, ½) collapses LBS to r·cos 60° = r/2; DQS twists
  // rigidly by 60° and keeps every vertex at radius r from the axis.
  EXPECT_NEAR(lbs_min_radius, 0.5 * kR, 1e-5);
  EXPECT_LT(dqs_radius_error, 1e-5);
  // Normals stay unit everywhere.
  for (int v = 0; v < p.vertex_count(); ++v) {
    ASSERT_NEAR(Row(lbs_n, v).norm(), 1.0, 1e-5) << v;
    ASSERT_NEAR(Row(dqs_n, v).norm(), 1.0, 1e-5) << v;
  }
}

// Two skins in one scene: each instance follows its own chain; the hips move both.
TEST(GeneratedGltf, EachOfTwoSkinsFollowsItsOwnJoints) {
  const Scene s = LoadGltf(GltfAsset("two_skins.glb")).scene;
  ScenePose pose;
  pose.Resize(s);
  core::SerialRunner serial;
  EvaluatePose(s, nullptr, 0.0f, pose);
  for (std::int32_t i = 0; i < 2; ++i)
    for (std::int32_t k = 0; k < static_cast<std::int32_t>(s.meshes[static_cast<std::size_t>(s.instances[static_cast<std::size_t>(i)].mesh)].primitives.size()); ++k) {
      core::Points3f out;
      DeformPrimitive(s, pose, i, k, SkinningMethod::kLinear, out, nullptr, serial);
      EXPECT_LT((out - s.meshes[static_cast<std::size_t>(s.instances[static_cast<std::size_t>(i)].mesh)].primitives[static_cast<std::size_t>(k)].positions)
                    .cwiseAbs()
                    .maxCoeff(),
                1e-6);
    }
  // "walk" at t = 1: hips moved by (0, 0, 0.25); left knee +40° about x at (−0.2, 0.5, 0); right
  // knee −40° at (0.2, 0.4, 0), right ankle a further 30° about z at 0.4 above the knee.
  EvaluatePose(s, &s.animations[0], 1.0f, pose);
  const Eigen::Vector3d hips(0, 0, 0.25);
  const double r = 0.08;
  struct Check {
    std::int32_t instance, primitive;
    std::function<bool(double)> in_zone;  // by bind height
    std::function<Eigen::Vector3d(const Eigen::Vector3d&)> map;
  };
  const Eigen::Vector3d lk(-0.2, 0.5, 0), rk(0.2, 0.4, 0), ra(0.2, 0.8, 0);
  const Eigen::Matrix3d l40 = Rot(Eigen::Vector3d::UnitX(), 40), r40 = Rot(Eigen::Vector3d::UnitX(), -40), z30 = Rot(Eigen::Vector3d::UnitZ(), 30);
  const Check checks[] = {
      {0, 0, [&](double y) { return y <= 0.5 - r; }, [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(x + hips); }},
      {0, 1, [&](double y) { return y >= 0.5 + r; }, [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(hips + lk + l40 * (x - lk)); }},
      {1, 0, [&](double y) { return y <= 0.4 - r; }, [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(x + hips); }},
      {1, 0, [&](double y) { return y >= 0.4 + r && y <= 0.8 - r; }, [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(hips + rk + r40 * (x - rk)); }},
      {1, 0, [&](double y) { return y >= 0.8 + r; },
       [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(hips + rk + r40 * (ra - rk) + r40 * z30 * (x - ra)); }},
  };
  for (const Check& c : checks) {
    core::Points3f out;
    DeformPrimitive(s, pose, c.instance, c.primitive, SkinningMethod::kDualQuaternion, out, nullptr, serial);
    const Primitive& p = s.meshes[static_cast<std::size_t>(s.instances[static_cast<std::size_t>(c.instance)].mesh)].primitives[static_cast<std::size_t>(c.primitive)];
    int seen = 0;
    for (int v = 0; v < p.vertex_count(); ++v) {
      const Eigen::Vector3d x = Row(p.positions, v);
      if (!c.in_zone(x.y())) continue;
      ++seen;
      ASSERT_LT((Row(out, v) - c.map(x)).norm(), 2e-6) << "instance " << c.instance << " primitive " << c.primitive << " vertex " << v;
    }
    EXPECT_GE(seen, 12) << c.instance << " " << c.primitive;
  }
}

// Morphs: at each key the weights are the key's, and the blob is world_from_node (rest + Σ w Δ),
// which here means a sphere of radius 0.5 + 0.15·w₀ ("inflate") and a 1.5× stretch in y
// ("stretch") whose normals are the stretched surface's gradients.
TEST(GeneratedGltf, MorphWeightsAnimateThePositionsAndTheNormals) {
  const Scene s = LoadGltf(GltfAsset("morph_blob.gltf")).scene;
  ASSERT_EQ(s.instances.size(), 1u);
  ASSERT_EQ(s.instances[0].weight_count, 2);
  const Primitive& p = s.meshes[0].primitives[0];
  ScenePose pose;
  pose.Resize(s);
  core::SerialRunner serial;
  // The node: at (0, 1, 0), turned 30° about +y.
  const Eigen::Matrix3d turn = Rot(Eigen::Vector3d::UnitY(), 30);
  const Eigen::Vector3d at(0, 1, 0);
  const struct {
    float t;
    double inflate, stretch;
  } keys[] = {{-1.0f, 0, 0}, {0.0f, 0, 0}, {0.25f, 0.5, 0}, {0.5f, 1, 0}, {1.0f, 0, 0}, {1.25f, 0, 0.5}, {1.5f, 0, 1}, {2.0f, 0, 0}};
  // No animation: the mesh's default weights (0.25, 0).
  EvaluatePose(s, nullptr, 0.0f, pose);
  EXPECT_EQ(pose.weights, (std::vector<float>{0.25f, 0.0f}));
  core::Points3f rest;
  DeformPrimitive(s, pose, 0, 0, SkinningMethod::kLinear, rest, nullptr, serial);
  for (int v = 0; v < p.vertex_count(); ++v) ASSERT_NEAR((Row(rest, v) - at).norm(), 0.5 + 0.15 * 0.25, 1e-6) << v;
  for (const auto& k : keys) {
    SCOPED_TRACE(k.t);
    EvaluatePose(s, &s.animations[0], k.t, pose);
    EXPECT_NEAR(pose.weights[0], k.inflate, 1e-6);
    EXPECT_NEAR(pose.weights[1], k.stretch, 1e-6);
    core::Points3f posed, normals;
    normals.setConstant(p.vertex_count(), 3, NAN);
    DeformPrimitive(s, pose, 0, 0, SkinningMethod::kLinear, posed, &normals, serial);
    for (int v = 0; v < p.vertex_count(); ++v) {
      const Eigen::Vector3d u = Row(p.normals, v);  // the unit sphere's point
      const double radius = 0.5 + 0.15 * k.inflate;
      const Eigen::Vector3d local(radius * u.x(), radius * u.y() + 0.5 * k.stretch * 0.5 * u.y(), radius * u.z());
      ASSERT_LT((Row(posed, v) - (at + turn * local)).norm(), 2e-6) << v;
      if (k.stretch == 0.0 || k.stretch == 1.0) {
        // Only whole targets: the normal is the surface's own (the sphere's, or the ellipsoid
        // x² + (y/1.5)² + z² = r²'s gradient (x, y/1.5², z)).
        const Eigen::Vector3d g = k.stretch == 1.0 ? Eigen::Vector3d(local.x(), local.y() / 2.25, local.z()).normalized() : u;
        ASSERT_LT((Row(normals, v) - turn * g).norm(), 2e-6) << v;
      } else {
        ASSERT_NEAR(Row(normals, v).norm(), 1.0, 1e-5) << v;
      }
    }
  }
}

// Malformed files derived from the arm (its GLB split into .gltf + .bin here): each error names
// the file and the glTF element.
class GeneratedMalformed : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = ::exo::test::TempDir("generated_malformed");
    const auto glb = ::exo::test::SplitGlb(::exo::test::ReadText(GltfAsset("arm.glb")));
    ASSERT_FALSE(glb.json.empty());
    doc = nlohmann::json::parse(glb.json);
    bin = glb.bin;
    doc["buffers"][0]["uri"] = "arm.bin";
    ::exo::test::WriteText(dir / "arm.bin", bin);
    ::exo::test::WriteText(dir / "arm.gltf", doc.dump());
  }
  std::string LoadError(const nlohmann::json& d, const char* name = "bad.gltf") {
    ::exo::test::WriteText(dir / name, d.dump());
    try {
      LoadGltf(dir / name);
    } catch (const core::InputError& e) {
      return e.what();
    }
    return "(no error)";
  }
  int AccessorOf(const char* attribute) const { return doc["meshes"][0]["primitives"][0]["attributes"][attribute].get<int>(); }
  fs::path dir;
  nlohmann::json doc;
  std::string bin;
};

TEST_F(GeneratedMalformed, TheSplitFileLoadsLikeTheGlb) {
  const Scene a = LoadGltf(dir / "arm.gltf").scene, b = LoadGltf(GltfAsset("arm.glb")).scene;
  EXPECT_EQ(a.meshes[0].primitives[0].positions, b.meshes[0].primitives[0].positions);
  EXPECT_EQ(a.meshes[0].primitives[0].weights, b.meshes[0].primitives[0].weights);
}

TEST_F(GeneratedMalformed, BadIndicesNameTheElement) {
  const int tangent = AccessorOf("TANGENT");
  const std::string vec4 = "skins[0].inverseBindMatrices: accessor " + std::to_string(tangent) + " is VEC4, expected MAT4";
  const struct {
    std::function<void(nlohmann::json&)> edit;
    std::string expected;
  } cases[] = {
      {[](auto& d) { d["skins"][0]["joints"][1] = 97; }, "bad.gltf: skins[0].joints[1]: node 97 does not exist"},
      {[](auto& d) { d["nodes"][2]["children"][0] = 2; }, "bad.gltf: nodes[2].children[0]: node 2 is its own child"},
      {[](auto& d) {
         d["nodes"].push_back({{"children", {5}}});
         d["nodes"].push_back({{"children", {4}}});
       },
       "cycle in the node hierarchy"},
      {[](auto& d) { d["nodes"][3]["children"] = {0}; }, "bad.gltf: scenes[0].nodes[0]: node 0 is not a root (it is a child of node 3)"},
      {[](auto& d) { d["nodes"][0]["mesh"] = 4; }, "bad.gltf: nodes[0].mesh: mesh 4 does not exist"},
      {[](auto& d) { d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 400; },
       "bad.gltf: meshes[0].primitives[0].attributes.POSITION: accessor 400 does not exist"},
      {[](auto& d) { d["accessors"][0]["count"] = 100000; }, "bad.gltf: accessors[0]: 100000 elements"},
      {[](auto& d) { d["bufferViews"][0]["byteLength"] = 10000000; }, "bad.gltf: bufferViews[0]: bytes"},
      {[](auto& d) { d["animations"][0]["channels"][0]["target"]["node"] = 12; },
       "bad.gltf: animations[0].channels[0].target.node: node 12 does not exist"},
      {[](auto& d) { d["animations"][1]["samplers"][0]["interpolation"] = "QUADRATIC"; }, "bad.gltf: animations[1].samplers[0].interpolation"},
      {[](auto& d) { d["skins"][0]["joints"] = {1}; }, "does not exist in skins[0] (1 joints"},
      {[](auto& d) { d["scenes"][0]["nodes"] = {0, 2}; }, "bad.gltf: scenes[0].nodes[1]: node 2 is not a root"},
      {[](auto& d) {
         d["extensionsUsed"] = {"EXT_mesh_gpu_instancing"};
         d["extensionsRequired"] = {"EXT_mesh_gpu_instancing"};
         d["accessors"][0]["count"] = 100000;  // the extension is named before any accessor is read
       },
       "bad.gltf: extensionsRequired[0]: EXT_mesh_gpu_instancing is not supported"},
      {[&](auto& d) { d["skins"][0]["inverseBindMatrices"] = tangent; }, vec4},
      {[](auto& d) { d["buffers"][0]["uri"] = "gone.bin"; }, "bad.gltf: buffers[0]: cannot open \"gone.bin\""},
  };
  for (const auto& c : cases) {
    nlohmann::json d = doc;
    c.edit(d);
    const std::string err = LoadError(d);
    EXPECT_NE(err.find(c.expected), std::string::npos) << c.expected << " | " << err;
  }
}

TEST_F(GeneratedMalformed, TruncatedBuffersAndBadJson) {
  ::exo::test::WriteText(dir / "arm.bin", bin.substr(0, 100));
  const std::string err = LoadError(doc);
  EXPECT_NE(err.find("bad.gltf: buffers[0]: \"arm.bin\" has 100 bytes, byteLength is " + std::to_string(bin.size()) + " (truncated)"),
            std::string::npos)
      << err;
  // A truncated GLB, at many lengths: an error naming the file, never a crash.
  const std::string glb = ::exo::test::ReadText(GltfAsset("arm.glb"));
  for (std::size_t len : {std::size_t(0), std::size_t(11), std::size_t(20), std::size_t(100), glb.size() / 2, glb.size() - 1}) {
    ::exo::test::WriteText(dir / "cut.glb", glb.substr(0, len));
    try {
      LoadGltf(dir / "cut.glb");
      ADD_FAILURE() << "no error at length " << len;
    } catch (const core::InputError& e) {
      EXPECT_NE(std::string(e.what()).find("cut.glb"), std::string::npos) << e.what();
    }
  }
  // The embedded-buffer .gltf cut at many points: bad JSON, or a data URI too short.
  const std::string text = ::exo::test::ReadText(GltfAsset("morph_blob.gltf"));
  for (std::size_t len = 1; len < text.size(); len += 211) {
    ::exo::test::WriteText(dir / "cut.gltf", text.substr(0, len));
    EXPECT_THROW(LoadGltf(dir / "cut.gltf"), core::InputError) << len;
  }
  EXPECT_THROW(LoadGltf(dir / "missing.gltf"), core::InputError);
}

// Eight influences (JOINTS_1/WEIGHTS_1 = a copy of the first set): every row sums to 2 and is
// normalised back, with one warning counting all vertices; the posed arm is the original's.
TEST_F(GeneratedMalformed, EightInfluencesNormalisedToTheFourInfluencePose) {
  nlohmann::json d = doc;
  auto& attrs = d["meshes"][0]["primitives"][0]["attributes"];
  attrs["JOINTS_1"] = attrs["JOINTS_0"];
  attrs["WEIGHTS_1"] = attrs["WEIGHTS_0"];
  ::exo::test::WriteText(dir / "eight.gltf", d.dump());
  const LoadedCharacter c8 = LoadGltf(dir / "eight.gltf");
  const Scene s4 = LoadGltf(GltfAsset("arm.glb")).scene;
  ASSERT_EQ(c8.scene.meshes[0].primitives[0].influences, 8);
  ASSERT_EQ(c8.warnings.size(), 1u);
  EXPECT_NE(c8.warnings[0].find("658 of 658 vertices have weights that do not sum to 1"), std::string::npos) << c8.warnings[0];
  ScenePose p8, p4;
  p8.Resize(c8.scene);
  p4.Resize(s4);
  core::SerialRunner serial;
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    EvaluatePose(c8.scene, &c8.scene.animations[0], 1.3f, p8);
    EvaluatePose(s4, &s4.animations[0], 1.3f, p4);
    core::Points3f a, b;
    DeformPrimitive(c8.scene, p8, 0, 0, m, a, nullptr, serial);
    DeformPrimitive(s4, p4, 0, 0, m, b, nullptr, serial);
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-5) << ToString(m);
    EXPECT_GT((b - s4.meshes[0].primitives[0].positions).cwiseAbs().maxCoeff(), 0.1) << "the pose moves the arm";
  }
}

}  // namespace
}  // namespace exo::rig
