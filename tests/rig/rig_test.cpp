// The exo-muscular rig: invariants (bind pose, rigid motion, no layers = LBS/DQS, seams), each
// layer kind against a direct computation, muscles, secondary motion, splits and threads.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <new>
#include <numbers>
#include <atomic>
#include <cstdlib>
#include <memory>

#include "exo/core/ffd.h"
#include "exo/core/offline/error.h"
#include "exo/rig/offline/quality.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/rig.h"
#include "alloc_counter.h"
#include "rig/rig_test_util.h"

namespace exo::rig {
namespace {

using core::Vec3f;
using test::MakeTubeArmScene;
using test::TubeArm;
using test::TubeJointLattice;

constexpr float kPi = std::numbers::pi_v<float>;

Eigen::Quaternionf AboutZ(float degrees) { return Eigen::Quaternionf(Eigen::AngleAxisf(degrees * kPi / 180.0f, Eigen::Vector3f::UnitZ())); }
Eigen::Quaternionf AboutX(float degrees) { return Eigen::Quaternionf(Eigen::AngleAxisf(degrees * kPi / 180.0f, Eigen::Vector3f::UnitX())); }

// A bone lattice on the forearm, between the elbow and wrist joint lattices.
LayerDef ForearmLattice(const TubeArm& arm) {
  LayerDef l;
  l.name = "forearm";
  l.kind = LayerDefKind::kBoneLattice;
  l.joint = "elbow";
  const double W = 1.1 * arm.radius, x0 = arm.elbow + 0.5, x1 = arm.wrist - 0.5;
  l.lattice.origin = Eigen::Vector3d(x0, -W, -W);
  l.lattice.axes = Eigen::Matrix3d::Zero();
  l.lattice.axes.col(0) = Eigen::Vector3d(0, 2 * W, 0);
  l.lattice.axes.col(1) = Eigen::Vector3d(0, 0, 2 * W);
  l.lattice.axes.col(2) = Eigen::Vector3d(x1 - x0, 0, 0);
  l.lattice.divisions = {2, 2, 5};
  l.lattice.degree = {2, 2, 3};
  return l;
}

RigDefinition ArmRig(const TubeArm& arm) {
  RigDefinition def;
  def.source = "arm.rig.json";
  def.layers.push_back(TubeJointLattice(arm, "elbow", arm.elbow));
  def.layers.push_back(TubeJointLattice(arm, "wrist", arm.wrist));
  def.layers.push_back(ForearmLattice(arm));
  return def;
}

float Size(std::span<const Vec3f> p) {
  const core::Bounds3f b = core::ComputeBounds(p);
  return (b.max - b.min).norm();
}

struct Posed {
  std::vector<Vec3f> positions, normals;
};

Posed Evaluate(const Rig& rig, const std::vector<Transform>& locals, core::TaskRunner& runner) {
  RigInstance in;
  in.Resize(rig);
  in.locals = locals;
  EXPECT_TRUE(EvaluateRig(rig, in, 0.0, runner));
  Posed p;
  p.positions.assign(in.positions().begin(), in.positions().end());
  p.normals.assign(in.normals().begin(), in.normals().end());
  return p;
}

std::vector<Transform> Rest(const Scene& scene) { return scene.skeleton.rest; }

// Distance to the posed bone chain shoulder → elbow → wrist over the rest distance, for vertices
// within ±2 radii of `joint_x` along the rest axis.
struct RadiusRatio {
  float min = 1e9f, max = 0.0f;
};
RadiusRatio MeasureRadius(const Scene& scene, const std::vector<Transform>& locals, std::span<const Vec3f> rest,
                          std::span<const Vec3f> posed, float joint_x, float radius) {
  ScenePose pose;
  pose.Resize(scene);
  pose.locals = locals;
  UpdatePose(scene, pose);
  const Vec3f a = pose.world_from_joint[0].topRightCorner<3, 1>(), b = pose.world_from_joint[1].topRightCorner<3, 1>(),
              c = pose.world_from_joint[2].topRightCorner<3, 1>(), d = pose.world_from_joint[3].topRightCorner<3, 1>();
  auto seg = [](const Vec3f& p, const Vec3f& s, const Vec3f& e) {
    const Vec3f se = e - s;
    const float t = std::clamp((p - s).dot(se) / se.squaredNorm(), 0.0f, 1.0f);
    return (p - (s + t * se)).norm();
  };
  RadiusRatio r;
  for (std::size_t v = 0; v < rest.size(); ++v) {
    if (std::abs(rest[v].x() - joint_x) > 2 * radius) continue;
    const float rest_d = std::hypot(rest[v].y(), rest[v].z());
    if (rest_d < 0.9f * radius) continue;  // the caps
    const float dist = std::min({seg(posed[v], a, b), seg(posed[v], b, c), seg(posed[v], c, d)});
    r.min = std::min(r.min, dist / rest_d);
    r.max = std::max(r.max, dist / rest_d);
  }
  return r;
}

TEST(Rig, BindPoseGivesTheRestMesh) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigBuildSummary summary;
  const Rig rig = BuildRig(scene, ArmRig(arm), {}, serial, &summary);
  std::string why;
  ASSERT_TRUE(rig.IsValid(&why)) << why;
  EXPECT_EQ(summary.layers.size(), 3u);
  const Posed p = Evaluate(rig, Rest(scene), serial);
  const float tol = 1e-6f * Size(rig.rest_positions);
  for (std::size_t v = 0; v < rig.vertex_count; ++v) {
    ASSERT_LE((p.positions[v] - rig.rest_positions[v]).norm(), tol) << "vertex " << v;
    ASSERT_GT(p.normals[v].dot(rig.rest_normals[v]), 0.9999f) << "vertex " << v;
  }
}

TEST(Rig, RigidMotionOfTheSkeletonMovesTheSkinRigidly) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  const Rig rig = BuildRig(scene, ArmRig(arm), {}, serial);
  std::vector<Transform> locals = Rest(scene);
  locals[0].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(1.1f, Eigen::Vector3f(1, 2, 3).normalized()));
  locals[0].translation = Eigen::Vector3f(0.3f, -2.0f, 5.0f);
  const Posed p = Evaluate(rig, locals, serial);
  const Eigen::Matrix4f g = locals[0].Matrix();
  const float tol = 2e-6f * Size(rig.rest_positions) + 1e-5f;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) {
    const Vec3f expected = g.topLeftCorner<3, 3>() * rig.rest_positions[v] + g.topRightCorner<3, 1>();
    ASSERT_LE((p.positions[v] - expected).norm(), tol) << "vertex " << v;
    ASSERT_GT(p.normals[v].dot(g.topLeftCorner<3, 3>() * rig.rest_normals[v]), 0.9999f) << "vertex " << v;
  }
}

