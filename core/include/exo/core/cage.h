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
#include "exo/core/table.h"

namespace exo::core {

/// The bind table. Three layouts of W: dense, CSR (rows of nonzeros) or compressed (regions).
/// The exact bind picks CSR when it saves memory and time (see docs/deform-spec.md, "cage"). The
/// dense layout keeps rows in blocks of kRowBlock: weights[(i / 4)·4·#C + 4·k + i % 4] is W_ik,
/// so the runtime reads the weights of four rows for one cage point as one vector; #B is padded
/// with zero rows to a multiple of 4.
///
/// Compressed (region_offsets not empty; dense false, no CSR arrays): rows in regions of
/// kRegionRows (the last one shorter). W ≈ α·F + U·Vᵀ per region: F (4 by #C, `affine_fit`) is
/// (AᵀA)⁻¹Aᵀ for A = [1, P − o] (#C by 4, o = AffineOrigin(), the mean rest cage point in float),
/// so F·D is the least-squares affine fit of the cage displacements D; V (#C by r, region_rank)
/// spans what W has beyond the affine part. A region of rank −1 stores its rows exactly, dense in
/// blocks of kRowBlock as above. The others come in two encodings (region_quantized):
///  - float (0): α_i (4) = W_i·A are the row's affine moments, kept exactly (Vᵀ·A = 0); from
///    weights[region_offsets[j]], Vᵀ as #C groups of r floats (V[k·r + q]), then the rows'
///    coefficients c_i = [α_i, U_i] (r + 4 floats) in blocks of kLaneRows rows: coefficient q of
///    row i at [(i' / 8)·8·(r + 4) + 8·q + i' % 8], i' = i − first row of the region (rows padded
///    to a multiple of 8 with zeros).
///  - int16 (1, rank ≥ 1): α_i = [1, r_i − o] (the affine moments of a row that reproduces affine
///    maps: every point inside the cage), derived from the rest point, not stored; V and U are
///    16-bit integers with one float scale per rank: from weights[region_offsets[j]] the r scales
///    s_q, and from quantized[region_quantized_offsets[j]] V̂ as #C groups of RoundUp(r, 8) (V̂[k·r8
///    + q], zeros beyond r), then Û in blocks of kQuantRows rows: Û_i'q at [(i' / 16)·16·r + 16·q +
///    i' % 16] (rows padded to a multiple of 16 with zeros). The row is w_i = α_i·F + Σ_q Û_iq s_q
///    V̂_qᵀ(I − A·F): the runtime projects the displacements' residual D − A·(F·D) on V̂, so
///    affine maps of the cage stay affine maps of the points whatever V̂'s rounding.
struct CageTable {
  static constexpr std::size_t kRowBlock = 4;
  static constexpr std::size_t kRegionRows = 256;  ///< rows per region of the compressed layout
  static constexpr std::size_t kLaneRows = 8;      ///< rows per coefficient block (one vector lane per row)
  static constexpr std::size_t kQuantRows = 16;    ///< rows per block of the int16 coefficients
  static constexpr int kMaxRank = 160;             ///< largest rank of a compressed region
  Table<Vec3f> rest_cage_points;  ///< #C by 3: P, the rest coarse cage points (world)
  Table<Vec3f> rest_points;       ///< #B by 3: r, the bound points at rest (world)
  bool dense = true;
  Table<float> weights;             ///< dense: padded #B·#C in row blocks; CSR: the nonzeros, row by row
  Table<std::int32_t> row_offsets;  ///< CSR: #B+1 offsets into weights and columns; dense: empty
  Table<std::int32_t> columns;      ///< CSR: coarse cage point of each nonzero; dense: empty
  // Compressed layout (empty otherwise).
  Table<std::int32_t> region_rank;      ///< #regions: −1 exact dense rows, else the rank r
  Table<std::uint64_t> region_offsets;  ///< #regions+1 offsets into weights
  Table<float> affine_fit;              ///< 4·#C: F, row-major (F[q·#C + k])
  Table<std::uint8_t> region_quantized;          ///< #regions: 1 int16 encoding, 0 float (or exact rows)
  Table<std::uint64_t> region_quantized_offsets; ///< #regions+1 offsets into quantized
  Table<std::int16_t> quantized;                 ///< the int16 regions' V̂ and Û

  bool compressed() const { return !region_offsets.empty(); }
  std::size_t region_count() const { return (point_count() + kRegionRows - 1) / kRegionRows; }

