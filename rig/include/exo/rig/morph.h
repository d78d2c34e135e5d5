// exo/rig/morph.h — morph targets (glTF blend shapes), applied before skinning.
//
// v' = v + Σ_t w_t Δv_t, n' = normalise(n + Σ_t w_t Δn_t) (glTF 2.0 §3.7.2.2). Weights with value
// 0 are skipped, so a mesh at its default weights costs one copy.
#pragma once

#include <cstddef>
#include <span>

#include "exo/core/job.h"
#include "exo/core/mesh.h"

namespace exo::rig {

using core::Vec3f;

/// The morph job (exo/core/job.h's contract): vertex v of [begin, end) gets
/// in_positions[v] + Σ_t weights[t]·position_deltas[t·#V + v], and likewise its normal when
/// normals are given (renormalised when a normal delta was added). Positions and normals are
/// strided spans; an output may be its input itself (same memory and stride: morphing in place)
/// but may not overlap it otherwise.
struct MorphJob {
  std::span<const float> weights;            ///< #T
  std::span<const Vec3f> position_deltas;    ///< #T·#V target-major: target t, vertex v at t·#V + v
  std::span<const Vec3f> normal_deltas;      ///< empty, or like position_deltas

  core::StridedSpan<const Vec3f> in_positions;  ///< #V
  core::StridedSpan<Vec3f> out_positions;       ///< #V; may be in_positions itself
  core::StridedSpan<const Vec3f> in_normals;    ///< empty, or #V
  core::StridedSpan<Vec3f> out_normals;         ///< empty, or #V; may be in_normals itself

  std::size_t begin = 0, end = core::kJobEnd;  ///< the vertices morphed

  bool Validate(const char** reason = nullptr) const;
  bool Run() const;
  std::size_t size() const { return in_positions.size(); }
  MorphJob Slice(std::size_t b, std::size_t e) const { return core::SliceOf(*this, b, e); }
};

}  // namespace exo::rig