TEST(Rig, WithNoLayersItIsExactlyTheCharactersSkinning) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  std::vector<Transform> locals = Rest(scene);
  locals[1].rotation = AboutZ(70);
  locals[2].rotation = AboutX(100);
  ScenePose pose;
  pose.Resize(scene);
  pose.locals = locals;
  UpdatePose(scene, pose);
  for (SkinningMethod method : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    RigDefinition def;
    def.skinning = method;
    const Rig rig = BuildRig(scene, def, {}, serial);
    const Posed p = Evaluate(rig, locals, serial);
    const core::Mesh reference = PosedMesh(scene, pose, method, serial);
    ASSERT_EQ(static_cast<std::size_t>(reference.vertex_count()), p.positions.size());
    for (std::size_t v = 0; v < p.positions.size(); ++v) {
      ASSERT_EQ(p.positions[v], Vec3f(reference.positions.row(static_cast<Eigen::Index>(v)).transpose()))
          << ToString(method) << " vertex " << v;
      ASSERT_EQ(p.normals[v], Vec3f(reference.normals.row(static_cast<Eigen::Index>(v)).transpose()))
          << ToString(method) << " vertex " << v;
    }
  }
}

TEST(Rig, ABoneLatticeIsAnFfdCarriedByItsBone) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition def;
  LayerDef l = ForearmLattice(arm);
  l.margin = 0.1;
  // A deformed lattice at rest (an artist's edit): every point pushed by a smooth field.
  const core::FfdLattice lattice = [&] {
    core::FfdLattice f;
    f.origin = l.lattice.origin.cast<float>();
    f.axes = l.lattice.axes.cast<float>();
    f.divisions = l.lattice.divisions;
    f.degree = l.lattice.degree;
    f.basis = core::FfdBasis::kBSpline;
    return f;
  }();
  std::vector<Vec3f> points = lattice.RestControlPoints();
  for (std::size_t k = 0; k < points.size(); ++k) {
    const Eigen::Vector3d o(0.02 * std::sin(3.0 * points[k].x()), 0.05 * points[k].y(), 0.01 * static_cast<double>(k % 3));
    l.point_offsets.push_back(o);
    points[k] += o.cast<float>();
  }
  def.layers.push_back(l);
  const Rig rig = BuildRig(scene, def, {}, serial);
  std::vector<Transform> locals = Rest(scene);
  locals[0].rotation = AboutX(30);
  locals[1].rotation = AboutZ(50) * AboutX(40);
  locals[2].rotation = AboutZ(-20);
  const Posed p = Evaluate(rig, locals, serial);
  ScenePose pose;
  pose.Resize(scene);
  pose.locals = locals;
  UpdatePose(scene, pose);
  const Eigen::Matrix4f d = pose.world_from_joint[1] * rig.rest_joint_from_world[1];
  std::size_t checked = 0;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) {
    const Vec3f& x = rig.rest_positions[v];
    if (x.x() < arm.elbow + 0.5f + 0.2f || x.x() > arm.wrist - 0.5f - 0.2f) continue;  // inside the margin
    const Eigen::Vector3d f = core::EvaluateFfd(lattice, points, x.cast<double>());
    const Vec3f expected = d.topLeftCorner<3, 3>() * f.cast<float>() + d.topRightCorner<3, 1>();
    ASSERT_LE((p.positions[v] - expected).norm(), 2e-5f) << "vertex " << v;
    ++checked;
  }
  EXPECT_GT(checked, 1000u);
}

TEST(Rig, AJointLatticeAtZeroDegreesIsTheIdentity) {
  // The upper arm turned, the elbow straight: the forearm and the lattice around the elbow move as
  // one rigid body with the upper arm.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition def;
  def.layers.push_back(TubeJointLattice(arm, "elbow", arm.elbow));
  const Rig rig = BuildRig(scene, def, {}, serial);
  std::vector<Transform> locals = Rest(scene);
  locals[0].rotation = AboutZ(80) * AboutX(25);
  const Posed p = Evaluate(rig, locals, serial);
  const Eigen::Matrix3f r = locals[0].rotation.toRotationMatrix();
  for (std::size_t v = 0; v < rig.vertex_count; ++v)
    ASSERT_LE((p.positions[v] - r * rig.rest_positions[v]).norm(), 1e-5f) << "vertex " << v;
}

TEST(Rig, AJointLatticeBendsTheElbowWithoutCollapseOrBulge) {
  // The figures LBS and DQS are compared with (tube of radius r, weights over ±1 r): at 90° LBS
  // keeps ~0.5 of the inner radius, DQS ~0.7 and bulges to ~1.1.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition def;
  def.layers.push_back(TubeJointLattice(arm, "elbow", arm.elbow));
  const Rig rig = BuildRig(scene, def, {}, serial);
  RigDefinition none;
  const Rig lbs = BuildRig(scene, none, {}, serial);
  std::vector<Transform> locals = Rest(scene);
  locals[1].rotation = AboutZ(90);
  const RadiusRatio with_rig = MeasureRadius(scene, locals, rig.rest_positions, Evaluate(rig, locals, serial).positions, arm.elbow, arm.radius);
  const RadiusRatio with_lbs = MeasureRadius(scene, locals, rig.rest_positions, Evaluate(lbs, locals, serial).positions, arm.elbow, arm.radius);
  EXPECT_LT(with_lbs.min, 0.6f);
  EXPECT_GE(with_rig.min, 0.8f);
  // Keeping the volume (RigContact) bulges the outside of the bend a little more than the lattice
  // alone does: the target 1.06 holds for the lattice; with the volume kept, 1.07.
  EXPECT_LE(with_rig.max, 1.07f);
  RigDefinition lattice_only = def;
  lattice_only.layers[0].preserve_volume = false;
  const Rig lattice_rig = BuildRig(scene, lattice_only, {}, serial);
  const RadiusRatio lattice_alone =
      MeasureRadius(scene, locals, rig.rest_positions, Evaluate(lattice_rig, locals, serial).positions, arm.elbow, arm.radius);
  EXPECT_GE(lattice_alone.min, 0.8f);
  EXPECT_LE(lattice_alone.max, 1.06f);
  // A twist of the wrist by 180°: LBS collapses (candy wrapper), the lattice keeps the section.
  RigDefinition wrist;
  wrist.layers.push_back(TubeJointLattice(arm, "wrist", arm.wrist));
  const Rig wrist_rig = BuildRig(scene, wrist, {}, serial);
  locals = Rest(scene);
  locals[2].rotation = AboutX(180);
  const RadiusRatio twist = MeasureRadius(scene, locals, rig.rest_positions, Evaluate(wrist_rig, locals, serial).positions, arm.wrist, arm.radius);
  const RadiusRatio twist_lbs = MeasureRadius(scene, locals, rig.rest_positions, Evaluate(lbs, locals, serial).positions, arm.wrist, arm.radius);
  EXPECT_LT(twist_lbs.min, 0.1f);
  EXPECT_GE(twist.min, 0.9f);
}

