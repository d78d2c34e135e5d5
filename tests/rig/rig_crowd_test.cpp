// The rig shared by a crowd: instances of one immutable Rig evaluated at the same time on several
// threads, each one bit for bit what a single-threaded evaluation of its pose gives. The rig is
// built by hand from runtime pieces only (a skeleton, a joint lattice bound with core::BindFfd, a
// skin), so this suite runs in the runtime-only configuration, and under ThreadSanitizer there
// (make test-tsan).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <numbers>
#include <string>
#include <thread>
#include <vector>

#include "exo/core/ffd.h"
#include "exo/core/parallel.h"
#include "exo/rig/rig.h"

namespace exo::rig {
namespace {

using core::Vec3f;

constexpr float kPi = std::numbers::pi_v<float>;

float Smoothstep(float x) {
  x = std::clamp(x, 0.0f, 1.0f);
  return x * x * (3.0f - 2.0f * x);
}

// A tube arm along +X (shoulder at 0, elbow at 3, wrist at 5, the hand to 6), skinned with weights
// ramping over ±0.5 across the elbow and the wrist, and a joint lattice (2×2×6, degrees 2, 2, 3)
// around the elbow whose control points blend the upper arm and forearm bones with the chain
// correction on, a muscle driven by the elbow's bend, and secondary motion. Vertices in the middle
// half of the lattice are written by it directly, those towards its ends blended with the skin,
// the others skinned straight into the output; past the wrist, normals are recomputed from the
// deformed one-ring.
Rig MakeElbowRig() {
  constexpr float kElbow = 3.0f, kWrist = 5.0f, kEnd = 6.0f, kRadius = 0.5f, kStep = 0.1f;
  constexpr int kSides = 16;
  Rig rig;
  Skeleton& s = rig.skeleton;
  s.names = {"shoulder", "elbow", "wrist"};
  s.parents = {-1, 0, 1};
  s.rest.resize(3);
  s.rest[1].translation = Eigen::Vector3f(kElbow, 0, 0);
  s.rest[2].translation = Eigen::Vector3f(kWrist - kElbow, 0, 0);
  const float joint_x[3] = {0.0f, kElbow, kWrist};
  for (float x : joint_x) {
    Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
    m(0, 3) = x;
    rig.rest_world_from_joint.push_back(m);
    rig.rest_joint_from_world.push_back(m.inverse());
  }
  rig.skin_joints = {0, 1, 2};
  rig.joint_from_bind = rig.rest_joint_from_world;
  rig.influences = 4;
  rig.skinning = SkinningMethod::kLinear;
  rig.bones = {{0, Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(kElbow, 0, 0)},
               {1, Eigen::Vector3f(kElbow, 0, 0), Eigen::Vector3f(kWrist, 0, 0)}};

  // The skin.
  const int rings = static_cast<int>(std::lround(kEnd / kStep)) + 1;
  const std::size_t V = static_cast<std::size_t>(rings * kSides);
  rig.vertex_count = V;
  std::vector<std::array<float, 3>> weights(V);
  for (int r = 0; r < rings; ++r) {
    const float x = static_cast<float>(r) * kStep;
    const float we = std::clamp((x - kElbow + 0.5f), 0.0f, 1.0f), ww = std::clamp((x - kWrist + 0.5f), 0.0f, 1.0f);
    for (int k = 0; k < kSides; ++k) {
      const float t = 2.0f * kPi * static_cast<float>(k) / kSides;
      rig.rest_positions.emplace_back(x, kRadius * std::cos(t), kRadius * std::sin(t));
      rig.rest_normals.emplace_back(0.0f, std::cos(t), std::sin(t));
      weights[rig.rest_positions.size() - 1] = {1 - we, we * (1 - ww), ww};
    }
  }
  for (int r = 0; r + 1 < rings; ++r)
    for (int k = 0; k < kSides; ++k) {
      const std::uint32_t a = static_cast<std::uint32_t>(r * kSides + k),
                          b = static_cast<std::uint32_t>(r * kSides + (k + 1) % kSides);
      rig.triangles.insert(rig.triangles.end(), {a, b, b + kSides, a, b + kSides, a + kSides});
    }

  // The joint lattice: S = +Y, T = +Z, U = +X.
  core::FfdLattice lattice;
  lattice.origin = Eigen::Vector3f(kElbow - 0.75f, -0.55f, -0.55f);
  lattice.axes = Eigen::Matrix3f::Zero();
  lattice.axes(1, 0) = 1.1f;
  lattice.axes(2, 1) = 1.1f;
  lattice.axes(0, 2) = 1.5f;
  lattice.divisions = {2, 2, 6};
  lattice.basis = core::FfdBasis::kBSpline;
  lattice.degree = {2, 2, 3};
  const std::vector<Vec3f> points = lattice.RestControlPoints();
  RigLayer layer;
  layer.name = "elbow_lattice";
  layer.kind = LayerKind::kLattice;
  layer.point_begin = 0;
  layer.point_end = static_cast<std::uint32_t>(points.size());
  layer.secondary = MakeSecondary(3.0f, 0.4f);
  rig.attach_offsets.push_back(0);
  for (int i = 0; i <= 2; ++i)
    for (int j = 0; j <= 2; ++j)
      for (int k = 0; k <= 6; ++k) {
        const Vec3f p = points[static_cast<std::size_t>(lattice.Index(i, j, k))];
        rig.point_rest.push_back(p);
        const float w = Smoothstep((static_cast<float>(lattice.RestParameter(2, k)) - 0.3f) / 0.4f);
        for (std::uint16_t bone : {std::uint16_t{0}, std::uint16_t{1}}) {
          const float a = bone == 0 ? 1.0f - w : w;
          if (a <= 0.0f) continue;
          const RigBone& b = rig.bones[bone];
          const Vec3f ab = b.rest_tail - b.rest_head;
          const float t = std::clamp((p - b.rest_head).dot(ab) / ab.squaredNorm(), 0.0f, 1.0f);
          rig.attach_bone.push_back(bone);
          rig.attach_weight.push_back(a);
          rig.point_rest_distance.push_back((p - (b.rest_head + t * ab)).norm());
        }
        rig.attach_offsets.push_back(static_cast<std::uint32_t>(rig.attach_bone.size()));
        rig.point_correction.push_back(1.0f);
      }
  // A bulge on the inner side (+S) driven by the elbow's bend.
  Driver driver;
  driver.joint = 1;
  driver.bone_axis = Eigen::Vector3f::UnitX();
  driver.curve.x = {0.0f, kPi / 2};
  driver.curve.y = {0.0f, 1.0f};
  driver.curve.ComputeSlopes();
  rig.drivers.push_back(driver);
  RigMuscle muscle;
  muscle.name = "bicep";
  muscle.value = 0.2f;
  muscle.driver = 0;
  muscle.basis_offset = 0;
  rig.muscles.push_back(muscle);
  layer.muscle_begin = 0;
  layer.muscle_end = 1;
  for (const Vec3f& p : points) {
    const float inner = std::max(0.0f, (p.y() + 0.55f) / 1.1f * 2.0f - 1.0f);
    const float u = (p.x() - lattice.origin.x()) / 1.5f;
    rig.muscle_basis.push_back(inner * std::pow(std::sin(kPi * u), 2.0f) * 0.55f * Vec3f::UnitY());
  }

  // Who writes what: β from the lattice's ends, 1 over its middle half.
  std::vector<float> beta(V, 0.0f);
  for (std::size_t v = 0; v < V; ++v) {
    const float u = (rig.rest_positions[v].x() - lattice.origin.x()) / 1.5f;
    if (u > 0.0f && u < 1.0f) beta[v] = Smoothstep(std::min(u, 1.0f - u) / 0.25f);
  }
  std::vector<std::int32_t> skin_slot(V, -1);
  auto skin = [&](std::size_t v) {
    rig.skin_vertices.push_back(static_cast<std::uint32_t>(v));
    rig.skin_bind_positions.push_back(rig.rest_positions[v]);
    rig.skin_bind_normals.push_back(rig.rest_normals[v]);
    for (std::size_t c = 0; c < 4; ++c) {
      rig.skin_indices.push_back(static_cast<std::uint16_t>(c < 3 ? c : 0));
      rig.skin_weights.push_back(c < 3 ? weights[v][c] : 0.0f);
    }
  };
  // The vertices no layer reaches: the upper arm's in order (a run, skinned in place), the
  // forearm's and hand's in reverse (scattered, through the skinning stage's stack buffer).
  for (std::size_t v = 0; v < V; ++v)
    if (beta[v] <= 0.0f && rig.rest_positions[v].x() < kElbow) skin(v);
  for (std::size_t v = V; v-- > 0;)
    if (beta[v] <= 0.0f && rig.rest_positions[v].x() > kElbow) skin(v);
  rig.skin_direct_count = rig.skin_vertices.size();
  std::vector<std::uint32_t> slot(V, 0);
  std::vector<Vec3f> bound;
  std::vector<std::uint32_t> target;
  for (std::size_t v = 0; v < V; ++v) {
    if (beta[v] <= 0.0f) continue;
    if (beta[v] < 1.0f) {
      skin_slot[v] = static_cast<std::int32_t>(rig.skin_vertices.size() - rig.skin_direct_count);
      skin(v);
      slot[v] = static_cast<std::uint32_t>(rig.layer_buffer_size++);
    }
    bound.push_back(rig.rest_positions[v]);
    target.push_back(beta[v] < 1.0f ? static_cast<std::uint32_t>(V + slot[v]) : static_cast<std::uint32_t>(v));
  }
  const std::size_t E = V + rig.layer_buffer_size;
  core::FfdBinding binding = core::BindFfd(lattice, bound);
  if (binding.order.empty())
    for (std::size_t i = 0; i < binding.size(); ++i) binding.order.push_back(static_cast<std::uint32_t>(i));
  for (std::uint32_t& o : binding.order) o = target[o];
  binding.output_count = E;
  layer.ffd = std::make_shared<const core::FfdBinding>(std::move(binding));
  rig.layers.push_back(std::move(layer));
  rig.blend.offsets.push_back(0);
  rig.rest_normal_buffer.assign(rig.rest_normals.begin(), rig.rest_normals.end());
  rig.rest_normal_buffer.resize(E);
  for (std::size_t v = 0; v < V; ++v) {
    if (!(beta[v] > 0.0f && beta[v] < 1.0f)) continue;
    rig.blend.vertices.push_back(static_cast<std::uint32_t>(v));
    rig.blend.slots.push_back(slot[v]);
    rig.blend.weights.push_back(beta[v]);
    rig.blend.offsets.push_back(static_cast<std::uint32_t>(rig.blend.slots.size()));
    rig.blend.skin_slot.push_back(skin_slot[v]);
    rig.rest_normal_buffer[V + slot[v]] = rig.rest_normals[v];
  }
  // Normals recomputed from the deformed one-ring past the wrist (as a cage or polyline layer's
  // vertices would be).
  rig.recompute_offsets.push_back(0);
  for (std::size_t v = 0; v < V; ++v) {
    if (rig.rest_positions[v].x() < kWrist + 0.5f) continue;
    rig.recompute_vertices.push_back(static_cast<std::uint32_t>(v));
    for (std::size_t f = 0; f < rig.triangles.size() / 3; ++f)
      for (int c = 0; c < 3; ++c)
        if (rig.triangles[3 * f + static_cast<std::size_t>(c)] == v) rig.recompute_triangles.push_back(static_cast<std::uint32_t>(f));
    rig.recompute_offsets.push_back(static_cast<std::uint32_t>(rig.recompute_triangles.size()));
  }
  return rig;
}

// Instance i's pose at frame f: the elbow bent and twisted, the shoulder and wrist turned.
void Pose(std::size_t i, int f, std::vector<Transform>& locals) {
  const float a = static_cast<float>(i) * 13.0f + static_cast<float>(f) * 7.0f;
  locals[0].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(a * 0.2f * kPi / 180, Eigen::Vector3f::UnitY()));
  locals[1].rotation = Eigen::Quaternionf(Eigen::AngleAxisf((20 + a) * kPi / 180, Eigen::Vector3f::UnitZ())) *
                       Eigen::Quaternionf(Eigen::AngleAxisf(0.3f * a * kPi / 180, Eigen::Vector3f::UnitX()));
  locals[2].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(-0.5f * a * kPi / 180, Eigen::Vector3f::UnitZ()));
}

