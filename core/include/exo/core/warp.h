// exo/core/warp.h — vertex warping: displaced seed vertices drag their
// neighbours with an attenuation of their distance.
//
// Each vertex j moves by Σ_seeds f(u_js)·d_s, with the attenuation (k the shape parameter)
//   f(u) = 1 − u^(k+1)     for k ≥ 0,
//   f(u) = (1 − u)^(−k+1)  for k < 0,
//   f(u) = 0               for u ≥ 1,
// and u the seed-to-vertex distance over the radius (hops i/(n+1), Euclidean or geodesic
// |·|/r; see offline/warp_bind.h). Bind stores, per vertex, the seeds that reach it and their
// weights f(u) (a CSR table, like Far::StencilTable); apply is the multiply-add
//   p'_j = p_j + Σ_e weights[e]·displacements[seeds[e]],   e ∈ [offsets[j], offsets[j+1]),
// so the displacements may change every frame without a new bind.
#pragma once

#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "exo/core/job.h"
#include "exo/core/mesh.h"

namespace exo::core {

/// The attenuation f(u) (above) for u ≥ 0.
inline double WarpFalloff(double u, double k) {
  if (!(u < 1.0)) return 0.0;
  return k >= 0.0 ? 1.0 - std::pow(u, k + 1.0) : std::pow(1.0 - u, -k + 1.0);
}

/// The bind table: for each vertex, the seeds that reach it with their weights.
struct WarpTable {
  std::int32_t seed_count = 0;
  std::vector<std::int32_t> offsets{0};  ///< #V+1; vertex j's entries are [offsets[j], offsets[j+1])
  std::vector<std::int32_t> seeds;       ///< #E seed indices in [0, seed_count), increasing per vertex
  std::vector<float> weights;            ///< #E weights f(u) in (0, 1]

  std::size_t vertex_count() const { return offsets.size() - 1; }
  /// Vertices with at least one entry.
  std::size_t affected_count() const;
  /// False (with a reason) when the arrays are inconsistent.
  bool IsValid(std::string* error) const;
};

/// The warp apply job (exo/core/job.h's contract): vertex j of [begin, end) reads
/// in_positions[j] and its table row j and writes out_positions[j]. Positions are strided spans
/// (packed is the fast path, any stride gives the same bits); out may be in itself (in place) but
/// may not overlap it otherwise.
struct WarpJob {
  const WarpTable* table = nullptr;
  std::span<const Vec3f> displacements;     ///< #S by 3, world, one per seed
  StridedSpan<const Vec3f> in_positions;    ///< #V by 3, world
  StridedSpan<Vec3f> out_positions;         ///< #V by 3, world; may be in_positions itself
  std::size_t begin = 0, end = kJobEnd;     ///< the vertices moved

  /// Checks sizes only (O(1)); the table's own consistency is WarpTable::IsValid, checked at bind.
  bool Validate(const char** reason = nullptr) const;
  bool Run() const;
  std::size_t size() const { return in_positions.size(); }
  WarpJob Slice(std::size_t b, std::size_t e) const { return SliceOf(*this, b, e); }
};

}  // namespace exo::core