TEST(Rig, MusclesChangeNothingAtZeroDriveAndGrowWithTheAngle) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition plain;
  LayerDef upper;
  upper.name = "upper";
  upper.kind = LayerDefKind::kBoneLattice;
  upper.joint = "shoulder";
  const double W = 1.1 * arm.radius;
  upper.lattice.origin = Eigen::Vector3d(0.5, -W, -W);
  upper.lattice.axes = Eigen::Matrix3d::Zero();
  upper.lattice.axes.col(0) = Eigen::Vector3d(0, 2 * W, 0);
  upper.lattice.axes.col(1) = Eigen::Vector3d(0, 0, 2 * W);
  upper.lattice.axes.col(2) = Eigen::Vector3d(arm.elbow - 1.0, 0, 0);
  upper.lattice.divisions = {2, 2, 6};
  upper.lattice.degree = {2, 2, 3};
  plain.layers.push_back(upper);
  RigDefinition flexed = plain;
  MuscleDef bicep;
  bicep.name = "bicep";
  bicep.value = 0.3;
  bicep.driver.joint = "elbow";
  bicep.driver.curve_x = {0.0, 2.6};  // the drive grows up to 150°
  bicep.driver.curve_y = {0.0, 1.0};
  flexed.layers[0].muscles.push_back(bicep);
  const Rig a = BuildRig(scene, plain, {}, serial), b = BuildRig(scene, flexed, {}, serial);
  // Zero drive: the same bits.
  const std::vector<Transform> rest = Rest(scene);
  EXPECT_EQ(Evaluate(a, rest, serial).positions, Evaluate(b, rest, serial).positions);
  // The inner side (+Y, where the forearm bends to) of the upper arm's middle grows with the angle.
  float last = 0.0f;
  for (float degrees : {0.0f, 20.0f, 45.0f, 70.0f, 90.0f, 120.0f}) {
    std::vector<Transform> locals = rest;
    locals[1].rotation = AboutZ(degrees);
    const Posed p = Evaluate(b, locals, serial);
    float bulge = 0.0f;
    for (std::size_t v = 0; v < b.vertex_count; ++v)
      if (std::abs(b.rest_positions[v].x() - 2.0f) < 0.5f) bulge = std::max(bulge, p.positions[v].y());
    if (degrees == 0.0f) EXPECT_NEAR(bulge, arm.radius, 1e-5f);
    else EXPECT_GT(bulge, last + 1e-4f) << degrees << "°";
    last = bulge;
  }
  EXPECT_GT(last, 1.05f * arm.radius);
}

TEST(Rig, AnySplitAndAnyThreadCountGiveTheSameBits) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  core::ThreadPool pool(4);
  const Rig rig = BuildRig(scene, ArmRig(arm), {}, serial);
  std::vector<Transform> locals = Rest(scene);
  locals[1].rotation = AboutZ(75) * AboutX(20);
  locals[2].rotation = AboutX(120);
  const Posed one = Evaluate(rig, locals, serial);
  const Posed many = Evaluate(rig, locals, pool);
  EXPECT_EQ(one.positions, many.positions);
  EXPECT_EQ(one.normals, many.normals);
  // The control point and blend stages over explicit slices, outputs reset in between.
  RigInstance in;
  in.Resize(rig);
  in.locals = locals;
  ASSERT_TRUE(PoseRigPoints(rig, in, serial));
  const std::vector<Vec3f> whole = in.driven_points;
  std::fill(in.driven_points.begin(), in.driven_points.end(), Vec3f::Constant(NAN));
  RigControlPointJob job;
  job.rig = &rig;
  job.deltas = in.deltas;
  job.delta_dual_quats = in.delta_dual_quats;
  job.drives = in.drives;
  job.out_points = in.driven_points;
  for (std::size_t b = 0; b < job.size(); b += 37) ASSERT_TRUE(job.Slice(b, std::min(job.size(), b + 37)).Run());
  EXPECT_EQ(whole, in.driven_points);
}

TEST(Rig, AFrameAllocatesNothing) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  core::ThreadPool pool(3);
  RigDefinition def = ArmRig(arm);
  def.layers[2].secondary.frequency = 2.0;
  def.layers[2].muscles.push_back({"bicep", 0.2, {}});
  // A pose-space corrective set over the elbow: the rest and a bent example.
  CorrectiveDef corrective;
  corrective.layer = def.layers[0].name;
  corrective.joints = {"elbow"};
  corrective.features = {{0.0, 0.0, 0.0}, {0.0, 0.0, 1.0}};
  corrective.offsets.assign(2, std::vector<Eigen::Vector3d>(3 * 3 * 13, Eigen::Vector3d::Zero()));
  for (auto& g : corrective.offsets[1]) g = Eigen::Vector3d(0.01, -0.02, 0.0);
  def.correctives.push_back(corrective);
  const Rig rig = BuildRig(scene, def, {}, serial);
  ASSERT_EQ(rig.correctives.size(), 1u);
  RigInstance in;
  in.Resize(rig);
  ASSERT_TRUE(EvaluateRig(rig, in, 0.0, pool));  // the first frame
  std::size_t allocations = 0;
  {
    const exo::test::AllocationCounter counter;
    for (int frame = 1; frame < 20; ++frame) {
      in.locals[1].rotation = AboutZ(4.0f * static_cast<float>(frame));
      EvaluateRig(rig, in, 1.0 / 60, frame % 2 ? static_cast<core::TaskRunner&>(pool) : serial);
    }
    allocations = counter.allocations();
  }
  EXPECT_EQ(allocations, 0u);
  // The counter counts: a vector's growth is seen, and so is an over-aligned allocation.
  {
    const exo::test::AllocationCounter counter;
    std::vector<int> v(100);
    const std::size_t after_vector = counter.allocations();
    EXPECT_GE(after_vector, 1u);
    struct alignas(64) Wide {
      float x[16];
    };
    auto w = std::make_unique<Wide>();  // operator new(size, align_val_t)
    EXPECT_EQ(counter.allocations(), after_vector + 1);
  }
}

TEST(Rig, SecondaryMotionSettlesAndRingsWithItsDampingRatio) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition def;
  LayerDef l = ForearmLattice(arm);
  const double zeta = 0.2, f = 3.0;
  l.secondary.frequency = f;
  l.secondary.damping_ratio = zeta;
  def.layers.push_back(l);
  const Rig rig = BuildRig(scene, def, {}, serial);
  RigInstance in;
  in.Resize(rig);
  ASSERT_TRUE(EvaluateRig(rig, in, 0.0, serial));
  // A sudden move of the whole arm, then hold still: the points ring down to the driven shape.
  in.locals[0].translation = Eigen::Vector3f(0, 0.2f, 0);
  const std::size_t k = rig.layers[0].point_begin;
  std::vector<float> y;
  for (int frame = 0; frame < 240 * 6; ++frame) {
    ASSERT_TRUE(EvaluateRig(rig, in, kRigSecondaryStep, serial));
    y.push_back(in.points[k].y() - in.driven_points[k].y());
  }
  // Peaks of the free ring-down (after the step): successive maxima ratio = exp(δ).
  std::vector<float> peaks;
  for (std::size_t i = 2; i + 1 < y.size(); ++i)
    if (y[i] > y[i - 1] && y[i] >= y[i + 1] && y[i] > 1e-6f) peaks.push_back(y[i]);
  ASSERT_GE(peaks.size(), 3u);
  const double delta = std::log(peaks[0] / peaks[1]);
  const double expected = 2 * std::numbers::pi * zeta / std::sqrt(1 - zeta * zeta);
  EXPECT_NEAR(delta, expected, 0.02 * expected);
  // Settled: the last frame's points are the driven ones.
  for (std::size_t p = rig.layers[0].point_begin; p < rig.layers[0].point_end; ++p)
    ASSERT_LE((in.points[p] - in.driven_points[p]).norm(), 1e-5f);
  // Reset: back to the driven shape at once.
  in.locals[0].translation = Eigen::Vector3f(0, -0.5f, 0);
  in.ResetSimulation();
  ASSERT_TRUE(EvaluateRig(rig, in, 1.0 / 30, serial));
  for (std::size_t p = rig.layers[0].point_begin; p < rig.layers[0].point_end; ++p)
    ASSERT_EQ(in.points[p], in.driven_points[p]);
}

