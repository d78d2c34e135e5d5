// LBS and DQS jobs: validity (with reasons), the reference formula, LBS = DQS for one influence,
// DQS rigidity, antipodality, scale handling, normals, tangents, determinism under any split,
// strided (interleaved) buffers bit for bit like packed ones, and no allocation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <string>

#include "exo/core/cpu.h"
#include "exo/core/job.h"
#include "exo/rig/skeleton.h"
#include "exo/rig/skinning.h"
#include "../../rig/src/dqs_kernel.h"        // internal: the portable DQS kernel
#include "../../rig/src/skinning_kernels.h"  // internal: the SIMD kernels, to compare them
#include "alloc_counter.h"
#include "test_util.h"

namespace exo::rig {
namespace {

Eigen::Matrix4f RandomRigid(std::mt19937& rng) {
  std::uniform_real_distribution<float> u(-1, 1);
  Transform t;
  t.rotation = Eigen::Quaternionf(Eigen::Vector4f(u(rng), u(rng), u(rng), u(rng)).normalized());
  t.translation = Eigen::Vector3f(u(rng), u(rng), u(rng)) * 2.0f;
  return t.Matrix();
}

struct Fixture {
  int k = 4;
  std::size_t n = 1000;
  std::vector<Eigen::Matrix4f> mats;
  std::vector<DualQuatJoint> dqs;
  std::vector<std::uint16_t> joints;
  std::vector<float> weights;
  std::vector<Vec3f> pos, nrm, out_p, out_n;
  std::vector<Vec4f> tan, out_t;

  Fixture(int influences, std::size_t vertices, int joint_count, std::uint32_t seed, bool rigid = true)
      : k(influences), n(vertices) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1, 1), w01(0, 1);
    for (int j = 0; j < joint_count; ++j) {
      Eigen::Matrix4f m = RandomRigid(rng);
      if (!rigid) m.topLeftCorner<3, 3>() *= Eigen::Vector3f(1.0f + 0.5f * w01(rng), 1.0f, 0.7f).asDiagonal();
      mats.push_back(m);
    }
    for (std::size_t v = 0; v < n; ++v) {
      float sum = 0;
      for (int i = 0; i < k; ++i) {
        joints.push_back(static_cast<std::uint16_t>(rng() % static_cast<std::uint32_t>(joint_count)));
        weights.push_back(w01(rng));
        sum += weights.back();
      }
      for (int i = 0; i < k; ++i) weights[weights.size() - 1 - static_cast<std::size_t>(i)] /= sum;
      pos.emplace_back(u(rng), u(rng), u(rng));
      nrm.push_back(Vec3f(u(rng), u(rng), u(rng)).normalized());
      const Vec3f t = nrm.back().cross(Vec3f(u(rng), u(rng), u(rng))).normalized();
      tan.emplace_back(t.x(), t.y(), t.z(), v % 3 ? 1.0f : -1.0f);
    }
    dqs.resize(mats.size());
    ToDualQuatJoints(mats, dqs);
    out_p.resize(n);
    out_n.resize(n);
    out_t.resize(n);
  }
  /// Every output set to NaN, so a value the job does not write shows.
  void ResetOutputs() {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::fill(out_p.begin(), out_p.end(), Vec3f::Constant(nan));
    std::fill(out_n.begin(), out_n.end(), Vec3f::Constant(nan));
    std::fill(out_t.begin(), out_t.end(), Vec4f::Constant(nan));
  }
  /// The job with tangents too.
  SkinningJob JobWithTangents(SkinningMethod m) {
    SkinningJob j = Job(m);
    j.in_tangents = tan;
    j.out_tangents = out_t;
    return j;
  }
  SkinningJob Job(SkinningMethod m) {
    SkinningJob j;
    j.method = m;
    j.world_from_bind = mats;
    j.dual_quats = dqs;
    j.influences = k;
    j.joints = joints;
    j.weights = weights;
    j.in_positions = pos;
    j.out_positions = out_p;
    j.in_normals = nrm;
    j.out_normals = out_n;
    return j;
  }
};

