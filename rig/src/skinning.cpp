#include "exo/rig/skinning.h"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>

#include "exo/core/cpu.h"
#include "exo/core/job.h"
#include "dqs_kernel.h"
#include "skinning_kernels.h"

namespace exo::rig {

const char* ToString(SkinningMethod m) { return m == SkinningMethod::kLinear ? "lbs" : "dqs"; }

void ToDualQuatJoints(std::span<const Eigen::Matrix4f> world_from_bind, std::span<DualQuatJoint> out) {
  const std::size_t n = std::min(world_from_bind.size(), out.size());
  for (std::size_t j = 0; j < n; ++j) {
    const Eigen::Matrix4f& m = world_from_bind[j];
    const Eigen::Matrix3f a = m.topLeftCorner<3, 3>();
    const Eigen::Vector3f t = m.topRightCorner<3, 1>();
    DualQuatJoint& d = out[j];
    Eigen::Matrix3f r;
    if ((a.transpose() * a).isIdentity(1e-5f) && a.determinant() > 0) {
      r = a;
      d.stretch.setIdentity();
      d.rigid = true;
    } else {
      // Polar decomposition A = R S via the SVD A = U Σ Vᵀ: R = U Vᵀ (a proper rotation), S = Rᵀ A.
      Eigen::JacobiSVD<Eigen::Matrix3f> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
      Eigen::Matrix3f u = svd.matrixU();
      const Eigen::Matrix3f v = svd.matrixV();
      if ((u * v.transpose()).determinant() < 0) u.col(2) = -u.col(2);
      r = u * v.transpose();
      d.stretch = r.transpose() * a;
      d.rigid = d.stretch.isIdentity(1e-6f);
      if (d.rigid) d.stretch.setIdentity();
    }
    d.real = Eigen::Quaternionf(r).normalized();
    // dual = ½ (0, t) · real
    const Eigen::Quaternionf tq(0.0f, t.x(), t.y(), t.z());
    d.dual = tq * d.real;
    d.dual.coeffs() *= 0.5f;
  }
}

bool SkinningJob::Validate(const char** reason) const {
  using core::Fail;
  if (influences < 1 || influences > 8) return Fail(reason, "influences: must be 1 to 8");
  const std::size_t v = size(), k = static_cast<std::size_t>(influences);
  if (out_positions.size() != v) return Fail(reason, "out_positions: size differs from in_positions");
  if (joints.size() != v * k) return Fail(reason, "joints: size must be #V·influences");
  if (weights.size() != v * k) return Fail(reason, "weights: size must be #V·influences");
  if (method == SkinningMethod::kLinear && world_from_bind.empty())
    return Fail(reason, "world_from_bind: empty (linear blend skinning needs the skinning matrices)");
  if (method == SkinningMethod::kDualQuaternion && dual_quats.empty())
    return Fail(reason, "dual_quats: empty (dual quaternion skinning needs them)");
  const bool normals = !in_normals.empty() || !out_normals.empty();
  if (normals && (in_normals.size() != v || out_normals.size() != v))
    return Fail(reason, "in_normals, out_normals: must be both empty or both of size #V");
  const bool tangents = !in_tangents.empty() || !out_tangents.empty();
  if (tangents && (in_tangents.size() != v || out_tangents.size() != v))
    return Fail(reason, "in_tangents, out_tangents: must be both empty or both of size #V");
  if (!core::JobRangeIsValid(begin, end, v)) return Fail(reason, "begin, end: not a range of [0, size()]");
  if (!in_positions.stride_is_valid()) return Fail(reason, "in_positions: stride below 12 bytes or not a multiple of 4");
  if (!out_positions.stride_is_valid()) return Fail(reason, "out_positions: stride below 12 bytes or not a multiple of 4");
  if (normals && (!in_normals.stride_is_valid() || !out_normals.stride_is_valid()))
    return Fail(reason, "in_normals, out_normals: stride below 12 bytes or not a multiple of 4");
  if (tangents && (!in_tangents.stride_is_valid() || !out_tangents.stride_is_valid()))
    return Fail(reason, "in_tangents, out_tangents: stride below 16 bytes or not a multiple of 4");
  auto hits_input = [&](const auto& out) {
    return out.overlaps(in_positions) || out.overlaps(in_normals) || out.overlaps(in_tangents);
  };
  if (hits_input(out_positions)) return Fail(reason, "out_positions: overlaps an input");
  if (hits_input(out_normals)) return Fail(reason, "out_normals: overlaps an input");
  if (hits_input(out_tangents)) return Fail(reason, "out_tangents: overlaps an input");
  if (out_normals.overlaps(out_positions) || out_tangents.overlaps(out_positions) || out_tangents.overlaps(out_normals))
    return Fail(reason, "out_positions, out_normals, out_tangents: overlap one another");
  return true;
}

Vec3f LinearBlendPoint(std::span<const Eigen::Matrix4f> m, std::span<const std::uint16_t> joints,
                       std::span<const float> weights, const Vec3f& p) {
  Eigen::Matrix<float, 3, 4> a = Eigen::Matrix<float, 3, 4>::Zero();
  for (std::size_t i = 0; i < joints.size(); ++i) a += weights[i] * m[joints[i]].topRows<3>();
  return a.leftCols<3>() * p + a.col(3);
}


void detail::RunLbsPortable(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const std::size_t k = static_cast<std::size_t>(job.influences);
  const std::uint32_t last = static_cast<std::uint32_t>(job.world_from_bind.size() - 1);
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  const Vec3f* in_p = job.in_positions.data();  // packed (see skinning_kernels.h)
  Vec3f* out_p = job.out_positions.data();
  const Vec3f* in_n = job.in_normals.data();
  Vec3f* out_n = job.out_normals.data();
  const Vec4f* in_t = job.in_tangents.data();
  Vec4f* out_t = job.out_tangents.data();
  for (std::size_t v = begin; v < end; ++v) {
    Eigen::Matrix<float, 3, 4> a = Eigen::Matrix<float, 3, 4>::Zero();
    for (std::size_t i = 0; i < k; ++i) {
      const std::uint32_t j = std::min<std::uint32_t>(job.joints[v * k + i], last);
      a += job.weights[v * k + i] * job.world_from_bind[j].topRows<3>();
    }
    const Eigen::Matrix3f l = a.leftCols<3>();
    out_p[v] = l * in_p[v] + a.col(3);
    if (normals) out_n[v] = core::SafeNormalized(core::Cofactor(l) * in_n[v]);
    if (tangents) {
      const Vec4f& t = in_t[v];
      const Vec3f x = core::SafeNormalized(l * t.head<3>());
      out_t[v] = Vec4f(x.x(), x.y(), x.z(), t.w());
    }
  }
}

namespace {

// The kernel for this CPU and method over [begin, end) of a job whose attributes are packed.
void RunPackedKernel(const SkinningJob& job, std::size_t begin, std::size_t end) {
  if (job.method == SkinningMethod::kDualQuaternion) {
    if (core::CpuHasAvx512()) detail::RunDqsAvx512(job, begin, end);
    else if (core::CpuHasAvx2Fma()) detail::RunDqsAvx2(job, begin, end);
    else detail::DqsKernel<0>(job, begin, end);
  } else if (core::CpuHasAvx512()) {
    detail::RunLbsAvx512(job, begin, end);
  } else if (core::CpuHasAvx2Fma()) {
    detail::RunLbsAvx2(job, begin, end);
  } else {
    detail::RunLbsPortable(job, begin, end);
  }
}

template <class T>
bool PackedOrEmpty(const core::StridedSpan<T>& s) {
  return s.empty() || s.packed();
}

// Vertices per block of the strided path: its packed copies (6 attributes) stay on the stack.
constexpr std::size_t kStridedBlock = 128;

// The input of a block [b, b + n): the span itself when packed, else a packed copy in `buffer`.
template <class T>
core::StridedSpan<const T> BlockInput(const core::StridedSpan<const T>& s, std::size_t b, std::size_t n, T* buffer) {
  if (s.empty()) return {};
  if (s.packed()) return s.subspan(b, n);
  for (std::size_t i = 0; i < n; ++i) buffer[i] = s[b + i];
  return core::StridedSpan<const T>(buffer, n, sizeof(T));
}
// The output of a block: the span itself when packed, else `buffer` (scattered by BlockOutputDone).
template <class T>
core::StridedSpan<T> BlockOutput(const core::StridedSpan<T>& s, std::size_t b, std::size_t n, T* buffer) {
  if (s.empty()) return {};
  if (s.packed()) return s.subspan(b, n);
  return core::StridedSpan<T>(buffer, n, sizeof(T));
}
template <class T>
void BlockOutputDone(const core::StridedSpan<T>& s, std::size_t b, std::size_t n, const T* buffer) {
  if (s.empty() || s.packed()) return;
  for (std::size_t i = 0; i < n; ++i) s[b + i] = buffer[i];
}

}  // namespace

bool SkinningJob::Run() const {
  if (!Validate()) return false;
  const core::ResolvedRange r = core::ResolveJobRange(begin, end, size());
  if (r.count() == 0) return true;
  if (in_positions.packed() && out_positions.packed() && PackedOrEmpty(in_normals) && PackedOrEmpty(out_normals) &&
      PackedOrEmpty(in_tangents) && PackedOrEmpty(out_tangents)) {
    RunPackedKernel(*this, r.begin, r.end);
    return true;
  }
  // Strided attributes: blocks copied to packed buffers, skinned by the packed kernel (which
  // computes each vertex on its own, so the bits are those of the packed layout), copied back.
  const std::size_t k = static_cast<std::size_t>(influences);
  Vec3f in_p[kStridedBlock], out_p[kStridedBlock], in_n[kStridedBlock], out_n[kStridedBlock];
  Vec4f in_t[kStridedBlock], out_t[kStridedBlock];
  for (std::size_t b = r.begin; b < r.end; b += kStridedBlock) {
    const std::size_t n = std::min(kStridedBlock, r.end - b);
    SkinningJob block = *this;
    block.joints = joints.subspan(b * k, n * k);
    block.weights = weights.subspan(b * k, n * k);
    block.in_positions = BlockInput(in_positions, b, n, in_p);
    block.out_positions = BlockOutput(out_positions, b, n, out_p);
    block.in_normals = BlockInput(in_normals, b, n, in_n);
    block.out_normals = BlockOutput(out_normals, b, n, out_n);
    block.in_tangents = BlockInput(in_tangents, b, n, in_t);
    block.out_tangents = BlockOutput(out_tangents, b, n, out_t);
    block.begin = 0;
    block.end = n;
    RunPackedKernel(block, 0, n);
    BlockOutputDone(out_positions, b, n, out_p);
    BlockOutputDone(out_normals, b, n, out_n);
    BlockOutputDone(out_tangents, b, n, out_t);
  }
  return true;
}

}  // namespace exo::rig