TEST(Rig, SecondaryMotionVisitsTheSameStatesAtAnyFrameRate) {
  // Driving the simulation at its own step (as bakes do), 30 and 60 fps agree bit for bit at
  // their shared frames.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition def;
  LayerDef l = ForearmLattice(arm);
  l.secondary.frequency = 2.0;
  l.secondary.damping_ratio = 0.3;
  def.layers.push_back(l);
  const Rig rig = BuildRig(scene, def, {}, serial);
  auto run = [&](int fps) {
    RigInstance in;
    in.Resize(rig);
    std::vector<std::vector<Vec3f>> frames;
    const int steps_per_frame = static_cast<int>(std::lround(1.0 / (fps * kRigSecondaryStep)));
    for (int step = 0; step <= 240; ++step) {
      const float t = static_cast<float>(step * kRigSecondaryStep);
      in.locals[1].rotation = AboutZ(90.0f * std::sin(4.0f * t));
      EXPECT_TRUE(PoseRigPoints(rig, in, serial));
      StepRigSecondary(rig, in);
      if (step % steps_per_frame == 0) {
        EXPECT_TRUE(DeformRigSkin(rig, in, serial));
        frames.emplace_back(in.positions().begin(), in.positions().end());
      }
    }
    return frames;
  };
  const auto f30 = run(30), f60 = run(60);
  ASSERT_EQ(f60.size(), 2 * f30.size() - 1);
  for (std::size_t i = 0; i < f30.size(); ++i) EXPECT_EQ(f30[i], f60[2 * i]) << "frame " << i;
  // And the simulation does something: the last frame differs from the driven shape.
  RigInstance driven;
  driven.Resize(rig);
  driven.locals[1].rotation = AboutZ(90.0f * std::sin(4.0f * 1.0f));
  ASSERT_TRUE(EvaluateRig(rig, driven, 0.0, serial));
  float moved = 0.0f;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) moved = std::max(moved, (driven.positions()[v] - f30.back()[v]).norm());
  EXPECT_GT(moved, 1e-3f);
}

TEST(Rig, LayerBordersLeaveNoSeam) {
  // Along every edge, the posed length over the rest length stays within what a smooth map of a
  // 90° bend gives; a jump at a border (β stepping from 0 to 1) would stretch the edges crossing it.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  const Rig rig = BuildRig(scene, ArmRig(arm), {}, serial);
  std::vector<Transform> locals = Rest(scene);
  locals[1].rotation = AboutZ(60);
  locals[2].rotation = AboutX(90);
  const Posed p = Evaluate(rig, locals, serial);
  float worst = 0.0f;
  for (std::size_t f = 0; f < rig.triangles.size() / 3; ++f)
    for (int c = 0; c < 3; ++c) {
      const std::uint32_t a = rig.triangles[3 * f + static_cast<std::size_t>(c)], b = rig.triangles[3 * f + static_cast<std::size_t>((c + 1) % 3)];
      const float rest = (rig.rest_positions[a] - rig.rest_positions[b]).norm();
      const float posed = (p.positions[a] - p.positions[b]).norm();
      worst = std::max(worst, posed / rest);
    }
  EXPECT_LT(worst, 1.6f);
  // And the arm did bend (an unposed mesh has no seam either): the hand end, 4 beyond the elbow,
  // swings by 2·4·sin 30° = 4 under the 60° elbow turn.
  float moved = 0.0f;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) moved = std::max(moved, (p.positions[v] - rig.rest_positions[v]).norm());
  EXPECT_GT(moved, 3.5f);
}

// A closed box cage [lo, hi] (8 vertices, 6 quads, outward).
core::Cage BoxCage(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  core::Cage cage;
  cage.mesh.positions.resize(8, 3);
  for (int i = 0; i < 8; ++i)
    cage.mesh.positions.row(i) << (i & 1 ? hi.x() : lo.x()), (i & 2 ? hi.y() : lo.y()), (i & 4 ? hi.z() : lo.z());
  const std::int32_t faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) cage.mesh.AddFace(f);
  return cage;
}

// A box cage around the elbow riding the elbow (each of its 8 vertices attached to it), limited to
// the skin of `joint` when not empty, posed with the elbow turned 60° about z and 30° about x:
// the rig's result, the character's own skinning and the elbow's motion from rest.
struct ElbowCage {
  RigDefinition def;
  Rig rig;
  Posed posed, lbs;
  Eigen::Matrix4f elbow_motion;
  ElbowCage(const TubeArm& arm, const Scene& scene, const std::string& joint) {
    core::SerialRunner serial;
    LayerDef l;
    l.name = "elbow_cage";
    l.kind = LayerDefKind::kCage;
    l.joint = joint;
    l.cage = BoxCage(Eigen::Vector3f(arm.elbow - 0.8f, -0.7f, -0.7f), Eigen::Vector3f(arm.elbow + 0.8f, 0.7f, 0.7f));
    l.cage_level = 1;
    l.margin = 0.02;
    l.attachments.assign(8, {{"elbow", 1.0}});
    def.layers.push_back(l);
    rig = BuildRig(scene, def, {}, serial);
    std::vector<Transform> locals = Rest(scene);
    locals[1].rotation = AboutZ(60) * AboutX(30);
    posed = Evaluate(rig, locals, serial);
    ScenePose pose;
    pose.Resize(scene);
    pose.locals = locals;
    UpdatePose(scene, pose);
    elbow_motion = pose.world_from_joint[1] * rig.rest_joint_from_world[1];
    RigDefinition none;
    lbs = Evaluate(BuildRig(scene, none, {}, serial), locals, serial);
  }
};

TEST(Rig, ACageRidingOneBoneMovesItsSkinWithThatBone) {
  // Mean value coordinates reproduce affine maps: a cage whose every vertex rides the forearm moves
  // the skin inside it exactly as the forearm moves.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  const ElbowCage c(arm, scene, "");
  const Rig& rig = c.rig;
  const Posed& p = c.posed;
  const Posed& lbs = c.lbs;
  const Eigen::Matrix4f& d = c.elbow_motion;
  std::size_t inside = 0;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) {
    const Vec3f& x = rig.rest_positions[v];
    if (std::abs(x.x() - arm.elbow) > 0.3f) continue;  // well inside the cage (and its margin)
    const Vec3f expected = d.topLeftCorner<3, 3>() * x + d.topRightCorner<3, 1>();
    ASSERT_LE((p.positions[v] - expected).norm(), 1e-4f) << "vertex " << v;
    ++inside;
  }
  EXPECT_GT(inside, 300u);
  // Beyond the cage the skin is the character's own.
  for (std::size_t v = 0; v < rig.vertex_count; ++v)
    if (std::abs(rig.rest_positions[v].x() - arm.elbow) > 1.0f) {
      ASSERT_EQ(p.positions[v], lbs.positions[v]) << v;
    }
}