TEST(Skinning, ValidateRejectsWrongInputsWithAReason) {
  Fixture f(4, 10, 3, 1);
  const SkinningJob j = f.JobWithTangents(SkinningMethod::kLinear);
  const char* reason = "untouched";
  EXPECT_TRUE(j.Validate(&reason));
  EXPECT_STREQ(reason, "untouched");
  std::vector<Vec3f> wide(30);  // for strided and overlapping spans
  struct Case {
    const char* field;  // the reason starts with it
    void (*spoil)(SkinningJob&, std::vector<Vec3f>&);
  };
  const Case cases[] = {
      {"influences", [](SkinningJob& b, std::vector<Vec3f>&) { b.influences = 9; }},
      {"influences", [](SkinningJob& b, std::vector<Vec3f>&) { b.influences = 0; }},
      {"out_positions", [](SkinningJob& b, std::vector<Vec3f>&) { b.out_positions = b.out_positions.subspan(0, 5); }},
      {"joints", [](SkinningJob& b, std::vector<Vec3f>&) { b.joints = b.joints.first(39); }},
      {"weights", [](SkinningJob& b, std::vector<Vec3f>&) { b.weights = b.weights.first(39); }},
      {"world_from_bind", [](SkinningJob& b, std::vector<Vec3f>&) { b.world_from_bind = {}; }},
      {"dual_quats",
       [](SkinningJob& b, std::vector<Vec3f>&) {
         b.method = SkinningMethod::kDualQuaternion;
         b.dual_quats = {};
       }},
      {"in_normals, out_normals", [](SkinningJob& b, std::vector<Vec3f>&) { b.out_normals = {}; }},
      {"in_tangents, out_tangents", [](SkinningJob& b, std::vector<Vec3f>&) { b.in_tangents = {}; }},
      {"begin, end", [](SkinningJob& b, std::vector<Vec3f>&) { b.end = 11; }},
      {"begin, end", [](SkinningJob& b, std::vector<Vec3f>&) { b = b.Slice(6, 5); }},
      {"in_positions",
       [](SkinningJob& b, std::vector<Vec3f>& w) { b.in_positions = core::StridedSpan<const Vec3f>(w.data(), 10, 8); }},
      {"out_positions",
       [](SkinningJob& b, std::vector<Vec3f>& w) { b.out_positions = core::StridedSpan<Vec3f>(w.data(), 10, 14); }},
      {"in_normals, out_normals",
       [](SkinningJob& b, std::vector<Vec3f>& w) { b.in_normals = core::StridedSpan<const Vec3f>(w.data(), 10, 6); }},
      {"in_tangents, out_tangents",
       [](SkinningJob& b, std::vector<Vec3f>& w) {
         b.out_tangents = core::StridedSpan<Vec4f>(reinterpret_cast<Vec4f*>(w.data()), 10, 12);
       }},
      {"out_positions",  // in place is not allowed
       [](SkinningJob& b, std::vector<Vec3f>& w) {
         b.in_positions = std::span<const Vec3f>(w).first(10);
         b.out_positions = std::span<Vec3f>(w).subspan(5, 10);
       }},
      {"out_normals",
       [](SkinningJob& b, std::vector<Vec3f>&) { b.out_normals = std::span<Vec3f>(const_cast<Vec3f*>(b.in_positions.data()), 10); }},
      {"out_tangents",
       [](SkinningJob& b, std::vector<Vec3f>&) {
         b.out_tangents = std::span<Vec4f>(const_cast<Vec4f*>(b.in_tangents.data()), 10);
       }},
      {"out_positions, out_normals, out_tangents",
       [](SkinningJob& b, std::vector<Vec3f>&) { b.out_normals = std::span<Vec3f>(b.out_positions.data(), 10); }},
  };
  for (const Case& c : cases) {
    SkinningJob bad = j;
    c.spoil(bad, wide);
    reason = nullptr;
    EXPECT_FALSE(bad.Validate(&reason)) << c.field;
    ASSERT_NE(reason, nullptr) << c.field;
    EXPECT_EQ(std::string(reason).rfind(c.field, 0), 0u) << "reason \"" << reason << "\" for " << c.field;
    EXPECT_FALSE(bad.Validate());  // also without a reason pointer
    f.ResetOutputs();
    EXPECT_FALSE(bad.Run());
    for (const Vec3f& p : f.out_p) ASSERT_TRUE(std::isnan(p.x())) << "an invalid job wrote its output";
    core::SerialRunner serial;
    reason = nullptr;
    EXPECT_FALSE(core::RunParallel(bad, serial, &reason));
    EXPECT_NE(reason, nullptr);
  }
}

TEST(Skinning, LbsMatchesTheFormula) {
  for (int k : {1, 3, 4, 8}) {
    Fixture f(k, 257, 7, 2 + static_cast<std::uint32_t>(k), false);
    ASSERT_TRUE(f.Job(SkinningMethod::kLinear).Run());
    for (std::size_t v = 0; v < f.n; ++v) {
      const std::size_t kk = static_cast<std::size_t>(k);
      Eigen::Matrix4d a = Eigen::Matrix4d::Zero();
      for (std::size_t i = 0; i < kk; ++i) a += double(f.weights[v * kk + i]) * f.mats[f.joints[v * kk + i]].cast<double>();
      const Eigen::Vector3d p = a.topLeftCorner<3, 3>() * f.pos[v].cast<double>() + a.topRightCorner<3, 1>();
      EXPECT_LT((f.out_p[v].cast<double>() - p).norm(), 1e-5) << "k=" << k << " v=" << v;
      // n' ∝ cof(A) n = det(A) A^-T n
      const Eigen::Matrix3d l = a.topLeftCorner<3, 3>();
      const Eigen::Vector3d nn = (l.determinant() * l.inverse().transpose() * f.nrm[v].cast<double>()).normalized();
      EXPECT_LT((f.out_n[v].cast<double>() - nn).norm(), 1e-4) << "k=" << k << " v=" << v;
      const Vec3f ref = LinearBlendPoint(f.mats, std::span(f.joints).subspan(v * kk, kk),
                                         std::span(f.weights).subspan(v * kk, kk), f.pos[v]);
      EXPECT_LT((ref - f.out_p[v]).norm(), 1e-5);
    }
  }
}

TEST(Skinning, IdentityPoseReproducesTheRest) {
  Fixture f(4, 100, 5, 3);
  for (auto& m : f.mats) m.setIdentity();
  ToDualQuatJoints(f.mats, f.dqs);
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    f.ResetOutputs();  // each method writes its own outputs (NaN fails the checks below)
    ASSERT_TRUE(f.Job(m).Run());
    for (std::size_t v = 0; v < f.n; ++v) {
      EXPECT_LT((f.out_p[v] - f.pos[v]).norm(), 1e-6);
      EXPECT_LT((f.out_n[v] - f.nrm[v]).norm(), 1e-5);
    }
  }
}

