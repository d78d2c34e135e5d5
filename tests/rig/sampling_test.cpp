// Animation sampling: validity, STEP / LINEAR / CUBICSPLINE at and between keys, clamping, the
// cursor, and InterpolationTest's curves against values computed by hand from its keys.
#include <gtest/gtest.h>

#include <cmath>

#include "exo/rig/animation.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/scene.h"
#include "test_util.h"

namespace exo::rig {
namespace {

AnimationSampler Scalar(Interpolation i, std::vector<float> t, std::vector<float> v) {
  AnimationSampler s;
  s.interpolation = i;
  s.times = std::move(t);
  s.values = std::move(v);
  s.components = 1;
  return s;
}

float At(const AnimationSampler& s, float t, std::int32_t* key = nullptr) {
  float out[1];
  SampleSampler(s, t, false, out, key);
  return out[0];
}

TEST(Sampler, Validity) {
  std::string why;
  EXPECT_FALSE(Scalar(Interpolation::kLinear, {}, {}).IsValid(&why));
  EXPECT_FALSE(Scalar(Interpolation::kLinear, {0, 0}, {1, 2}).IsValid(&why));
  EXPECT_FALSE(Scalar(Interpolation::kLinear, {0, 1}, {1}).IsValid(&why));
  EXPECT_FALSE(Scalar(Interpolation::kCubicSpline, {0, 1}, {1, 2}).IsValid(&why));
  EXPECT_TRUE(Scalar(Interpolation::kCubicSpline, {0, 1}, {0, 1, 0, 0, 2, 0}).IsValid(&why)) << why;
  SamplingJob job;
  const char* reason = nullptr;
  EXPECT_FALSE(job.Validate(&reason));
  EXPECT_STREQ(reason, "animation: null");
  Animation a;
  a.samplers.push_back(Scalar(Interpolation::kLinear, {0, 1}, {0, 1}));
  a.channels.push_back({0, 3, ChannelPath::kTranslation, 0});
  std::vector<Transform> locals(4);
  job.animation = &a;
  job.out_locals = std::span(locals).first(2);
  EXPECT_FALSE(job.Validate(&reason));  // joint 3 of 2
  EXPECT_EQ(std::string(reason).rfind("out_locals:", 0), 0u) << reason;
  job.out_locals = locals;
  EXPECT_FALSE(job.Validate(&reason));  // 1 component for a translation
  EXPECT_EQ(std::string(reason).rfind("animation:", 0), 0u) << reason;
  SamplingCursor cursor;
  job.cursor = &cursor;
  EXPECT_FALSE(job.Validate(&reason));
  EXPECT_EQ(std::string(reason).rfind("cursor:", 0), 0u) << reason;
  a.channels[0].path = ChannelPath::kWeights;
  cursor.Resize(a);
  EXPECT_FALSE(job.Validate(&reason));  // no out_weights
  EXPECT_EQ(std::string(reason).rfind("out_weights:", 0), 0u) << reason;
}

TEST(Sampler, StepLinearAndClamping) {
  const auto step = Scalar(Interpolation::kStep, {0, 1, 3}, {10, 20, 40});
  EXPECT_EQ(At(step, -1), 10);
  EXPECT_EQ(At(step, 0), 10);
  EXPECT_EQ(At(step, 0.999f), 10);
  EXPECT_EQ(At(step, 1), 20);
  EXPECT_EQ(At(step, 2.5f), 20);
  EXPECT_EQ(At(step, 3), 40);
  EXPECT_EQ(At(step, 100), 40);
  const auto lin = Scalar(Interpolation::kLinear, {0, 1, 3}, {10, 20, 40});
  EXPECT_FLOAT_EQ(At(lin, 0.5f), 15);
  EXPECT_FLOAT_EQ(At(lin, 2), 30);
  EXPECT_FLOAT_EQ(At(lin, -5), 10);
  EXPECT_FLOAT_EQ(At(lin, 5), 40);
  EXPECT_FLOAT_EQ(At(lin, std::nanf("")), 10);
}

TEST(Sampler, CubicSplineHermiteWithScaledTangents) {
  // Keys (t=1, v=2, out-tangent 3) and (t=3, in-tangent -1, v=5): t_d = 2.
  const auto c = Scalar(Interpolation::kCubicSpline, {1, 3}, {0, 2, 3, -1, 5, 0});
  for (float t : {1.0f, 1.5f, 2.0f, 2.7f, 3.0f}) {
    const double s = (t - 1.0) / 2.0, td = 2.0;
    const double expected = (2 * s * s * s - 3 * s * s + 1) * 2 + (s * s * s - 2 * s * s + s) * td * 3 +
                            (-2 * s * s * s + 3 * s * s) * 5 + (s * s * s - s * s) * td * -1;
    EXPECT_NEAR(At(c, t), expected, 1e-5) << t;
  }
}

TEST(Sampler, SlerpTakesTheShorterArc) {
  // 0° and 170° about z, the second stored as −q (the long way round if lerped naively).
  const float h = 85.0f * static_cast<float>(M_PI) / 180.0f;
  AnimationSampler s;
  s.interpolation = Interpolation::kLinear;
  s.components = 4;
  s.times = {0, 1};
  s.values = {0, 0, 0, 1, 0, 0, -std::sin(h), -std::cos(h)};
  float q[4];
  SampleSampler(s, 0.5f, true, q);
  const double angle = 2 * std::atan2(std::abs(q[2]), std::abs(q[3])) * 180 / M_PI;
  EXPECT_NEAR(angle, 85.0, 1e-3);
  EXPECT_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, 1e-6);
}

TEST(Sampler, CursorGivesTheSameValues) {
  std::vector<float> t, v;
  for (int k = 0; k < 50; ++k) {
    t.push_back(0.1f * static_cast<float>(k));
    v.push_back(std::sin(static_cast<float>(k)));
  }
  const auto s = Scalar(Interpolation::kLinear, t, v);
  std::int32_t key = 0;
  for (float x : {0.0f, 0.05f, 0.31f, 0.32f, 2.5f, 0.2f, 4.9f, 10.0f, 0.0f, 3.33f})
    EXPECT_EQ(At(s, x, &key), At(s, x)) << x;
}

// InterpolationTest (Khronos): nine nodes, one animation each; keys at 0, 0.5, 1, 1.5, 2 s;
// translations between y = 6.8 and 10.8, scales between 1 and 0, rotations by −45° steps about z;
// the CUBICSPLINE tangents are all zero, so between keys p = v_k + (v_{k+1} − v_k)(3s² − 2s³).
class InterpolationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (::exo::test::SharedDir().empty()) return;
    scene = LoadGltf(::exo::test::SharedDir() / "assets/InterpolationTest/glTF-Binary/InterpolationTest.glb").scene;
    pose.Resize(scene);
  }
  Transform Sample(const std::string& animation, float t, int node) {
    const std::int32_t a = scene.FindAnimation(animation);
    EXPECT_GE(a, 0) << animation;
    EvaluatePose(scene, &scene.animations[static_cast<std::size_t>(a)], t, pose);
    return pose.locals[static_cast<std::size_t>(scene.joint_of_node[static_cast<std::size_t>(node)])];
  }
  static double ZAngleDeg(const Transform& x) {
    return 2 * std::atan2(x.rotation.z(), x.rotation.w()) * 180 / M_PI;
  }
  Scene scene;
  ScenePose pose;
};