TEST(Rig, ACageWithAJointReachesOnlyTheSkinThatJointCarries) {
  // The same cage with `joint`: β is scaled by the skin weight on the elbow (smoothstep over
  // [0, ½]), so the shoulder's own skin inside the cage stays the character's, and the skin the
  // elbow carries (weight ≥ ½) still moves with the elbow.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  const ElbowCage c(arm, scene, "elbow");
  const Rig& rig = c.rig;
  const Posed& p = c.posed;
  const Posed& lbs = c.lbs;
  const Eigen::Matrix4f& d = c.elbow_motion;
  std::size_t shoulder = 0, elbow = 0;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) {
    const Vec3f& x = rig.rest_positions[v];
    if (x.x() < arm.elbow - arm.blend) {  // the shoulder's alone (weight 0 on the elbow)
      ASSERT_EQ(p.positions[v], lbs.positions[v]) << v;
      shoulder += x.x() > arm.elbow - 0.7f;
    } else if (x.x() >= arm.elbow && x.x() < arm.elbow + 0.3f) {  // weight ≥ ½, deep inside
      const Vec3f expected = d.topLeftCorner<3, 3>() * x + d.topRightCorner<3, 1>();
      ASSERT_LE((p.positions[v] - expected).norm(), 1e-4f) << "vertex " << v;
      ++elbow;
    }
  }
  EXPECT_GE(shoulder, 64u);  // inside the cage, yet left alone
  EXPECT_GT(elbow, 100u);
  // A joint the character lacks is an error naming the field.
  RigDefinition def = c.def;
  def.layers[0].joint = "forearm_L";
  try {
    (void)BuildRig(scene, def, {}, serial);
    ADD_FAILURE() << "no error";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("layers[0].joint: no node named \"forearm_L\""), std::string::npos) << e.what();
  }
}

TEST(Rig, APolylineChainCarriesEachVertexWithItsSegmentsBone) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition def;
  LayerDef l;
  l.name = "chain";
  l.kind = LayerDefKind::kPolyline;
  l.chain = {"shoulder", "elbow", "wrist", "hand_end"};
  def.layers.push_back(l);
  const Rig rig = BuildRig(scene, def, {}, serial);
  ASSERT_EQ(rig.layers.size(), 1u);
  std::vector<Transform> locals = Rest(scene);
  locals[0].rotation = AboutX(20);
  locals[1].rotation = AboutZ(-40);
  locals[2].rotation = AboutX(150);  // a twist: the polyline carries it (a minimal rotation would not)
  const Posed p = Evaluate(rig, locals, serial);
  ScenePose pose;
  pose.Resize(scene);
  pose.locals = locals;
  UpdatePose(scene, pose);
  // Vertices well inside a segment (not near a joint's wedge), reached with β = 1, move rigidly
  // with the segment's bone.
  const float joints[3] = {0.0f, arm.elbow, arm.wrist};
  std::size_t checked = 0;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) {
    const float x = rig.rest_positions[v].x();
    const int s = x < arm.elbow ? 0 : x < arm.wrist ? 1 : 2;
    if (x - joints[s] < 0.6f || (s < 2 && joints[s + 1] - x < 0.6f)) continue;
    const Eigen::Matrix4f d = pose.world_from_joint[static_cast<std::size_t>(s)] * rig.rest_joint_from_world[static_cast<std::size_t>(s)];
    const Vec3f expected = d.topLeftCorner<3, 3>() * rig.rest_positions[v] + d.topRightCorner<3, 1>();
    ASSERT_LE((p.positions[v] - expected).norm(), 1e-4f) << "vertex " << v << " segment " << s;
    ++checked;
  }
  EXPECT_GT(checked, 3000u);
}

TEST(Rig, ATravellingLatticeMovesItsBumpThroughTheSkin) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  // A lattice carried by the wrist joint, around the forearm at rest; its middle control points
  // pushed out (+Y): the mouse under the rug.
  LayerDef l;
  l.name = "mouse";
  l.kind = LayerDefKind::kTravelling;
  l.joint = "wrist";
  l.lattice.origin = Eigen::Vector3d(5.0, -0.7, -0.7);
  l.lattice.axes = Eigen::Matrix3d::Zero();
  l.lattice.axes.col(0) = Eigen::Vector3d(0, 1.4, 0);
  l.lattice.axes.col(1) = Eigen::Vector3d(0, 0, 1.4);
  l.lattice.axes.col(2) = Eigen::Vector3d(1.0, 0, 0);
  l.lattice.divisions = {2, 2, 2};
  l.lattice.degree = {2, 2, 2};
  core::FfdLattice lattice;
  lattice.origin = l.lattice.origin.cast<float>();
  lattice.axes = l.lattice.axes.cast<float>();
  lattice.divisions = l.lattice.divisions;
  lattice.degree = l.lattice.degree;
  lattice.basis = core::FfdBasis::kBSpline;
  l.displacements.assign(27, Eigen::Vector3d::Zero());
  for (int j = 0; j < 3; ++j) l.displacements[static_cast<std::size_t>(lattice.Index(1, j, 1))] = Eigen::Vector3d(0, 0.2, 0);
  RigDefinition def;
  def.layers.push_back(l);
  const Rig rig = BuildRig(scene, def, {}, serial);
  std::vector<Vec3f> points = lattice.RestControlPoints();
  for (std::size_t k = 0; k < points.size(); ++k) points[k] += l.displacements[k].cast<float>();
  // Move the carrier (the wrist) along the arm: the bump goes with it, the skin stays (LBS here
  // does not move the forearm, whose weights are the elbow's).
  for (float shift : {0.0f, -0.5f}) {
    std::vector<Transform> locals = Rest(scene);
    locals[2].translation.x() += shift;
    const Posed p = Evaluate(rig, locals, serial);
    core::FfdLattice moved = lattice;
    moved.origin.x() += shift;
    std::size_t bumped = 0;
    for (std::size_t v = 0; v < rig.vertex_count; ++v) {
      const Vec3f& x = rig.rest_positions[v];
      if (x.x() > arm.elbow + 0.6f && x.x() < arm.wrist - 0.6f) {
        const Eigen::Vector3d stu = moved.LocalFromWorld(x.cast<double>());
        const bool inside = (stu.array() >= 0).all() && (stu.array() <= 1).all();
        if (inside) {
          // The lattice moved by `shift` carries its control points with it.
          std::vector<Vec3f> moved_points = points;
          for (Vec3f& q : moved_points) q.x() += shift;
          const Vec3f want = core::EvaluateFfd(moved, moved_points, x.cast<double>()).cast<float>();
          ASSERT_LE((p.positions[v] - want).norm(), 1e-4f) << "vertex " << v;
          if ((want - x).norm() > 0.01f) ++bumped;
        } else {
          ASSERT_LE((p.positions[v] - x).norm(), 1e-5f) << "vertex " << v;
        }
      }
    }
    EXPECT_GT(bumped, 50u) << shift;
  }
}