TEST(Skinning, LbsEqualsDqsForOneJoint) {
  Fixture f(4, 500, 6, 4);
  // Every vertex bound to one joint (weight 1 in a random slot).
  for (std::size_t v = 0; v < f.n; ++v)
    for (std::size_t i = 0; i < 4; ++i) f.weights[v * 4 + i] = (i == v % 4) ? 1.0f : 0.0f;
  std::vector<Vec3f> lbs_p(f.n), lbs_n(f.n);
  SkinningJob lbs = f.Job(SkinningMethod::kLinear);
  lbs.out_positions = lbs_p;
  lbs.out_normals = lbs_n;
  ASSERT_TRUE(lbs.Run());
  ASSERT_TRUE(f.Job(SkinningMethod::kDualQuaternion).Run());
  for (std::size_t v = 0; v < f.n; ++v) {
    EXPECT_LT((lbs_p[v] - f.out_p[v]).norm(), 2e-5) << v;
    EXPECT_LT((lbs_n[v] - f.out_n[v]).norm(), 2e-5) << v;
  }
}

TEST(Skinning, DqsIsRigidAroundASingleJoint) {
  // A vertex on one joint keeps its distance to that joint's origin (here the joint sits at c in
  // bind space and moves rigidly); also with two joints whose transforms are the same up to sign.
  std::mt19937 rng(5);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Matrix4f m = RandomRigid(rng);
    std::vector<Eigen::Matrix4f> mats = {m};
    std::vector<DualQuatJoint> dq(1);
    ToDualQuatJoints(mats, dq);
    std::vector<std::uint16_t> joints = {0};
    std::vector<float> weights = {1.0f};
    std::uniform_real_distribution<float> u(-3, 3);
    const Vec3f c(u(rng), u(rng), u(rng));
    std::vector<Vec3f> in = {Vec3f(u(rng), u(rng), u(rng))}, out(1);
    SkinningJob j;
    j.method = SkinningMethod::kDualQuaternion;
    j.dual_quats = dq;
    j.influences = 1;
    j.joints = joints;
    j.weights = weights;
    j.in_positions = in;
    j.out_positions = out;
    ASSERT_TRUE(j.Run());
    const Vec3f c_world = m.topLeftCorner<3, 3>() * c + m.topRightCorner<3, 1>();
    EXPECT_NEAR((out[0] - c_world).norm(), (in[0] - c).norm(), 1e-4);
  }
}

TEST(Skinning, DqsBlendIsRigidAndAntipodalSafe) {
  // Two joints rotating about the same point by 30° and 50°: DQS gives the 40° rotation for
  // equal weights (distances to the centre kept), whatever the sign of either quaternion.
  const Vec3f centre(1, 2, 3);
  auto about = [&](float deg) {
    Transform r;
    r.rotation = Eigen::AngleAxisf(deg * static_cast<float>(M_PI) / 180, Vec3f::UnitZ());
    Eigen::Matrix4f to = Eigen::Matrix4f::Identity(), back = Eigen::Matrix4f::Identity();
    to.topRightCorner<3, 1>() = centre;
    back.topRightCorner<3, 1>() = -centre;
    return Eigen::Matrix4f(to * r.Matrix() * back);
  };
  std::vector<Eigen::Matrix4f> mats = {about(30), about(50)};
  std::vector<DualQuatJoint> dq(2);
  ToDualQuatJoints(mats, dq);
  std::vector<std::uint16_t> joints = {0, 1};
  std::vector<float> weights = {0.5f, 0.5f};
  std::vector<Vec3f> in = {Vec3f(3, 2, 3)}, out(1), out_flipped(1);
  SkinningJob j;
  j.method = SkinningMethod::kDualQuaternion;
  j.dual_quats = dq;
  j.influences = 2;
  j.joints = joints;
  j.weights = weights;
  j.in_positions = in;
  j.out_positions = out;
  ASSERT_TRUE(j.Run());
  const Vec3f expected = centre + Eigen::AngleAxisf(40 * static_cast<float>(M_PI) / 180, Vec3f::UnitZ()) * Vec3f(2, 0, 0);
  EXPECT_LT((out[0] - expected).norm(), 1e-5);
  dq[1].real.coeffs() *= -1;
  dq[1].dual.coeffs() *= -1;
  j.out_positions = out_flipped;
  ASSERT_TRUE(j.Run());
  EXPECT_LT((out_flipped[0] - expected).norm(), 1e-5);
  // LBS shrinks the same vertex towards the centre (candy wrapper): the difference DQS fixes.
  j.method = SkinningMethod::kLinear;
  j.world_from_bind = mats;
  ASSERT_TRUE(j.Run());
  EXPECT_LT((out_flipped[0] - centre).norm(), 2.0f - 1e-3f);
}

TEST(Skinning, DqsWithScaleBlendsTheStretchLinearly) {
  // Both joints scale uniformly by 2 about the origin and rotate differently: the result is the
  // DQS rotation of 2·v.
  auto m = [](float deg) {
    Transform t;
    t.rotation = Eigen::AngleAxisf(deg * static_cast<float>(M_PI) / 180, Vec3f::UnitY());
    t.scale = Vec3f::Constant(2);
    return t.Matrix();
  };
  std::vector<Eigen::Matrix4f> mats = {m(0), m(60)};
  std::vector<DualQuatJoint> dq(2);
  ToDualQuatJoints(mats, dq);
  EXPECT_FALSE(dq[0].rigid);
  EXPECT_TRUE(dq[0].stretch.isApprox(2 * Eigen::Matrix3f::Identity(), 1e-5f));
  std::vector<std::uint16_t> joints = {0, 1};
  std::vector<float> weights = {0.5f, 0.5f};
  std::vector<Vec3f> in = {Vec3f(1, 0, 0)}, out(1);
  SkinningJob j;
  j.method = SkinningMethod::kDualQuaternion;
  j.dual_quats = dq;
  j.influences = 2;
  j.joints = joints;
  j.weights = weights;
  j.in_positions = in;
  j.out_positions = out;
  ASSERT_TRUE(j.Run());
  const Vec3f expected = Eigen::AngleAxisf(30 * static_cast<float>(M_PI) / 180, Vec3f::UnitY()) * Vec3f(2, 0, 0);
  EXPECT_LT((out[0] - expected).norm(), 1e-5);
}

