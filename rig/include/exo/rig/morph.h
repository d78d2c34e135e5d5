// exo/rig/morph.h — morph targets (glTF blend shapes), applied before skinning.
//
// v' = v + Σ_t w_t Δv_t, n' = normalise(n + Σ_t w_t Δn_t) (glTF 2.0 §3.7.2.2). Weights with value
// 0 are skipped, so a mesh at its default weights costs one copy.
#pragma once

#include <cstddef>
#include <span>

#include "exo/core/mesh.h"

namespace exo::rig {

using core::Vec3f;

struct MorphJob {
  std::span<const float> weights;            ///< #T
  /// #T·#N target-major deltas: target t's delta of vertex v at [t·target_stride + first_vertex + v].
  std::span<const Vec3f> position_deltas;
  std::span<const Vec3f> normal_deltas;      ///< empty, or like position_deltas
  std::size_t target_stride = 0;             ///< #N, the vertex count of the whole primitive
  std::size_t first_vertex = 0;              ///< set by Slice

  std::span<const Vec3f> in_positions;       ///< #V
  std::span<Vec3f> out_positions;            ///< #V; may alias in_positions
  std::span<const Vec3f> in_normals;         ///< empty, or #V
  std::span<Vec3f> out_normals;              ///< empty, or #V; may alias in_normals

  bool Validate() const;
  bool Run() const;
  std::size_t size() const { return in_positions.size(); }
  MorphJob Slice(std::size_t begin, std::size_t end) const;
};

}  // namespace exo::rig