TEST(Rig, BadDefinitionsNameTheField) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  auto message = [&](const RigDefinition& def) {
    try {
      BuildRig(scene, def, {}, serial);
    } catch (const core::InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  RigDefinition def = ArmRig(arm);
  def.layers[1].joint = "forearm_L";
  EXPECT_EQ(message(def), "arm.rig.json: layers[1].joint: no node named \"forearm_L\"");
  def = ArmRig(arm);
  def.layers[0].lattice.origin += Eigen::Vector3d(0, 50, 0);
  EXPECT_EQ(message(def), "arm.rig.json: layers[0].lattice: no skin vertex of its bones inside the lattice");
  def = ArmRig(arm);
  def.layers[0].muscles.push_back({"bicep", 1.0, {}});
  EXPECT_NE(message(def).find("layers[0].muscles[0].name: unknown muscle \"bicep\""), std::string::npos) << message(def);
  def = ArmRig(arm);
  def.layers[2].lattice.divisions = {2, 2, 0};
  EXPECT_NE(message(def).find("layers[2].lattice: "), std::string::npos) << message(def);
}


// Signed volume of a closed triangle mesh (outward triangles: positive).
double MeshVolume(std::span<const Vec3f> x, std::span<const std::uint32_t> triangles) {
  double v = 0.0;
  for (std::size_t t = 0; t + 2 < triangles.size(); t += 3)
    v += x[triangles[t]].cast<double>().dot(x[triangles[t + 1]].cast<double>().cross(x[triangles[t + 2]].cast<double>()));
  return v / 6.0;
}

// An elbow joint lattice of ±half_length radii, with contact and volume (the default) and without;
// the volume step restores the rest volume exactly unless a tolerance is given.
std::pair<Rig, Rig> ElbowLatticeWithAndWithoutContact(const TubeArm& arm, const Scene& scene, float half_length,
                                                      double volume_tolerance = 0.0) {
  core::SerialRunner serial;
  RigDefinition def;
  def.layers.push_back(TubeJointLattice(arm, "elbow", arm.elbow, half_length));
  def.layers[0].volume_tolerance = volume_tolerance;
  RigDefinition plain = def;
  plain.layers[0].contact = false;
  plain.layers[0].preserve_volume = false;
  return {BuildRig(scene, def, {}, serial), BuildRig(scene, plain, {}, serial)};
}

TEST(Rig, ABentJointPressesItsSidesTogetherAndKeepsItsVolume) {
  // At 135° the inner sides of a tube of radius r meet over ~2.4 r on each side of the joint: LBS,
  // DQS and a lattice alone pass through each other there and lose volume.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  // A lattice of ±2.5 r, as `exo rig init` makes for this arm (±1.5 r is too short to bend 135°
  // without its inner side folding onto itself).
  const auto [rig, lattice] = ElbowLatticeWithAndWithoutContact(arm, scene, 2.5f);
  ASSERT_EQ(rig.contacts.size(), 1u);
  EXPECT_TRUE(lattice.contacts.empty());
  const double rest_volume = MeshVolume(rig.rest_positions, rig.triangles);
  ASSERT_GT(rest_volume, 0.0);
  for (float degrees : {45.0f, 90.0f, 135.0f}) {
    SCOPED_TRACE(degrees);
    std::vector<Transform> locals = Rest(scene);
    locals[1].rotation = AboutZ(degrees);
    const Posed with = Evaluate(rig, locals, serial), without = Evaluate(lattice, locals, serial);
    const auto pairs = SelfIntersections(with.positions, rig.triangles);
    EXPECT_EQ(pairs.size(), 0u);
    EXPECT_NEAR(MeshVolume(with.positions, rig.triangles) / rest_volume, 1.0, 0.01);
    if (degrees == 135.0f) {  // what the stage removes is there without it
      EXPECT_GT(SelfIntersections(without.positions, lattice.triangles).size(), 0u);
      EXPECT_LT(MeshVolume(without.positions, lattice.triangles) / rest_volume, 0.98);
    }
    // Every normal stays a unit vector facing out of the tube where it was pressed flat.
    for (const Vec3f& n : with.normals) ASSERT_NEAR(n.norm(), 1.0f, 1e-4f);
  }
  // A half turn of twist at the elbow takes volume from the lattice alone; the stage gives it back.
  std::vector<Transform> locals = Rest(scene);
  locals[1].rotation = AboutX(180);
  EXPECT_NEAR(MeshVolume(Evaluate(rig, locals, serial).positions, rig.triangles) / rest_volume, 1.0, 0.01);
}

// The cone volume of a contact's region from its rest joint (the bones stay put at the joint in
// these bends, so the rest joint is the posed one).
double RegionConeVolume(const Rig& rig, const RigContact& c, std::span<const Vec3f> x) {
  const Eigen::Vector3d joint = rig.bones[c.child_bone].rest_head.cast<double>();
  double v = 0.0;
  for (std::size_t t = 0; t + 2 < c.triangles.size(); t += 3) {
    const Eigen::Vector3d a = x[c.vertices[c.triangles[t]]].cast<double>() - joint;
    const Eigen::Vector3d b = x[c.vertices[c.triangles[t + 1]]].cast<double>() - joint;
    const Eigen::Vector3d d = x[c.vertices[c.triangles[t + 2]]].cast<double>() - joint;
    v += a.dot(b.cross(d));
  }
  return v / 6.0;
}

TEST(Rig, AVolumeToleranceRestoresOnlyTheSmoothPartOfTheDeficitBeyondIt) {
  // With τ the volume step restores f(d) = d − τ tanh(d/τ) of the region's relative deficit d:
  // what is left, τ tanh(d/τ), never exceeds τ, a slight bend keeps almost all of its (small)
  // deficit, and the outside of the bend bulges less than when the volume is kept exactly.
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  const double tau = 0.02;
  const auto [exact, lattice] = ElbowLatticeWithAndWithoutContact(arm, scene, 2.5f);
  const Rig tolerant = ElbowLatticeWithAndWithoutContact(arm, scene, 2.5f, tau).first;
  // The same region, contact alone: the positions the volume step starts from.
  RigDefinition contact_only;
  contact_only.layers.push_back(TubeJointLattice(arm, "elbow", arm.elbow, 2.5f));
  contact_only.layers[0].preserve_volume = false;
  const Rig pressed = BuildRig(scene, contact_only, {}, serial);
  ASSERT_EQ(tolerant.contacts.size(), 1u);
  ASSERT_EQ(pressed.contacts.size(), 1u);
  const RigContact& c = tolerant.contacts[0];
  EXPECT_FLOAT_EQ(c.volume_tolerance, static_cast<float>(tau));
  const double rest = RegionConeVolume(tolerant, c, tolerant.rest_positions);
  ASSERT_GT(rest, 0.0);
  EXPECT_NEAR(rest, c.rest_volume, 1e-5 * rest);
  for (float degrees : {20.0f, 45.0f, 90.0f, 135.0f}) {
    SCOPED_TRACE(degrees);
    std::vector<Transform> locals = Rest(scene);
    locals[1].rotation = AboutZ(degrees);
    // The largest distance of a vertex near the elbow from the posed bone chain (the upper arm
    // along x, the forearm turned about z at the elbow), over its rest distance from the axis.
    const Eigen::Vector3f elbow(arm.elbow, 0, 0);
    const Eigen::Vector3f forearm = locals[1].rotation * Eigen::Vector3f(arm.length - arm.elbow, 0, 0);
    auto segment = [](const Eigen::Vector3f& x, const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
      const float t = std::clamp((x - a).dot(b - a) / (b - a).squaredNorm(), 0.0f, 1.0f);
      return (x - (a + t * (b - a))).norm();
    };
    auto outer = [&](const Posed& p) {
      float worst = 0.0f;
      for (std::size_t v = 0; v < p.positions.size(); ++v) {
        const Eigen::Vector3f& r = tolerant.rest_positions[v];
        const float rest_distance = std::hypot(r.y(), r.z());
        if (std::abs(r.x() - arm.elbow) > 5.0f * arm.radius || rest_distance < 0.5f * arm.radius) continue;
        const Eigen::Vector3f& x = p.positions[v];
        const float distance = std::min(segment(x, Eigen::Vector3f::Zero(), elbow), segment(x, elbow, elbow + forearm));
        worst = std::max(worst, distance / rest_distance);
      }
      return worst;
    };
    const Posed before = Evaluate(pressed, locals, serial);
    const Posed with = Evaluate(tolerant, locals, serial), full = Evaluate(exact, locals, serial);
    const double d = (rest - RegionConeVolume(tolerant, c, before.positions)) / rest;
    const double left = (rest - RegionConeVolume(tolerant, c, with.positions)) / rest;
    const double left_exact = (rest - RegionConeVolume(tolerant, c, full.positions)) / rest;
    // One Newton step: the exact step leaves its own small error, the tolerant one that plus τ tanh(d/τ).
    EXPECT_NEAR(left, tau * std::tanh(d / tau), 2.0 * std::abs(left_exact) + 1e-4) << "d " << d;
    EXPECT_LE(std::abs(left), tau + 1e-4);
    EXPECT_LE(outer(with), outer(full) + 1e-6);
  }
}

TEST(Rig, ALargeRegionKeepsItsVolumeMeasuredOnASimplifiedSurface) {
  // A fine arm (51,000 vertices): the elbow's region has ~45,000 triangles, more than the builder
  // measures the volume on, so it measures it on a simplified copy of the region's surface with
  // the same border. That copy's cone volume must stand for the full one at rest and keep the
  // whole tube's volume when bent, as the full surface does on the coarse arm.
  TubeArm arm;
  arm.ring_step = 0.01f;
  arm.sides = 64;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  const auto [rig, lattice] = ElbowLatticeWithAndWithoutContact(arm, scene, 2.5f);
  ASSERT_EQ(rig.contacts.size(), 1u);
  const RigContact& c = rig.contacts[0];
  // The region's own triangles, and the joint the cone volumes are taken from.
  std::vector<std::int32_t> local(rig.vertex_count, -1);
  for (std::size_t i = 0; i < c.vertices.size(); ++i) local[c.vertices[i]] = static_cast<std::int32_t>(i);
  std::vector<std::uint32_t> full;
  for (std::size_t t = 0; t + 2 < rig.triangles.size(); t += 3)
    if (local[rig.triangles[t]] >= 0 && local[rig.triangles[t + 1]] >= 0 && local[rig.triangles[t + 2]] >= 0)
      full.insert(full.end(), {rig.triangles[t], rig.triangles[t + 1], rig.triangles[t + 2]});
  std::vector<std::uint32_t> simplified;
  for (std::uint32_t t : c.triangles) simplified.push_back(c.vertices[t]);
  ASSERT_GT(full.size() / 3, 40000u);
  EXPECT_LT(simplified.size() / 3, full.size() / 3 / 2);
  const Vec3f joint = rig.bones[c.child_bone].rest_head;
  auto cone = [&](std::span<const Vec3f> x, const std::vector<std::uint32_t>& tri) {
    std::vector<Vec3f> e(x.begin(), x.end());
    for (Vec3f& p : e) p -= joint;
    return MeshVolume(e, tri);
  };
  EXPECT_NEAR(cone(rig.rest_positions, simplified) / cone(rig.rest_positions, full), 1.0, 1e-3);
  // The same border: the edges with one triangle.
  auto border = [](const std::vector<std::uint32_t>& tri) {
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
    for (std::size_t t = 0; t < tri.size(); t += 3)
      for (std::size_t k = 0; k < 3; ++k) {
        const std::uint32_t a = tri[t + k], b = tri[t + (k + 1) % 3];
        ++edges[{std::min(a, b), std::max(a, b)}];
      }
    std::set<std::pair<std::uint32_t, std::uint32_t>> once;
    for (const auto& [e, n] : edges)
      if (n == 1) once.insert(e);
    return once;
  };
  const auto full_border = border(full);
  EXPECT_FALSE(full_border.empty());
  EXPECT_EQ(border(simplified), full_border);
  const double rest_volume = MeshVolume(rig.rest_positions, rig.triangles);
  for (float degrees : {45.0f, 90.0f, 135.0f}) {
    SCOPED_TRACE(degrees);
    std::vector<Transform> locals = Rest(scene);
    locals[1].rotation = AboutZ(degrees);
    const Posed with = Evaluate(rig, locals, serial), without = Evaluate(lattice, locals, serial);
    // Posed by the lattice alone (folds and all), the copy's cone volume is the full surface's to 3e-3.
    EXPECT_NEAR(cone(without.positions, simplified) / cone(without.positions, full), 1.0, 3e-3);
    const double kept = MeshVolume(with.positions, rig.triangles) / rest_volume;
    const double lost = MeshVolume(without.positions, lattice.triangles) / rest_volume;
    EXPECT_NEAR(kept, 1.0, 0.005);
    EXPECT_LT(std::abs(kept - 1.0), 0.5 * std::abs(lost - 1.0));
  }
  for (float degrees : {90.0f, 180.0f}) {  // twists
    SCOPED_TRACE(degrees);
    std::vector<Transform> locals = Rest(scene);
    locals[1].rotation = AboutX(degrees);
    const Posed without = Evaluate(lattice, locals, serial);
    EXPECT_NEAR(cone(without.positions, simplified) / cone(without.positions, full), 1.0, 3e-3);
    EXPECT_NEAR(MeshVolume(Evaluate(rig, locals, serial).positions, rig.triangles) / rest_volume, 1.0, 0.005);
  }
}

TEST(Rig, ContactAndVolumeMoveTheSkinContinuouslyWithTheBend) {
  // Sweeping the bend in small steps, no vertex may jump: each step moves every vertex by at most
  // a few times what the lattice alone moves it (its gates and the volume step are continuous).
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  const auto [rig, lattice] = ElbowLatticeWithAndWithoutContact(arm, scene, 1.5f);
  std::vector<Vec3f> last, last_plain;
  float worst = 0.0f;
  for (float degrees = 0.0f; degrees <= 150.0f; degrees += 0.5f) {
    std::vector<Transform> locals = Rest(scene);
    locals[1].rotation = AboutZ(degrees);
    const Posed p = Evaluate(rig, locals, serial), q = Evaluate(lattice, locals, serial);
    if (!last.empty()) {
      float step = 0.0f, step_plain = 0.0f;
      for (std::size_t v = 0; v < p.positions.size(); ++v) {
        step = std::max(step, (p.positions[v] - last[v]).norm());
        step_plain = std::max(step_plain, (q.positions[v] - last_plain[v]).norm());
      }
      worst = std::max(worst, step / step_plain);
    }
    last = p.positions;
    last_plain = q.positions;
  }
  EXPECT_LT(worst, 4.0f);
  EXPECT_GT(worst, 0.0f);
}

}  // namespace
}  // namespace exo::rig