TEST(Skinning, TangentsFollowTheJacobianAndKeepW) {
  Fixture f(4, 64, 4, 6, false);
  std::vector<Vec4f> tin(f.n), tout(f.n);
  for (std::size_t v = 0; v < f.n; ++v) tin[v] = Vec4f(f.nrm[v].y(), -f.nrm[v].x(), 0.0f, v % 2 ? 1.0f : -1.0f);
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    // Outputs reset to NaN per method, so the checks see this method's values only.
    f.ResetOutputs();
    std::fill(tout.begin(), tout.end(), Vec4f::Constant(std::numeric_limits<float>::quiet_NaN()));
    SkinningJob j = f.Job(m);
    j.in_tangents = tin;
    j.out_tangents = tout;
    ASSERT_TRUE(j.Run());
    for (std::size_t v = 0; v < f.n; ++v) {
      EXPECT_EQ(tout[v].w(), tin[v].w());
      EXPECT_NEAR(tout[v].head<3>().norm(), tin[v].head<3>().norm() > 0 ? 1.0f : 0.0f, 1e-5);
      // A tangent stays perpendicular to the normal under any linear map (t·n is invariant for
      // t' = A t and n' ∝ A^-T n).
      if (m == SkinningMethod::kLinear) {
        EXPECT_NEAR(tout[v].head<3>().dot(f.out_n[v]), 0.0f, 1e-4) << v;
      }
    }
  }
}

// A job's outputs, read through its own spans.
struct Outputs {
  std::vector<Vec3f> p, n;
  std::vector<Vec4f> t;
};
Outputs Snapshot(const SkinningJob& j) {
  Outputs o;
  for (std::size_t v = 0; v < j.out_positions.size(); ++v) o.p.push_back(j.out_positions[v]);
  for (std::size_t v = 0; v < j.out_normals.size(); ++v) o.n.push_back(j.out_normals[v]);
  for (std::size_t v = 0; v < j.out_tangents.size(); ++v) o.t.push_back(j.out_tangents[v]);
  return o;
}
/// Sets every output of the job to NaN, so a value a run does not write shows.
void ResetOutputs(const SkinningJob& j) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t v = 0; v < j.out_positions.size(); ++v) j.out_positions[v] = Vec3f::Constant(nan);
  for (std::size_t v = 0; v < j.out_normals.size(); ++v) j.out_normals[v] = Vec3f::Constant(nan);
  for (std::size_t v = 0; v < j.out_tangents.size(); ++v) j.out_tangents[v] = Vec4f::Constant(nan);
}

// Runs `job` whole, then as the slices of several partitions and on a pool, resetting the outputs
// before each run, and expects the same bits every time.
void ExpectAnySplitGivesTheSameBits(const SkinningJob& job) {
  ResetOutputs(job);
  ASSERT_TRUE(job.Run());
  const Outputs whole = Snapshot(job);
  ASSERT_FALSE(whole.n.empty()) << "the split check runs normals through the job";
  auto expect_same = [&](const std::string& how) {
    const Outputs o = Snapshot(job);
    for (std::size_t v = 0; v < whole.p.size(); ++v) {
      ASSERT_FALSE(std::isnan(o.p[v].x())) << how << " position " << v << " not written";
      ASSERT_TRUE(test::SameBits(whole.p[v], o.p[v])) << how << " position " << v;
    }
    for (std::size_t v = 0; v < whole.n.size(); ++v) {
      ASSERT_FALSE(std::isnan(o.n[v].x())) << how << " normal " << v << " not written";
      ASSERT_TRUE(test::SameBits(whole.n[v], o.n[v])) << how << " normal " << v;
    }
    for (std::size_t v = 0; v < whole.t.size(); ++v) {
      ASSERT_FALSE(std::isnan(o.t[v].x())) << how << " tangent " << v << " not written";
      ASSERT_TRUE(test::SameBits(whole.t[v], o.t[v])) << how << " tangent " << v;
    }
  };
  const std::size_t n = job.size();
  for (const std::size_t grain : {1u, 7u, 128u, 333u, 5000u}) {
    ResetOutputs(job);
    for (std::size_t b = 0; b < n; b += grain) ASSERT_TRUE(job.Slice(b, std::min(n, b + grain)).Run());
    expect_same("slices of " + std::to_string(grain));
  }
  core::ThreadPool pool(3);
  ResetOutputs(job);
  ASSERT_TRUE(core::RunParallel(job, pool, 333));
  expect_same("pool");
}

TEST(Skinning, AnySplitGivesTheSameBits) {
  for (bool rigid : {true, false})
    for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
      Fixture f(4, 10007, 16, 7, rigid);
      ExpectAnySplitGivesTheSameBits(f.JobWithTangents(m));
      ExpectAnySplitGivesTheSameBits(f.Job(m));  // positions and normals (the LBS kernel's paired path)
    }
}

// An engine's interleaved vertex: the job reads and writes its attributes in place.
struct EngineVertex {
  Vec3f position;
  float uv[2];
  Vec3f normal;
  Vec4f tangent;
  float pad;
};

