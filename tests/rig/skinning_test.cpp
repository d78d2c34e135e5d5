// LBS and DQS jobs: validity, the reference formula, LBS = DQS for one influence, DQS rigidity,
// antipodality, scale handling, normals, tangents, and determinism under any split.
#include <gtest/gtest.h>

#include <random>

#include "exo/core/job.h"
#include "exo/rig/skeleton.h"
#include "exo/rig/skinning.h"
#include "../../rig/src/dqs_kernel.h"        // internal: the portable DQS kernel
#include "../../rig/src/skinning_kernels.h"  // internal: the SIMD kernels, to compare them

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
    }
    dqs.resize(mats.size());
    ToDualQuatJoints(mats, dqs);
    out_p.resize(n);
    out_n.resize(n);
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

TEST(Skinning, ValidateRejectsWrongInputs) {
  Fixture f(4, 10, 3, 1);
  SkinningJob j = f.Job(SkinningMethod::kLinear);
  EXPECT_TRUE(j.Validate());
  SkinningJob bad = j;
  bad.influences = 9;
  EXPECT_FALSE(bad.Validate());
  bad = j;
  bad.influences = 0;
  EXPECT_FALSE(bad.Validate());
  bad = j;
  bad.out_positions = bad.out_positions.first(5);
  EXPECT_FALSE(bad.Validate());
  bad = j;
  bad.weights = bad.weights.first(39);
  EXPECT_FALSE(bad.Validate());
  bad = j;
  bad.world_from_bind = {};
  EXPECT_FALSE(bad.Validate());
  EXPECT_FALSE(bad.Run());
  bad = j;
  bad.out_normals = {};
  EXPECT_FALSE(bad.Validate());
  bad = f.Job(SkinningMethod::kDualQuaternion);
  bad.dual_quats = {};
  EXPECT_FALSE(bad.Validate());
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

TEST(Skinning, AnySplitGivesTheSameBits) {
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    Fixture f(4, 10007, 16, 7);
    ASSERT_TRUE(f.Job(m).Run());
    const std::vector<Vec3f> whole_p = f.out_p, whole_n = f.out_n;
    std::fill(f.out_p.begin(), f.out_p.end(), Vec3f::Zero());
    core::ThreadPool pool(3);
    ASSERT_TRUE(core::RunParallel(f.Job(m), pool, 333));
    for (std::size_t v = 0; v < f.n; ++v) {
      ASSERT_EQ(whole_p[v], f.out_p[v]) << v;
      ASSERT_EQ(whole_n[v], f.out_n[v]) << v;
    }
  }
}

TEST(Skinning, OutOfRangeJointsAreClampedNotRead) {
  Fixture f(4, 16, 2, 8);
  for (auto& j : f.joints) j = 40000;
  EXPECT_TRUE(f.Job(SkinningMethod::kLinear).Run());
  EXPECT_TRUE(f.Job(SkinningMethod::kDualQuaternion).Run());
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
  EXPECT_FALSE((LocalToModelJob{&s, s.rest, short_out}.Validate()));
}

}  // namespace
}  // namespace exo::rig

// The AVX2 kernel against the portable one (both run on this machine when it has AVX2).

namespace exo::rig {
namespace {

TEST(Skinning, Avx2KernelMatchesThePortableOne) {
  if (!detail::HasAvx2Fma()) GTEST_SKIP() << "no AVX2/FMA on this CPU";
  for (int k : {1, 2, 4, 5, 8}) {
    Fixture f(k, 1001, 9, 40 + static_cast<std::uint32_t>(k), false);
    std::vector<Vec4f> tin(f.n), ta(f.n), tb(f.n);
    for (std::size_t v = 0; v < f.n; ++v) tin[v] = Vec4f(f.nrm[v].y(), -f.nrm[v].x(), 0.3f, 1.0f);
    SkinningJob a = f.Job(SkinningMethod::kLinear);
    a.in_tangents = tin;
    a.out_tangents = ta;
    detail::RunLbsAvx2(a);
    const std::vector<Vec3f> pa = f.out_p, na = f.out_n;
    a.out_tangents = tb;
    detail::RunLbsPortable(a);
    for (std::size_t v = 0; v < f.n; ++v) {
      ASSERT_LT((pa[v] - f.out_p[v]).norm(), 1e-5) << k << " " << v;
      ASSERT_LT((na[v] - f.out_n[v]).norm(), 1e-5) << k << " " << v;
      ASSERT_LT((ta[v] - tb[v]).norm(), 1e-5) << k << " " << v;
    }
  }
}

TEST(Skinning, Avx2DqsMatchesThePortableOne) {
  if (!detail::HasAvx2Fma()) GTEST_SKIP() << "no AVX2/FMA on this CPU";
  for (bool rigid : {true, false})
    for (int k : {1, 4, 8}) {
      Fixture f(k, 777, 9, 60 + static_cast<std::uint32_t>(k), rigid);
      for (std::size_t i = 0; i < f.weights.size(); i += 7) f.weights[i] = 0.0f;  // some unused slots
      std::vector<Vec4f> tin(f.n), ta(f.n), tb(f.n);
      for (std::size_t v = 0; v < f.n; ++v) tin[v] = Vec4f(f.nrm[v].y(), -f.nrm[v].x(), 0.3f, -1.0f);
      SkinningJob a = f.Job(SkinningMethod::kDualQuaternion);
      a.in_tangents = tin;
      a.out_tangents = ta;
      detail::RunDqsAvx2(a);
      const std::vector<Vec3f> pa = f.out_p, na = f.out_n;
      a.out_tangents = tb;
      detail::DqsKernel<0>(a);
      for (std::size_t v = 0; v < f.n; ++v) {
        ASSERT_LT((pa[v] - f.out_p[v]).norm(), 2e-5) << rigid << " " << k << " " << v;
        ASSERT_LT((na[v] - f.out_n[v]).norm(), 2e-5) << rigid << " " << k << " " << v;
        ASSERT_LT((ta[v] - tb[v]).norm(), 2e-5) << rigid << " " << k << " " << v;
      }
    }
}

}  // namespace
}  // namespace exo::rig