namespace exo::rig {
namespace {

bool SameFfdTable(const core::FfdBinding& a, const core::FfdBinding& b) {
  return a.s == b.s && a.t == b.t && a.u == b.u && a.cell == b.cell && a.order == b.order && a.output_count == b.output_count;
}

bool SameCageTable(const core::CageTable& a, const core::CageTable& b) {
  return a.rest_cage_points == b.rest_cage_points && a.rest_points == b.rest_points && a.dense == b.dense && a.weights == b.weights &&
         a.row_offsets == b.row_offsets && a.columns == b.columns && a.region_rank == b.region_rank &&
         a.region_offsets == b.region_offsets && a.affine_fit == b.affine_fit && a.region_quantized == b.region_quantized &&
         a.region_quantized_offsets == b.region_quantized_offsets && a.quantized == b.quantized;
}

// Every table and the skin at a bent pose of `a` equal to `b`'s, bit for bit.
void ExpectSameRig(const Rig& a, const Rig& b, const Scene& scene) {
  ASSERT_EQ(a.layers.size(), b.layers.size());
  for (std::size_t l = 0; l < a.layers.size(); ++l) {
    SCOPED_TRACE(a.layers[l].name);
    EXPECT_EQ(a.layers[l].output_offset, b.layers[l].output_offset);
    ASSERT_EQ(!a.layers[l].ffd, !b.layers[l].ffd);
    ASSERT_EQ(!a.layers[l].cage, !b.layers[l].cage);
    if (a.layers[l].ffd) {
      EXPECT_TRUE(SameFfdTable(*a.layers[l].ffd, *b.layers[l].ffd));
    }
    if (a.layers[l].cage) {
      EXPECT_TRUE(SameCageTable(*a.layers[l].cage, *b.layers[l].cage));
    }
  }
  EXPECT_EQ(a.blend.vertices, b.blend.vertices);
  EXPECT_EQ(a.blend.slots, b.blend.slots);
  EXPECT_EQ(a.blend.weights, b.blend.weights);
  EXPECT_EQ(a.point_rest, b.point_rest);
  core::SerialRunner serial;
  std::vector<Transform> locals = Rest(scene);
  locals[1].rotation = AboutZ(70);
  locals[2].rotation = AboutZ(-40) * AboutX(20);
  const Posed pa = Evaluate(a, locals, serial), pb = Evaluate(b, locals, serial);
  EXPECT_EQ(pa.positions, pb.positions);
  EXPECT_EQ(pa.normals, pb.normals);
}

TEST(RigBuild, ARebuildReusesTheLayersWhoseBindingInputsDidNotChangeAndRebindsTheOthers) {
  const TubeArm arm;
  const Scene scene = MakeTubeArmScene(arm);
  core::SerialRunner serial;
  RigDefinition def;
  def.layers.push_back(TubeJointLattice(arm, "elbow", arm.elbow));
  def.layers.push_back(TubeJointLattice(arm, "wrist", arm.wrist));
  LayerDef cage;
  cage.name = "upper_cage";
  cage.kind = LayerDefKind::kCage;
  cage.cage = BoxCage(Eigen::Vector3f(1.0f, -0.7f, -0.7f), Eigen::Vector3f(2.6f, 0.7f, 0.7f));
  cage.cage_level = 1;
  cage.margin = 0.05;
  def.layers.push_back(cage);
  LayerDef chain;
  chain.name = "chain";
  chain.kind = LayerDefKind::kPolyline;
  chain.chain = {"elbow", "wrist", "hand_end"};
  chain.polyline_radius = 2.0;
  def.layers.push_back(chain);
  RigBuildSummary s0;
  const Rig first = BuildRig(scene, def, {}, serial, &s0);
  ASSERT_EQ(s0.layers.size(), 4u);
  for (const RigLayerSummary& l : s0.layers) EXPECT_FALSE(l.reused) << l.name;
  RigBuildOptions again;
  again.previous = &first;

  // A parameter edit (muscles, secondary motion, rest point offsets, attachments' ramp): every
  // layer reused, the cage and polyline tables shared, the rig what a fresh bind gives.
  {
    RigDefinition d = def;
    d.layers[0].secondary.frequency = 3.0;
    d.layers[0].blend_start = 0.3;
    d.layers[2].point_offsets.assign(8, Eigen::Vector3d(0.0, 0.05, 0.0));
    RigBuildSummary s;
    const Rig r = BuildRig(scene, d, again, serial, &s);
    for (const RigLayerSummary& l : s.layers) EXPECT_TRUE(l.reused) << l.name;
    EXPECT_EQ(r.layers[2].cage.get(), first.layers[2].cage.get());
    EXPECT_EQ(r.layers[3].polyline.get(), first.layers[3].polyline.get());
    ExpectSameRig(r, BuildRig(scene, d, {}, serial), scene);
  }
  // A resolution edit of the elbow lattice: only it rebinds; the wrist lattice's table is the
  // first build's (its β and slots did not move), and the rig is a fresh bind's bit for bit.
  {
    RigDefinition d = def;
    d.layers[0].lattice.divisions = {3, 3, 8};
    RigBuildSummary s;
    const Rig r = BuildRig(scene, d, again, serial, &s);
    EXPECT_FALSE(s.layers[0].reused);
    EXPECT_TRUE(s.layers[1].reused);
    EXPECT_TRUE(s.layers[2].reused);
    EXPECT_TRUE(s.layers[3].reused);
    EXPECT_TRUE(SameFfdTable(*r.layers[1].ffd, *first.layers[1].ffd));
    EXPECT_FALSE(SameFfdTable(*r.layers[0].ffd, *first.layers[0].ffd));
    EXPECT_EQ(r.layers[2].cage.get(), first.layers[2].cage.get());
    ExpectSameRig(r, BuildRig(scene, d, {}, serial), scene);
  }
  // An extent edit of the elbow lattice (longer: it reaches other vertices, the slots of the
  // layers after it move): the others keep their binding, sent to their new slots.
  {
    RigDefinition d = def;
    d.layers[0] = TubeJointLattice(arm, "elbow", arm.elbow, 2.5f);
    RigBuildSummary s;
    const Rig r = BuildRig(scene, d, again, serial, &s);
    EXPECT_FALSE(s.layers[0].reused);
    EXPECT_TRUE(s.layers[1].reused);
    EXPECT_TRUE(s.layers[2].reused);
    EXPECT_TRUE(s.layers[3].reused);
    EXPECT_NE(r.layer_buffer_size, first.layer_buffer_size);
    ExpectSameRig(r, BuildRig(scene, d, {}, serial), scene);
  }
  // A cage edit rebinds the cage only; a chain edit the chain only.
  {
    RigDefinition d = def;
    d.layers[2].cage_level = 2;
    d.layers[3].polyline_radius = 1.5;
    RigBuildSummary s;
    const Rig r = BuildRig(scene, d, again, serial, &s);
    EXPECT_TRUE(s.layers[0].reused);
    EXPECT_TRUE(s.layers[1].reused);
    EXPECT_FALSE(s.layers[2].reused);
    EXPECT_FALSE(s.layers[3].reused);
    ExpectSameRig(r, BuildRig(scene, d, {}, serial), scene);
  }
  // Another character (a finer skin): nothing is reused.
  {
    TubeArm finer = arm;
    finer.ring_step = 0.04f;
    const Scene other = MakeTubeArmScene(finer);
    RigBuildSummary s;
    (void)BuildRig(other, def, again, serial, &s);
    for (const RigLayerSummary& l : s.layers) EXPECT_FALSE(l.reused) << l.name;
  }
}

}  // namespace
}  // namespace exo::rig