template <class T>
core::StridedSpan<T> Attribute(std::vector<EngineVertex>& v, T EngineVertex::*member) {
  return core::StridedSpan<T>(&(v[0].*member), v.size(), sizeof(EngineVertex));
}

TEST(Skinning, StridedBuffersGiveThePackedBits) {
  for (bool rigid : {true, false})
    for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion})
      for (const std::size_t n : {1u, 127u, 1001u}) {
        Fixture f(4, n, 9, 70 + static_cast<std::uint32_t>(n), rigid);
        f.ResetOutputs();
        ASSERT_TRUE(f.JobWithTangents(m).Run());  // packed
        std::vector<EngineVertex> in(n), out(n);
        for (std::size_t v = 0; v < n; ++v) {
          in[v] = {f.pos[v], {0.25f, 0.5f}, f.nrm[v], f.tan[v], 7.0f};
          out[v] = {Vec3f::Constant(-1.0f), {3.0f, 4.0f}, Vec3f::Constant(-1.0f), Vec4f::Constant(-1.0f), 5.0f};
        }
        SkinningJob j = f.Job(m);
        j.in_positions = Attribute<Vec3f>(in, &EngineVertex::position);
        j.in_normals = Attribute<Vec3f>(in, &EngineVertex::normal);
        j.in_tangents = Attribute<Vec4f>(in, &EngineVertex::tangent);
        j.out_positions = Attribute<Vec3f>(out, &EngineVertex::position);
        j.out_normals = Attribute<Vec3f>(out, &EngineVertex::normal);
        j.out_tangents = Attribute<Vec4f>(out, &EngineVertex::tangent);
        ASSERT_TRUE(j.Validate());
        ASSERT_TRUE(j.Run());
        for (std::size_t v = 0; v < n; ++v) {
          ASSERT_TRUE(test::SameBits(out[v].position, f.out_p[v])) << n << " " << v;
          ASSERT_TRUE(test::SameBits(out[v].normal, f.out_n[v])) << n << " " << v;
          ASSERT_TRUE(test::SameBits(out[v].tangent, f.out_t[v])) << n << " " << v;
          ASSERT_EQ(out[v].uv[0], 3.0f);  // the other members are left alone
          ASSERT_EQ(out[v].uv[1], 4.0f);
          ASSERT_EQ(out[v].pad, 5.0f);
        }
        // Mixed: packed inputs, strided positions only, and the same under any split.
        std::vector<EngineVertex> out2(n);
        SkinningJob mixed = f.JobWithTangents(m);
        mixed.out_positions = Attribute<Vec3f>(out2, &EngineVertex::position);
        ExpectAnySplitGivesTheSameBits(mixed);
        for (std::size_t v = 0; v < n; ++v) ASSERT_TRUE(test::SameBits(out2[v].position, out[v].position)) << v;
      }
}

TEST(Skinning, RunParallelAllocatesNothing) {
  Fixture f(4, 50000, 16, 9);
  core::ThreadPool pool(4);
  std::vector<EngineVertex> out(f.n);
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    SkinningJob strided = f.JobWithTangents(m);
    strided.out_positions = Attribute<Vec3f>(out, &EngineVertex::position);
    ASSERT_TRUE(core::RunParallel(f.JobWithTangents(m), pool, 1000));  // warm-up
    const test::AllocationCounter count;
    for (int i = 0; i < 20; ++i) {
      ASSERT_TRUE(core::RunParallel(f.JobWithTangents(m), pool, 1000));
      ASSERT_TRUE(core::RunParallel(strided, pool, 1000));
    }
    EXPECT_EQ(count.allocations(), 0u) << ToString(m);
  }
}

TEST(Skinning, OutOfRangeJointsAreClampedNotRead) {
  // Indices at or beyond #J act as joint #J − 1 (exo/rig/skinning.h): every vertex here then
  // follows joint 1 alone (its weights sum to 1), under both methods.
  Fixture f(4, 16, 2, 8);
  for (auto& j : f.joints) j = 40000;
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    f.ResetOutputs();
    EXPECT_TRUE(f.Job(m).Run());
    const Eigen::Matrix4f& g = f.mats[1];
    for (std::size_t v = 0; v < f.n; ++v) {
      const Vec3f expected = g.topLeftCorner<3, 3>() * f.pos[v] + g.topRightCorner<3, 1>();
      EXPECT_LT((f.out_p[v] - expected).norm(), 1e-5) << ToString(m) << " " << v;
      EXPECT_LT((f.out_n[v] - g.topLeftCorner<3, 3>() * f.nrm[v]).norm(), 1e-5) << ToString(m) << " " << v;
    }
  }
}

