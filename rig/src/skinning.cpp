#include "exo/rig/skinning.h"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>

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

bool SkinningJob::Validate() const {
  if (influences < 1 || influences > 8) return false;
  const std::size_t v = in_positions.size(), k = static_cast<std::size_t>(influences);
  if (out_positions.size() != v || joints.size() != v * k || weights.size() != v * k) return false;
  if (method == SkinningMethod::kLinear ? world_from_bind.empty() : dual_quats.empty()) return false;
  if ((!in_normals.empty() || !out_normals.empty()) && (in_normals.size() != v || out_normals.size() != v))
    return false;
  if ((!in_tangents.empty() || !out_tangents.empty()) && (in_tangents.size() != v || out_tangents.size() != v))
    return false;
  return true;
}

SkinningJob SkinningJob::Slice(std::size_t b, std::size_t e) const {
  SkinningJob j = *this;
  const std::size_t k = static_cast<std::size_t>(influences);
  j.joints = joints.subspan(b * k, (e - b) * k);
  j.weights = weights.subspan(b * k, (e - b) * k);
  j.in_positions = in_positions.subspan(b, e - b);
  j.out_positions = out_positions.subspan(b, e - b);
  if (!in_normals.empty()) {
    j.in_normals = in_normals.subspan(b, e - b);
    j.out_normals = out_normals.subspan(b, e - b);
  }
  if (!in_tangents.empty()) {
    j.in_tangents = in_tangents.subspan(b, e - b);
    j.out_tangents = out_tangents.subspan(b, e - b);
  }
  return j;
}

Vec3f LinearBlendPoint(std::span<const Eigen::Matrix4f> m, std::span<const std::uint16_t> joints,
                       std::span<const float> weights, const Vec3f& p) {
  Eigen::Matrix<float, 3, 4> a = Eigen::Matrix<float, 3, 4>::Zero();
  for (std::size_t i = 0; i < joints.size(); ++i) a += weights[i] * m[joints[i]].topRows<3>();
  return a.leftCols<3>() * p + a.col(3);
}


bool detail::HasAvx2Fma() {
#if defined(__x86_64__) && defined(__GNUC__)
  static const bool ok = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return ok;
#else
  return false;
#endif
}


void detail::RunLbsPortable(const SkinningJob& job) {
  const std::size_t n = job.in_positions.size(), k = static_cast<std::size_t>(job.influences);
  const std::uint32_t last = static_cast<std::uint32_t>(job.world_from_bind.size() - 1);
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  for (std::size_t v = 0; v < n; ++v) {
    Eigen::Matrix<float, 3, 4> a = Eigen::Matrix<float, 3, 4>::Zero();
    for (std::size_t i = 0; i < k; ++i) {
      const std::uint32_t j = std::min<std::uint32_t>(job.joints[v * k + i], last);
      a += job.weights[v * k + i] * job.world_from_bind[j].topRows<3>();
    }
    const Eigen::Matrix3f l = a.leftCols<3>();
    job.out_positions[v] = l * job.in_positions[v] + a.col(3);
    if (normals) job.out_normals[v] = core::SafeNormalized(core::Cofactor(l) * job.in_normals[v]);
    if (tangents) {
      const Vec4f& t = job.in_tangents[v];
      const Vec3f x = core::SafeNormalized(l * t.head<3>());
      job.out_tangents[v] = Vec4f(x.x(), x.y(), x.z(), t.w());
    }
  }
}

namespace {

}  // namespace

const char* LbsKernelName() { return detail::HasAvx2Fma() ? "avx2-fma" : "portable"; }

bool SkinningJob::Run() const {
  if (!Validate()) return false;
  if (method == SkinningMethod::kDualQuaternion) {
    if (detail::HasAvx2Fma()) detail::RunDqsAvx2(*this);
    else detail::DqsKernel<0>(*this);
  } else if (detail::HasAvx2Fma()) {
    detail::RunLbsAvx2(*this);
  } else {
    detail::RunLbsPortable(*this);
  }
  return true;
}

}  // namespace exo::rig