  std::size_t point_count() const { return rest_points.size(); }
  std::size_t cage_point_count() const { return rest_cage_points.size(); }
  /// Stored weights (dense: padded #B·#C, zeros included; CSR: the nonzeros; compressed: the
  /// floats and int16 values of the regions).
  std::size_t nonzeros() const {
    return compressed() ? weights.size() + quantized.size() : dense ? weights.size() : columns.size();
  }
  /// #B rounded up to a multiple of kRowBlock (the rows of the dense layout).
  std::size_t padded_point_count() const { return (point_count() + kRowBlock - 1) / kRowBlock * kRowBlock; }
  /// Index of W_ik in the dense layout.
  std::size_t DenseIndex(std::size_t i, std::size_t k) const {
    return (i / kRowBlock) * kRowBlock * cage_point_count() + kRowBlock * k + i % kRowBlock;
  }
  /// W_ik in any layout (CSR: a scan of the row; compressed: the row's α·F + U·Vᵀ, in double
  /// rounded to float). For tests and tools, not for kernels.
  float Weight(std::size_t i, std::size_t k) const;
  /// o, the mean rest cage point as the runtime computes it (float, summed in order of k).
  Vec3f AffineOrigin() const;
  /// Row i of W (#C values) in any layout, in double (compressed: O(#C·r)). For tests and tools.
  void RowWeights(std::size_t i, std::span<double> out) const;
  /// Bytes held by the table's arrays.
  std::size_t bytes() const;
  /// Full check of the contents (sizes, monotone offsets, columns in range, finite weights).
  /// O(nonzeros): call once after loading or binding, not per frame.
  bool IsValid(std::string* error) const;
};

/// Floats a region of the compressed layout holds: `rows` rows of rank r (−1: exact dense rows),
/// float encoding, or int16 (`quantized`: the r scales).
std::size_t CageRegionFloats(std::size_t rows, int rank, std::size_t cage_points, bool quantized = false);
/// Int16 values an int16-encoded region holds (0 for the other encodings).
std::size_t CageRegionQuantized(std::size_t rows, int rank, std::size_t cage_points, bool quantized);

/// The kernel of the compressed layout's low-rank regions. Float encoding: the AVX2 build sums
/// with fused multiply-adds, 8 ranks or 8 rows to a vector; the portable one with separate
/// multiplies and adds: they agree within float rounding (|Δx| ≤ 2⁻²²·((#C + 2)·Σ_q |c_q| Σ_k |V_kq| |D_k| +
/// (r + 6)·Σ_q |c_q| |G_q| + |r_i|), tested; on the arm's cage they meet within 1e-6 of the cage's
/// size, tested too). Int16 encoding: the AVX2 build (8 rows to a vector) and the AVX-512 build
/// (16, when core::CpuHasAvx512()) do the same fused multiply-adds in every lane and give the same
/// bits; the portable one sums with separate multiplies and adds; on the arm's cage, bent and
/// jittered, all three are within 1e-6 of the cage's size of x_i = r_i + Σ_k w_ik D_k evaluated in
/// double with the stored weights (CageTable::RowWeights), tested. Each build is bit for bit the
/// same for any split, and all give the rest points bit for bit for an unmoved cage. Dense rows
/// (the dense layout and the exact regions) have AVX2 and AVX-512 builds (8 and 16 rows to a
/// vector) with the portable kernel's separate multiplies and adds in its order: all three give
/// the same bits, tested. CSR has the portable kernel only.
enum class CageKernel : unsigned char {
  kAuto,      ///< AVX-512 / AVX2 + FMA as exo/core/cpu.h allows, else portable
  kPortable,  ///< the reference
  kAvx2,      ///< the AVX2 build even where AVX-512 runs (when core::CpuHasAvx2Fma(); else portable)
};

/// The cage apply job (exo/core/job.h's contract): bound point i of [begin, end) is written to
/// out_positions[i], x_i = r_i + Σ_k W_ik (P'_k − P_k). out_positions is a strided span (an
/// attribute of an interleaved buffer; packed is the fast path, any stride gives the same bits).
struct CageJob {
  const CageTable* table = nullptr;
  std::span<const Vec3f> cage_points;  ///< #C by 3: P', the deformed coarse cage points (world)
  StridedSpan<Vec3f> out_positions;    ///< #B by 3, world
  std::size_t begin = 0, end = kJobEnd;  ///< the bound points written
  CageKernel kernel = CageKernel::kAuto;

  /// Shapes only (O(1); a compressed table: O(#B / kRegionRows), each region's rank and size): a
  /// table of consistent sizes, #C cage points, #B outputs, the range.
  bool Validate(const char** reason = nullptr) const;
  /// No allocation. False (nothing written) if !Validate().
  bool Run() const;
  std::size_t size() const { return table ? table->point_count() : 0; }
  CageJob Slice(std::size_t b, std::size_t e) const { return SliceOf(*this, b, e); }
};

}  // namespace exo::core