TEST(LocalToModel, ChainsParentsFirst) {
  Skeleton s;
  s.names = {"a", "b", "c"};
  s.parents = {-1, 0, 1};
  s.rest.resize(3);
  s.rest[0].translation = {1, 0, 0};
  s.rest[1].rotation = Eigen::AngleAxisf(static_cast<float>(M_PI) / 2, Vec3f::UnitZ());
  s.rest[1].translation = {0, 1, 0};
  s.rest[2].translation = {1, 0, 0};
  s.rest[2].scale = {2, 2, 2};
  std::string why;
  ASSERT_TRUE(s.IsValid(&why)) << why;
  std::vector<Eigen::Matrix4f> m(3);
  LocalToModelJob job{&s, s.rest, m};
  ASSERT_TRUE(job.Run());
  // c's origin: a at (1,0,0), b at (1,1,0) turned 90°, c one unit along b's x = world +y.
  EXPECT_LT((m[2].topRightCorner<3, 1>() - Vec3f(1, 2, 0)).norm(), 1e-6);
  EXPECT_NEAR((m[2].topLeftCorner<3, 3>().determinant()), 8.0f, 1e-5);
  s.parents = {-1, 2, 1};
  EXPECT_FALSE(s.IsValid(&why));
  std::vector<Eigen::Matrix4f> short_out(2);
  const char* reason = nullptr;
  EXPECT_FALSE((LocalToModelJob{&s, s.rest, short_out}.Validate(&reason)));
  EXPECT_EQ(std::string(reason).rfind("out_models:", 0), 0u) << reason;
  EXPECT_FALSE((LocalToModelJob{&s, std::span(s.rest).first(1), m}.Validate(&reason)));
  EXPECT_EQ(std::string(reason).rfind("locals:", 0), 0u) << reason;
  EXPECT_FALSE((LocalToModelJob{nullptr, s.rest, m}.Validate(&reason)));
  EXPECT_STREQ(reason, "skeleton: null");
}

}  // namespace
}  // namespace exo::rig

// The AVX2 kernel against the portable one (both run on this machine when it has AVX2).

namespace exo::rig {
namespace {

TEST(Skinning, Avx2KernelMatchesThePortableOne) {
  if (!core::CpuHasAvx2Fma()) GTEST_SKIP() << "no AVX2/FMA on this CPU";
  for (int k : {1, 2, 4, 5, 8}) {
    Fixture f(k, 1001, 9, 40 + static_cast<std::uint32_t>(k), false);
    std::vector<Vec4f> tin(f.n), ta(f.n), tb(f.n);
    for (std::size_t v = 0; v < f.n; ++v) tin[v] = Vec4f(f.nrm[v].y(), -f.nrm[v].x(), 0.3f, 1.0f);
    SkinningJob a = f.Job(SkinningMethod::kLinear);
    a.in_tangents = tin;
    a.out_tangents = ta;
    detail::RunLbsAvx2(a, 0, f.n);
    const std::vector<Vec3f> pa = f.out_p, na = f.out_n;
    f.ResetOutputs();  // the portable kernel writes into the same buffers: NaN unless it does
    a.out_tangents = tb;
    detail::RunLbsPortable(a, 0, f.n);
    for (std::size_t v = 0; v < f.n; ++v) {
      ASSERT_LT((pa[v] - f.out_p[v]).norm(), 1e-5) << k << " " << v;
      ASSERT_LT((na[v] - f.out_n[v]).norm(), 1e-5) << k << " " << v;
      ASSERT_LT((ta[v] - tb[v]).norm(), 1e-5) << k << " " << v;
    }
  }
}

TEST(Skinning, Avx2DqsMatchesThePortableOne) {
  if (!core::CpuHasAvx2Fma()) GTEST_SKIP() << "no AVX2/FMA on this CPU";
  for (bool rigid : {true, false})
    for (int k : {1, 4, 8}) {
      Fixture f(k, 777, 9, 60 + static_cast<std::uint32_t>(k), rigid);
      for (std::size_t i = 0; i < f.weights.size(); i += 7) f.weights[i] = 0.0f;  // some unused slots
      std::vector<Vec4f> tin(f.n), ta(f.n), tb(f.n);
      for (std::size_t v = 0; v < f.n; ++v) tin[v] = Vec4f(f.nrm[v].y(), -f.nrm[v].x(), 0.3f, -1.0f);
      SkinningJob a = f.Job(SkinningMethod::kDualQuaternion);
      a.in_tangents = tin;
      a.out_tangents = ta;
      detail::RunDqsAvx2(a, 0, f.n);
      const std::vector<Vec3f> pa = f.out_p, na = f.out_n;
      f.ResetOutputs();  // the portable kernel writes into the same buffers: NaN unless it does
      a.out_tangents = tb;
      detail::DqsKernel<0>(a, 0, f.n);
      for (std::size_t v = 0; v < f.n; ++v) {
        ASSERT_LT((pa[v] - f.out_p[v]).norm(), 2e-5) << rigid << " " << k << " " << v;
        ASSERT_LT((na[v] - f.out_n[v]).norm(), 2e-5) << rigid << " " << k << " " << v;
        ASSERT_LT((ta[v] - tb[v]).norm(), 2e-5) << rigid << " " << k << " " << v;
      }
    }
}

}  // namespace
}  // namespace exo::rig