TEST_F(InterpolationTest, TranslationCurves) {
  EXO_NEED_SHARED();
  const double h = 3 * 0.25 * 0.25 - 2 * 0.25 * 0.25 * 0.25;  // Hermite basis at s = 1/4
  // STEP (node 6)
  EXPECT_NEAR(Sample("Step Translation", 0.0f, 6).translation.y(), 6.8, 1e-5);
  EXPECT_NEAR(Sample("Step Translation", 0.49f, 6).translation.y(), 6.8, 1e-5);
  EXPECT_NEAR(Sample("Step Translation", 0.5f, 6).translation.y(), 10.8, 1e-5);
  EXPECT_NEAR(Sample("Step Translation", 1.2f, 6).translation.y(), 6.8, 1e-5);
  // LINEAR (node 8)
  EXPECT_NEAR(Sample("Linear Translation", 0.125f, 8).translation.y(), 6.8 + 4 * 0.25, 1e-5);
  EXPECT_NEAR(Sample("Linear Translation", 1.25f, 8).translation.y(), 8.8, 1e-5);
  EXPECT_NEAR(Sample("Linear Translation", 1.5f, 8).translation.y(), 10.8, 1e-5);
  EXPECT_NEAR(Sample("Linear Translation", 1.25f, 8).translation.x(), -3.4, 1e-5);
  // CUBICSPLINE (node 7)
  EXPECT_NEAR(Sample("CubicSpline Translation", 0.125f, 7).translation.y(), 6.8 + 4 * h, 1e-5);
  EXPECT_NEAR(Sample("CubicSpline Translation", 0.25f, 7).translation.y(), 8.8, 1e-5);
  EXPECT_NEAR(Sample("CubicSpline Translation", 0.875f, 7).translation.y(), 10.8 - 4 * (1 - h), 1e-5);  // h(3/4) = 1 − h(1/4)
  EXPECT_NEAR(Sample("CubicSpline Translation", 1.0f, 7).translation.y(), 6.8, 1e-5);
  // Clamped outside the keys.
  EXPECT_NEAR(Sample("Linear Translation", -3.0f, 8).translation.y(), 6.8, 1e-5);
  EXPECT_NEAR(Sample("CubicSpline Translation", 9.0f, 7).translation.y(), 6.8, 1e-5);
}