constexpr int kFrames = 6;

struct Frames {
  std::vector<std::vector<Vec3f>> positions, normals;
};

// kFrames frames of instance i at 60 fps (secondary motion on), every frame's result kept.
void Animate(const Rig& rig, std::size_t i, RigInstance& in, core::TaskRunner& runner, Frames& out) {
  for (int f = 0; f < kFrames; ++f) {
    Pose(i, f, in.locals);
    ASSERT_TRUE(EvaluateRig(rig, in, 1.0 / 60, runner));
    out.positions[static_cast<std::size_t>(f)].assign(in.positions().begin(), in.positions().end());
    out.normals[static_cast<std::size_t>(f)].assign(in.normals().begin(), in.normals().end());
  }
}

TEST(RigCrowd, TheHandBuiltRigIsValidAndBendsTheElbow) {
  const Rig rig = MakeElbowRig();
  std::string why;
  ASSERT_TRUE(rig.IsValid(&why)) << why;
  ASSERT_FALSE(rig.blend.vertices.empty());
  ASSERT_GT(rig.skin_direct_count, 0u);
  core::SerialRunner serial;
  RigInstance in;
  in.Resize(rig);
  ASSERT_TRUE(EvaluateRig(rig, in, 0.0, serial));
  for (std::size_t v = 0; v < rig.vertex_count; ++v) EXPECT_LT((in.positions()[v] - rig.rest_positions[v]).norm(), 1e-5f);
  Pose(3, 2, in.locals);
  ASSERT_TRUE(EvaluateRig(rig, in, 0.0, serial));
  float moved = 0.0f;
  for (std::size_t v = 0; v < rig.vertex_count; ++v) {
    ASSERT_TRUE(in.positions()[v].allFinite());
    moved = std::max(moved, (in.positions()[v] - rig.rest_positions[v]).norm());
  }
  EXPECT_GT(moved, 0.5f);
  // The recomputed normals: the area-weighted normals of the posed one-ring.
  ASSERT_FALSE(rig.recompute_vertices.empty());
  const std::span<const Vec3f> x = in.positions();
  for (std::size_t i = 0; i < rig.recompute_vertices.size(); ++i) {
    Vec3f n = Vec3f::Zero();
    for (std::uint32_t f = rig.recompute_offsets[i]; f < rig.recompute_offsets[i + 1]; ++f) {
      const std::uint32_t* t = &rig.triangles[3 * static_cast<std::size_t>(rig.recompute_triangles[f])];
      n += (x[t[1]] - x[t[0]]).cross(x[t[2]] - x[t[0]]);
    }
    EXPECT_LT((in.normals()[rig.recompute_vertices[i]] - n.normalized()).norm(), 1e-5f) << "vertex " << rig.recompute_vertices[i];
  }
}