// The 8- and 16-lane DQS kernels against the portable one: 1..8 influences, all joints rigid, all
// stretched, or some stretched (blocks mixing both), some weights 0 (also the first, so the pivot
// is a later influence), vertex counts that leave every remainder, positions alone, with normals,
// tangents, or both.
namespace exo::rig {
namespace {

enum class Stretch { kNone, kAll, kSome };

Fixture DqsFixture(int k, std::size_t n, std::uint32_t seed, Stretch stretch) {
  Fixture f(k, n, 9, seed, stretch != Stretch::kAll);
  if (stretch == Stretch::kSome) {
    for (std::size_t j = 0; j < f.mats.size(); j += 3) f.mats[j].topLeftCorner<3, 3>() *= Eigen::Vector3f(1.3f, 1.0f, 0.8f).asDiagonal();
    ToDualQuatJoints(f.mats, f.dqs);
  }
  for (std::size_t i = 0; i < f.weights.size(); i += 5) f.weights[i] = 0.0f;  // some unused slots, some first ones
  for (std::size_t v = 3; v < f.n; v += 11)  // and some vertices with no weight at all
    for (int i = 0; i < k; ++i) f.weights[v * static_cast<std::size_t>(k) + static_cast<std::size_t>(i)] = 0.0f;
  return f;
}

// The lane kernel `run` (8 or 16 lanes) against the portable one, to 1e-6, over every case of
// DqsFixture; `same_bits_as` (if any): a kernel that must give the very same bits.
void ExpectDqsLanesMatchThePortableOne(void (*run)(const SkinningJob&, std::size_t, std::size_t),
                                       void (*same_bits_as)(const SkinningJob&, std::size_t, std::size_t)) {
  float worst_p = 0, worst_n = 0, worst_t = 0;
  for (Stretch stretch : {Stretch::kNone, Stretch::kAll, Stretch::kSome})
    for (int k = 1; k <= 8; ++k)
      for (std::size_t n : {1u, 5u, 8u, 13u, 16u, 21u, 1001u})
        for (int attributes = 0; attributes < 4; ++attributes) {
          const bool normals = attributes & 1, tangents = attributes & 2;
          Fixture f = DqsFixture(k, n, 80 + static_cast<std::uint32_t>(k * 31 + n), stretch);
          if (stretch == Stretch::kNone) {
            for (const DualQuatJoint& d : f.dqs) ASSERT_TRUE(d.rigid);
          } else {
            ASSERT_FALSE(f.dqs[0].rigid);
          }
          SkinningJob a = tangents ? f.JobWithTangents(SkinningMethod::kDualQuaternion) : f.Job(SkinningMethod::kDualQuaternion);
          if (!normals) {
            a.in_normals = {};
            a.out_normals = {};
          }
          const std::string what = "stretch " + std::to_string(static_cast<int>(stretch)) + " k=" + std::to_string(k) +
                                   " n=" + std::to_string(n) + " normals=" + std::to_string(normals) +
                                   " tangents=" + std::to_string(tangents);
          f.ResetOutputs();
          run(a, 0, f.n);
          const std::vector<Vec3f> pa = f.out_p, na = f.out_n;
          const std::vector<Vec4f> ta = f.out_t;
          if (same_bits_as) {
            f.ResetOutputs();
            same_bits_as(a, 0, f.n);
            for (std::size_t v = 0; v < f.n; ++v) {
              ASSERT_TRUE(test::SameBits(pa[v], f.out_p[v])) << what << " v=" << v;
              if (normals) {
                ASSERT_TRUE(test::SameBits(na[v], f.out_n[v])) << what << " v=" << v;
              }
              if (tangents) {
                ASSERT_TRUE(test::SameBits(ta[v], f.out_t[v])) << what << " v=" << v;
              }
            }
          }
          f.ResetOutputs();
          detail::DqsKernel<0>(a, 0, f.n);
          for (std::size_t v = 0; v < f.n; ++v) {
            const float dp = (pa[v] - f.out_p[v]).norm();
            ASSERT_LE(dp, 1e-6f) << what << " v=" << v << " " << pa[v].transpose() << " / " << f.out_p[v].transpose();
            worst_p = std::max(worst_p, dp);
            if (tangents) {
              const float dt = (ta[v] - f.out_t[v]).norm();
              ASSERT_LE(dt, 1e-6f) << what << " v=" << v << " " << ta[v].transpose() << " / " << f.out_t[v].transpose();
              worst_t = std::max(worst_t, dt);
            }
            if (!normals) continue;
            const float dn = (na[v] - f.out_n[v]).norm();
            ASSERT_LE(dn, 1e-6f) << what << " v=" << v << " " << na[v].transpose() << " / " << f.out_n[v].transpose();
            worst_n = std::max(worst_n, dn);
          }
        }
  std::printf("largest difference: positions %.3g, normals %.3g, tangents %.3g\n", worst_p, worst_n, worst_t);
}

TEST(Skinning, Avx2DqsLanesMatchThePortableOne) {
  if (!core::CpuHasAvx2Fma()) GTEST_SKIP() << "no AVX2/FMA on this CPU";
  ExpectDqsLanesMatchThePortableOne(detail::RunDqsAvx2, nullptr);
}

// The 16-lane kernel: within 1e-6 of the portable one, and the 8-lane kernel's very bits (the same
// operations lane by lane).
TEST(Skinning, Avx512DqsLanesMatchThePortableOneAndTheAvx2Bits) {
  if (!core::CpuHasAvx512()) GTEST_SKIP() << "no AVX-512 on this CPU (or EXO_KERNELS caps it)";
  ExpectDqsLanesMatchThePortableOne(detail::RunDqsAvx512, detail::RunDqsAvx2);
}

TEST(Skinning, DqsLanesGiveTheSameBitsForAnySplitAndStride) {
  for (Stretch stretch : {Stretch::kNone, Stretch::kAll, Stretch::kSome})
    for (int k : {3, 4, 8}) {
      Fixture f = DqsFixture(k, 1003, 90 + static_cast<std::uint32_t>(k), stretch);
      ExpectAnySplitGivesTheSameBits(f.Job(SkinningMethod::kDualQuaternion));
      // Strided (interleaved) attributes: the packed bits, positions with normals and alone.
      f.ResetOutputs();
      ASSERT_TRUE(f.Job(SkinningMethod::kDualQuaternion).Run());
      const std::vector<Vec3f> packed_p = f.out_p, packed_n = f.out_n;
      std::vector<EngineVertex> in(f.n), out(f.n);
      for (std::size_t v = 0; v < f.n; ++v) in[v] = {f.pos[v], {0, 0}, f.nrm[v], f.tan[v], 0};
      for (bool normals : {true, false}) {
        SkinningJob j = f.Job(SkinningMethod::kDualQuaternion);
        j.in_positions = Attribute<Vec3f>(in, &EngineVertex::position);
        j.out_positions = Attribute<Vec3f>(out, &EngineVertex::position);
        j.in_normals = {};
        j.out_normals = {};
        if (normals) {
          j.in_normals = Attribute<Vec3f>(in, &EngineVertex::normal);
          j.out_normals = Attribute<Vec3f>(out, &EngineVertex::normal);
        }
        ASSERT_TRUE(j.Run());
        for (std::size_t v = 0; v < f.n; ++v) {
          ASSERT_TRUE(test::SameBits(out[v].position, packed_p[v])) << k << " " << v;
          if (normals) {
            ASSERT_TRUE(test::SameBits(out[v].normal, packed_n[v])) << k << " " << v;
          }
        }
      }
    }
}

}  // namespace
}  // namespace exo::rig