TEST_F(InterpolationTest, ScaleCurves) {
  EXO_NEED_SHARED();
  const double h = 3 * 0.25 * 0.25 - 2 * 0.25 * 0.25 * 0.25;
  EXPECT_NEAR(Sample("Step Scale", 0.4f, 0).scale.x(), 1.0, 1e-6);
  EXPECT_NEAR(Sample("Step Scale", 0.6f, 0).scale.x(), 0.0, 1e-6);
  EXPECT_NEAR(Sample("Linear Scale", 0.125f, 1).scale.y(), 0.75, 1e-6);
  EXPECT_NEAR(Sample("Linear Scale", 0.75f, 1).scale.z(), 0.5, 1e-6);
  EXPECT_NEAR(Sample("CubicSpline Scale", 0.125f, 2).scale.x(), 1.0 - h, 1e-6);
  EXPECT_NEAR(Sample("CubicSpline Scale", 1.0f, 2).scale.x(), 1.0, 1e-6);
}

TEST_F(InterpolationTest, RotationCurves) {
  EXO_NEED_SHARED();
  EXPECT_NEAR(ZAngleDeg(Sample("Step Rotation", 0.7f, 3)), -45.0, 1e-3);
  EXPECT_NEAR(ZAngleDeg(Sample("Step Rotation", 1.0f, 3)), -90.0, 1e-3);
  EXPECT_NEAR(ZAngleDeg(Sample("Linear Rotation", 0.25f, 5)), -22.5, 1e-3);
  EXPECT_NEAR(ZAngleDeg(Sample("Linear Rotation", 1.75f, 5)), -157.5, 1e-3);
  EXPECT_NEAR(ZAngleDeg(Sample("Linear Rotation", 2.0f, 5)), -180.0, 1e-3);
  // CUBICSPLINE: here the tangents are the quaternion (0, 0, 0, 1), not zero, so at s = 1/4
  // (t_d = 0.5) q ∝ h00 q_0 + h01 q_1 + t_d (h10 + h11) (0, 0, 0, 1), normalised.
  const double u = 0.25, h00 = 2 * u * u * u - 3 * u * u + 1, h01 = -2 * u * u * u + 3 * u * u;
  const double h10 = u * u * u - 2 * u * u + u, h11 = u * u * u - u * u;
  const double s = std::sin(-M_PI / 8), c = std::cos(-M_PI / 8);
  const double expected = 2 * std::atan2(h01 * s, h00 + h01 * c + 0.5 * (h10 + h11)) * 180 / M_PI;
  EXPECT_NEAR(ZAngleDeg(Sample("CubicSpline Rotation", 0.125f, 4)), expected, 1e-3);
  EXPECT_NEAR(ZAngleDeg(Sample("CubicSpline Rotation", 0.5f, 4)), -45.0, 1e-3);
  const Transform x = Sample("CubicSpline Rotation", 0.3f, 4);
  EXPECT_NEAR(x.rotation.norm(), 1.0, 1e-6);
}

}  // namespace
}  // namespace exo::rig
