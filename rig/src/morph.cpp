#include "exo/rig/morph.h"

namespace exo::rig {

bool MorphJob::Validate(const char** reason) const {
  using core::Fail;
  const std::size_t v = size(), t = weights.size();
  if (out_positions.size() != v) return Fail(reason, "out_positions: size differs from in_positions");
  if (position_deltas.size() != t * v) return Fail(reason, "position_deltas: size must be #weights·#V");
  const bool normals = !in_normals.empty() || !out_normals.empty();
  if (normals && (in_normals.size() != v || out_normals.size() != v))
    return Fail(reason, "in_normals, out_normals: must be both empty or both of size #V");
  if (!normal_deltas.empty() && normal_deltas.size() != t * v)
    return Fail(reason, "normal_deltas: size must be #weights·#V (or empty)");
  if (!core::JobRangeIsValid(begin, end, v)) return Fail(reason, "begin, end: not a range of [0, size()]");
  if (!in_positions.stride_is_valid() || !out_positions.stride_is_valid())
    return Fail(reason, "in_positions, out_positions: stride below 12 bytes or not a multiple of 4");
  if (normals && (!in_normals.stride_is_valid() || !out_normals.stride_is_valid()))
    return Fail(reason, "in_normals, out_normals: stride below 12 bytes or not a multiple of 4");
  if (!core::SameOrDisjoint(out_positions, in_positions))
    return Fail(reason, "out_positions: overlaps in_positions without being it");
  if (out_positions.overlaps(in_normals)) return Fail(reason, "out_positions: overlaps in_normals");
  if (normals && !core::SameOrDisjoint(out_normals, in_normals))
    return Fail(reason, "out_normals: overlaps in_normals without being it");
  if (out_normals.overlaps(in_positions) || out_normals.overlaps(out_positions))
    return Fail(reason, "out_normals: overlaps the positions");
  return true;
}

bool MorphJob::Run() const {
  if (!Validate()) return false;
  const core::ResolvedRange r = core::ResolveJobRange(begin, end, size());
  const std::size_t n = size();
  const bool normals = !in_normals.empty();
  // Per vertex, the same sums in the same order (targets in order) whatever the range, so any
  // split gives the same bits; out may be in (each vertex is read before it is written).
  for (std::size_t i = r.begin; i < r.end; ++i) out_positions[i] = in_positions[i];
  if (normals)
    for (std::size_t i = r.begin; i < r.end; ++i) out_normals[i] = in_normals[i];
  bool any_normal_delta = false;
  for (std::size_t t = 0; t < weights.size(); ++t) {
    const float w = weights[t];
    if (w == 0.0f) continue;
    const Vec3f* dp = position_deltas.data() + t * n;
    for (std::size_t i = r.begin; i < r.end; ++i) out_positions[i] += w * dp[i];
    if (normals && !normal_deltas.empty()) {
      any_normal_delta = true;
      const Vec3f* dn = normal_deltas.data() + t * n;
      for (std::size_t i = r.begin; i < r.end; ++i) out_normals[i] += w * dn[i];
    }
  }
  if (any_normal_delta)
    for (std::size_t i = r.begin; i < r.end; ++i) out_normals[i] = core::SafeNormalized(out_normals[i]);
  return true;
}

}  // namespace exo::rig