// Instances sharing the rig, on std::threads at once (half of them through one shared ThreadPool,
// whose calls from several threads are serialised, half inline), equal the same instances
// evaluated one after the other on one thread, frame by frame. Under ThreadSanitizer this is the
// check that a frame writes nothing shared.
TEST(RigCrowd, InstancesOnManyThreadsEqualOneThreadBitForBit) {
  const Rig rig = MakeElbowRig();
  ASSERT_TRUE(rig.IsValid(nullptr));
  constexpr std::size_t kInstances = 8;
  auto sized = [] {
    Frames f;
    f.positions.resize(kFrames);
    f.normals.resize(kFrames);
    return f;
  };
  std::vector<Frames> expected(kInstances, sized()), got(kInstances, sized());
  core::SerialRunner serial;
  for (std::size_t i = 0; i < kInstances; ++i) {
    RigInstance in;
    in.Resize(rig);
    Animate(rig, i, in, serial, expected[i]);
  }
  std::vector<RigInstance> crowd(kInstances);
  for (RigInstance& in : crowd) in.Resize(rig);
  core::ThreadPool pool(2);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < kInstances; ++i)
    threads.emplace_back([&, i] {
      core::SerialRunner inline_runner;
      core::TaskRunner& runner = i % 2 ? static_cast<core::TaskRunner&>(pool) : inline_runner;
      Animate(rig, i, crowd[i], runner, got[i]);
    });
  for (std::thread& t : threads) t.join();
  for (std::size_t i = 0; i < kInstances; ++i)
    for (int f = 0; f < kFrames; ++f) {
      const std::size_t fi = static_cast<std::size_t>(f);
      EXPECT_EQ(got[i].positions[fi], expected[i].positions[fi]) << "instance " << i << " frame " << f;
      EXPECT_EQ(got[i].normals[fi], expected[i].normals[fi]) << "instance " << i << " frame " << f;
    }
  // The instances differ from each other (the comparison above is not of one shape).
  EXPECT_NE(expected[0].positions.back(), expected[1].positions.back());
}

}  // namespace
}  // namespace exo::rig
