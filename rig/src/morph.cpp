#include "exo/rig/morph.h"

#include "exo/core/job.h"

namespace exo::rig {

bool MorphJob::Validate() const {
  const std::size_t v = in_positions.size(), t = weights.size();
  if (out_positions.size() != v) return false;
  if (first_vertex + v > target_stride && t > 0) return false;
  if (position_deltas.size() != t * target_stride) return false;
  const bool normals = !in_normals.empty() || !out_normals.empty();
  if (normals && (in_normals.size() != v || out_normals.size() != v)) return false;
  if (!normal_deltas.empty() && normal_deltas.size() != t * target_stride) return false;
  return true;
}

MorphJob MorphJob::Slice(std::size_t b, std::size_t e) const {
  MorphJob j = *this;
  j.first_vertex = first_vertex + b;
  j.in_positions = in_positions.subspan(b, e - b);
  j.out_positions = out_positions.subspan(b, e - b);
  if (!in_normals.empty()) {
    j.in_normals = in_normals.subspan(b, e - b);
    j.out_normals = out_normals.subspan(b, e - b);
  }
  return j;
}

bool MorphJob::Run() const {
  if (!Validate()) return false;
  const std::size_t n = in_positions.size();
  const bool normals = !in_normals.empty();
  for (std::size_t i = 0; i < n; ++i) out_positions[i] = in_positions[i];
  if (normals)
    for (std::size_t i = 0; i < n; ++i) out_normals[i] = in_normals[i];
  bool any_normal_delta = false;
  for (std::size_t t = 0; t < weights.size(); ++t) {
    const float w = weights[t];
    if (w == 0.0f) continue;
    const Vec3f* dp = position_deltas.data() + t * target_stride + first_vertex;
    for (std::size_t i = 0; i < n; ++i) out_positions[i] += w * dp[i];
    if (normals && !normal_deltas.empty()) {
      any_normal_delta = true;
      const Vec3f* dn = normal_deltas.data() + t * target_stride + first_vertex;
      for (std::size_t i = 0; i < n; ++i) out_normals[i] += w * dn[i];
    }
  }
  if (any_normal_delta)
    for (std::size_t i = 0; i < n; ++i) out_normals[i] = core::SafeNormalized(out_normals[i]);
  return true;
}

}  // namespace exo::rig