// The AVX-512 LBS build (positions, and normals in 16 lanes) against the AVX2 build (the same bits)
// and the portable kernel (1e-5), with the matrix table on and off a 64-byte boundary (off it, long ranges run from an aligned copy: the
// same bits as from an aligned table), and the same bits for any split of the job and on a pool.
namespace exo::rig {
namespace {

TEST(Skinning, Avx512LbsMatchesThePortableOneAlignedOrNot) {
  if (!core::CpuHasAvx512()) GTEST_SKIP() << "no AVX-512 on this CPU (or EXO_KERNELS caps it)";
  for (bool normals : {false, true})
  for (int k : {1, 2, 3, 4, 5, 8})
    for (std::size_t n : {1u, 15u, 16u, 17u, 100u, 1001u}) {
      Fixture f(k, n, 9, 110 + static_cast<std::uint32_t>(k * 7 + n), false);
      f.joints[0] = 60000;  // clamped to the last joint
      // The table at 64-byte offsets 0, 16, 32 and 48 from a 64-byte boundary.
      std::vector<Eigen::Matrix4f> store(f.mats.size() + 2);
      char* base = reinterpret_cast<char*>(store.data());
      base += (64 - reinterpret_cast<std::uintptr_t>(base) % 64) % 64;
      std::vector<Vec3f> first, first_n;
      for (int shift = 0; shift < 4; ++shift) {
        Eigen::Matrix4f* table = reinterpret_cast<Eigen::Matrix4f*>(base + 16 * shift);
        ASSERT_LE(reinterpret_cast<char*>(table + f.mats.size()), reinterpret_cast<char*>(store.data() + store.size()));
        std::copy(f.mats.begin(), f.mats.end(), table);
        SkinningJob a = f.Job(SkinningMethod::kLinear);
        a.world_from_bind = std::span<const Eigen::Matrix4f>(table, f.mats.size());
        if (!normals) {
          a.in_normals = {};
          a.out_normals = {};
        }
        f.ResetOutputs();
        detail::RunLbsAvx512(a, 0, f.n);
        const std::vector<Vec3f> pa = f.out_p, na = f.out_n;
        if (shift == 0) first = pa, first_n = na;
        f.ResetOutputs();
        detail::RunLbsAvx2(a, 0, f.n);  // the same operations: the same bits
        for (std::size_t v = 0; v < f.n; ++v) {
          ASSERT_TRUE(test::SameBits(pa[v], f.out_p[v])) << "AVX2 " << k << " " << n << " " << shift << " " << v;
          if (normals) {
            ASSERT_TRUE(test::SameBits(na[v], f.out_n[v])) << "AVX2 normal " << k << " " << n << " " << shift << " " << v;
          }
        }
        f.ResetOutputs();
        detail::RunLbsPortable(a, 0, f.n);
        for (std::size_t v = 0; v < f.n; ++v) {
          ASSERT_LT((pa[v] - f.out_p[v]).norm(), 1e-5) << k << " " << n << " " << shift << " " << v;
          ASSERT_TRUE(test::SameBits(pa[v], first[v])) << k << " " << n << " " << shift << " " << v;
          if (!normals) continue;
          ASSERT_LT((na[v] - f.out_n[v]).norm(), 1e-5) << "normal " << k << " " << n << " " << shift << " " << v;
          ASSERT_TRUE(test::SameBits(na[v], first_n[v])) << "normal " << k << " " << n << " " << shift << " " << v;
        }
        if (n != 1001) continue;
        // Any split, and a pool, through the dispatch: the bits of the whole run.
        f.ResetOutputs();
        ASSERT_TRUE(a.Run());
        const std::vector<Vec3f> whole = f.out_p, whole_n = f.out_n;
        for (std::size_t v = 0; v < f.n; ++v) ASSERT_TRUE(test::SameBits(whole[v], pa[v])) << k << " " << v;
        auto same = [&](const std::string& how) {
          for (std::size_t v = 0; v < f.n; ++v) {
            ASSERT_TRUE(test::SameBits(whole[v], f.out_p[v])) << how << " " << v;
            if (normals) {
              ASSERT_TRUE(test::SameBits(whole_n[v], f.out_n[v])) << how << " normal " << v;
            }
          }
        };
        for (const std::size_t grain : {1u, 7u, 16u, 17u, 333u}) {
          f.ResetOutputs();
          for (std::size_t b = 0; b < f.n; b += grain) ASSERT_TRUE(a.Slice(b, std::min(f.n, b + grain)).Run());
          same("slices of " + std::to_string(grain));
        }
        core::ThreadPool pool(3);
        f.ResetOutputs();
        ASSERT_TRUE(core::RunParallel(a, pool, 100));
        same("pool");
      }
    }
}

}  // namespace
}  // namespace exo::rig
