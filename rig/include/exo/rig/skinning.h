// exo/rig/skinning.h — linear blend skinning and dual quaternion skinning over spans.
//
// Both skin a vertex from its rest (bind) position with up to 8 influences (glTF JOINTS_0/1 and
// WEIGHTS_0/1), given per joint the skinning matrix world_from_bind = world_from_joint ·
// joint_from_bind (joint_from_bind = the skin's inverse bind matrix).
//
// LBS:  v' = (Σ w_i M_i) v;  normals and tangents by the cofactor of the blended 3×3 part
//       (n' ∝ cof(A) n, exact for any scale or shear of the blend), renormalised.
// DQS (Kavan, Collins, Žára, O'Sullivan 2007, "Skinning with dual quaternions"): each M_i is
//       split as M_i = [R_i | t_i] · S_i, S_i = R_iᵀ A_i the symmetric stretch of the polar
//       decomposition A_i = R_i S_i (identity for rigid joints). The rigid parts are blended as
//       dual quaternions, b = Σ w_i sign_i q̂_i with sign_i = sign(q_0 · q_i) (the antipodality fix:
//       every quaternion is taken in the hemisphere of the first influence), normalised; the
//       stretches are blended linearly, S = Σ w_i S_i, and applied first:
//       v' = DQ(b̂) (S v). Without scale or shear this is exactly Kavan's DQS; a uniform scale of
//       all influences is reproduced exactly. Normals: rotated by b̂ after cof(S).
// Weights are used as given (the loader normalises them); influences with weight 0 contribute
// nothing (DQS takes its antipodality pivot from the first influence with a weight). Joint indices
// at or beyond #J are clamped to #J − 1, so a bad index never reads out of bounds (the loader
// rejects them). Run() picks an AVX2+FMA kernel when core::CpuHasAvx2Fma() (exo/core/cpu.h), a
// portable one otherwise; the two agree to ~1e-6 (tests compare them), and each is bit-for-bit the
// same under any split and any stride.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <cstdint>
#include <span>

#include "exo/core/job.h"
#include "exo/core/mesh.h"
#include "exo/rig/transform.h"

namespace exo::rig {

using core::Vec3f;

enum class SkinningMethod : std::uint8_t { kLinear, kDualQuaternion };
const char* ToString(SkinningMethod m);  ///< "lbs", "dqs"

/// One joint's skinning transform for DQS: a unit dual quaternion (real, dual) for the rigid part
/// and the stretch S applied before it (see the header comment).
struct DualQuatJoint {
  Eigen::Quaternionf real = Eigen::Quaternionf::Identity();
  Eigen::Quaternionf dual = Eigen::Quaternionf(0, 0, 0, 0);
  Eigen::Matrix3f stretch = Eigen::Matrix3f::Identity();
  bool rigid = true;  ///< stretch is the identity (within 1e-6)
};

/// Converts skinning matrices to DQS joints. Runtime-safe: no allocation.
/// @param[in]  world_from_bind #J skinning matrices
/// @param[out] out             #J
void ToDualQuatJoints(std::span<const Eigen::Matrix4f> world_from_bind, std::span<DualQuatJoint> out);

/// The skinning job (exo/core/job.h's contract): vertex v of [begin, end) reads its influences
/// joints/weights[v·K .. v·K + K) and its attributes, and writes its outputs. Positions, normals
/// and tangents are strided spans, so an engine's interleaved vertex buffers are read and written
/// in place; packed spans are the fast path, any stride gives the same bits. Outputs may not
/// overlap inputs.
struct SkinningJob {
  SkinningMethod method = SkinningMethod::kLinear;
  std::span<const Eigen::Matrix4f> world_from_bind;  ///< #J, kLinear
  std::span<const DualQuatJoint> dual_quats;         ///< #J, kDualQuaternion

  int influences = 4;                       ///< K, 1..8
  std::span<const std::uint16_t> joints;    ///< #V by K joint indices (< #J)
  std::span<const float> weights;           ///< #V by K weights (rows sum to 1)

  core::StridedSpan<const Vec3f> in_positions;  ///< #V bind positions
  core::StridedSpan<Vec3f> out_positions;       ///< #V world positions
  core::StridedSpan<const Vec3f> in_normals;    ///< empty, or #V unit normals
  core::StridedSpan<Vec3f> out_normals;         ///< empty, or #V
  core::StridedSpan<const Vec4f> in_tangents;   ///< empty, or #V tangents (xyz, w = handedness)
  core::StridedSpan<Vec4f> out_tangents;        ///< empty, or #V (w copied)

  std::size_t begin = 0, end = core::kJobEnd;  ///< the vertices skinned

  bool Validate(const char** reason = nullptr) const;
  bool Run() const;
  std::size_t size() const { return in_positions.size(); }
  SkinningJob Slice(std::size_t b, std::size_t e) const { return core::SliceOf(*this, b, e); }
};

/// The reference LBS of one vertex (scalar, double-free, no SIMD): what the fast kernel computes.
Vec3f LinearBlendPoint(std::span<const Eigen::Matrix4f> world_from_bind, std::span<const std::uint16_t> joints,
                       std::span<const float> weights, const Vec3f& p);

}  // namespace exo::rig
