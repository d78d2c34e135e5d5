// exo/core/cage.h — the runtime half of the Catmull-Clark cage deformer (MacCracken & Joy 1996,
// with the refined cage bound by 3D mean value coordinates, Ju, Schaefer & Warren 2005).
//
// The bind (exo/core/offline/cage_bind.h) composes the Catmull-Clark stencils S (coarse cage
// points → refined cage points) with the mean value coordinates B (refined cage points → bound
// points) into one weight matrix W = B·S, #B by #C. Both steps are linear and reproduce affine
// maps, so the runtime is a matrix-vector product. It is written on displacements,
//
//   x_i = r_i + Σ_k W_ik (P'_k − P_k),
//
// with r_i the rest position of bound point i and P_k, P'_k the rest and deformed coarse cage
// points. For a point inside the cage this is exactly W·P' (since W·P = r_i up to the bind's
// rounding) but an undeformed cage gives r_i bit for bit, and the float sum's rounding error
// scales with the displacement, not with the cage's distance from the origin. Points outside the
// cage have a zero row (policy `keep`), a row scaled by the falloff, or the extended coordinates.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "exo/core/job.h"
#include "exo/core/mesh.h"

namespace exo::core {

/// The bind table. Two layouts of W: dense or CSR (rows of nonzeros). The bind picks CSR when it
/// saves memory and time (see docs/deform-spec.md, "cage"). The dense layout keeps rows in blocks
/// of kRowBlock: weights[(i / 4)·4·#C + 4·k + i % 4] is W_ik, so the runtime reads the weights of
/// four rows for one cage point as one vector; #B is padded with zero rows to a multiple of 4.
struct CageTable {
  static constexpr std::size_t kRowBlock = 4;
  std::vector<Vec3f> rest_cage_points;  ///< #C by 3: P, the rest coarse cage points (world)
  std::vector<Vec3f> rest_points;       ///< #B by 3: r, the bound points at rest (world)
  bool dense = true;
  std::vector<float> weights;             ///< dense: padded #B·#C in row blocks; CSR: the nonzeros, row by row
  std::vector<std::int32_t> row_offsets;  ///< CSR: #B+1 offsets into weights and columns; dense: empty
  std::vector<std::int32_t> columns;      ///< CSR: coarse cage point of each nonzero; dense: empty

  std::size_t point_count() const { return rest_points.size(); }
  std::size_t cage_point_count() const { return rest_cage_points.size(); }
  /// Stored weights (dense: padded #B·#C, zeros included; CSR: the nonzeros).
  std::size_t nonzeros() const { return dense ? weights.size() : columns.size(); }
  /// #B rounded up to a multiple of kRowBlock (the rows of the dense layout).
  std::size_t padded_point_count() const { return (point_count() + kRowBlock - 1) / kRowBlock * kRowBlock; }
  /// Index of W_ik in the dense layout.
  std::size_t DenseIndex(std::size_t i, std::size_t k) const {
    return (i / kRowBlock) * kRowBlock * cage_point_count() + kRowBlock * k + i % kRowBlock;
  }
  /// W_ik in either layout (CSR: a scan of the row). For tests and tools, not for kernels.
  float Weight(std::size_t i, std::size_t k) const;
  /// Bytes held by the table's arrays.
  std::size_t bytes() const;
  /// Full check of the contents (sizes, monotone offsets, columns in range, finite weights).
  /// O(nonzeros): call once after loading or binding, not per frame.
  bool IsValid(std::string* error) const;
};

/// The cage apply job (exo/core/job.h's contract): bound point i of [begin, end) is written to
/// out_positions[i], x_i = r_i + Σ_k W_ik (P'_k − P_k). out_positions is a strided span (an
/// attribute of an interleaved buffer; packed is the fast path, any stride gives the same bits).
struct CageJob {
  const CageTable* table = nullptr;
  std::span<const Vec3f> cage_points;  ///< #C by 3: P', the deformed coarse cage points (world)
  StridedSpan<Vec3f> out_positions;    ///< #B by 3, world
  std::size_t begin = 0, end = kJobEnd;  ///< the bound points written

  /// Shapes only (O(1)): a table of consistent sizes, #C cage points, #B outputs, the range.
  bool Validate(const char** reason = nullptr) const;
  /// No allocation. False (nothing written) if !Validate().
  bool Run() const;
  std::size_t size() const { return table ? table->point_count() : 0; }
  CageJob Slice(std::size_t b, std::size_t e) const { return SliceOf(*this, b, e); }
};

}  // namespace exo::core
