// Internal: the DQS kernel body, compiled twice: portable (skinning.cpp) and with AVX2+FMA code
// generation (skinning_avx2.cpp, inlined into a target("avx2,fma") function). `Variant` keeps the
// two instantiations distinct. Skins [begin, end) of a job with packed attributes (skinning_kernels.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "exo/core/job.h"
#include "exo/rig/skinning.h"

namespace exo::rig::detail {

// Kavan et al. 2007, with the stretch of each joint blended linearly and applied first.
// Scalar float code: the rigid path transforms by the blended dual quaternion directly, with
// h = 2/λ², λ² = |real|² of the blend (which normalises it),
//   p' = p + h r×(r×p + w p) + t,  t = h (w d_v − d_w r + r × d_v)  (r = real.vec, w = real.w).
template <int Variant>
__attribute__((always_inline)) inline void DqsKernel(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const std::size_t k = static_cast<std::size_t>(job.influences);
  const std::uint32_t last = static_cast<std::uint32_t>(job.dual_quats.size() - 1);
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  const DualQuatJoint* dqs = job.dual_quats.data();
  const Vec3f* in_p = job.in_positions.data();  // packed (skinning_kernels.h)
  Vec3f* out_p = job.out_positions.data();
  const Vec3f* in_n = job.in_normals.data();
  Vec3f* out_n = job.out_normals.data();
  const Vec4f* in_t = job.in_tangents.data();
  Vec4f* out_t = job.out_tangents.data();
  for (std::size_t v = begin; v < end; ++v) {
    float br[4] = {0, 0, 0, 0}, bd[4] = {0, 0, 0, 0};  // x y z w
    const float* pivot = nullptr;
    bool rigid = true;
    for (std::size_t i = 0; i < k; ++i) {
      const float w = job.weights[v * k + i];
      if (w == 0.0f) continue;
      const DualQuatJoint& d = dqs[std::min<std::uint32_t>(job.joints[v * k + i], last)];
      const float* r = d.real.coeffs().data();
      const float* du = d.dual.coeffs().data();
      if (!pivot) pivot = r;
      // Antipodality: every quaternion in the hemisphere of the first influence's.
      const float dot = pivot[0] * r[0] + pivot[1] * r[1] + pivot[2] * r[2] + pivot[3] * r[3];
      const float sw = std::copysign(w, dot);  // branch-free: the sign is random across joints
      for (int c = 0; c < 4; ++c) {
        br[c] += sw * r[c];
        bd[c] += sw * du[c];
      }
      rigid = rigid && d.rigid;
    }
    const float len2 = br[0] * br[0] + br[1] * br[1] + br[2] * br[2] + br[3] * br[3];
    if (!(len2 > 0.0f)) {  // no influence: keep the bind position
      out_p[v] = in_p[v];
      if (normals) out_n[v] = in_n[v];
      if (tangents) out_t[v] = in_t[v];
      continue;
    }
    // The blend (r, w; d_v, d_w) is not normalised: its square norm λ² divides both products of
    // two of its parts, the rotation's r×(r×x + w x) and the translation's, so h = 2/λ² stands
    // for the 2 and the normalisation (no square root, one division).
    const float h = 2.0f / len2;
    const Vec3f r(br[0], br[1], br[2]), dv(bd[0], bd[1], bd[2]);
    const float rw = br[3], dw = bd[3];
    const Vec3f t = h * (rw * dv - dw * r + r.cross(dv));
    auto rotate = [&](const Vec3f& x) -> Vec3f { return x + h * r.cross(r.cross(x) + rw * x); };
    Eigen::Matrix3f s;
    if (!rigid) {
      s.setZero();
      for (std::size_t i = 0; i < k; ++i) {
        const float w = job.weights[v * k + i];
        if (w != 0.0f) s += w * dqs[std::min<std::uint32_t>(job.joints[v * k + i], last)].stretch;
      }
    }
    const Vec3f p = rigid ? in_p[v] : Vec3f(s * in_p[v]);
    out_p[v] = rotate(p) + t;
    if (normals) {
      const Vec3f nn = rigid ? in_n[v] : Vec3f(core::Cofactor(s) * in_n[v]);
      out_n[v] = core::SafeNormalized(rotate(nn));
    }
    if (tangents) {
      const Vec4f& tg = in_t[v];
      const Vec3f x = core::SafeNormalized(rotate(rigid ? Vec3f(tg.head<3>()) : Vec3f(s * tg.head<3>())));
      out_t[v] = Vec4f(x.x(), x.y(), x.z(), tg.w());
    }
  }
}

}  // namespace exo::rig::detail
