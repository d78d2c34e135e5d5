// Internal: the interface between CageJob (cage.cpp) and the AVX2 build of the compressed
// layout's kernel (cage_kernel_avx2.cpp). Plain pointers only, so the AVX2 translation unit
// includes no Eigen or standard library inline code (exo/core/cpu.h).
#pragma once

#include <cstddef>
#include <cstdint>

namespace exo::core::cage_detail {

// What every compressed region's kernel is given: the cage, the affine fit, the rows and where
// they go (exo/core/cage.h, CageTable), rows [lo, hi) of the region.
struct RegionRowsArgs {
  const float* moved = nullptr;   // C xyz: P', the deformed cage points
  const float* rest = nullptr;    // C xyz: P, the rest cage points
  const float* affine = nullptr;  // 12: M = F·D, M[q·3 + c] (the same for every region)
  const float* rest_points = nullptr;  // the region's rest points, xyz of row l at 3·l (rows < `rows` only)
  unsigned char* out = nullptr;        // row l's xyz at out + l·stride (3 floats)
  std::size_t stride = 12;
  std::size_t C = 0, R = 0, rows = 0;  // cage points, rank, the region's rows
  std::size_t lo = 0, hi = 0;          // the rows written, local to the region
};

// Rows of dense weights (exo/core/cage.h: row l's weight for cage point k at w[(l / 4)·4·C + 4·k + l % 4]),
// whole blocks of 4 rows [lo, hi) (lo, hi multiples of 4): x_l = r_l + Σ_k w_lk d_k, summed over
// k in order with separate multiplies and adds (these files are compiled without FMA contraction),
// one vector lane per row: the portable kernel's operations, the same bits.
struct DenseArgs {
  const float* w = nullptr;            // the weights, blocks of 4 rows
  const float* d = nullptr;            // C xyz: d_k = P'_k − P_k
  const float* rest_points = nullptr;  // xyz of row l at 3·l
  unsigned char* out = nullptr;        // row l's xyz at out + l·stride
  std::size_t stride = 12;
  std::size_t C = 0, lo = 0, hi = 0;
};
void DenseRowsAvx2(const DenseArgs& args);
void DenseRowsAvx512(const DenseArgs& args);

// One low-rank region of the float encoding.
struct RegionArgs : RegionRowsArgs {
  const float* vt = nullptr;      // C·R: V[k·R + q]
  const float* coeff = nullptr;   // the rows' coefficients [α, U] in blocks of 8 rows (padded)
};

// x_l = r_l + c_l·G, G = [M; Vᵀ·D] ((R + 4) by 3): G summed over k in order, then each row's
// sum over q in order with fused multiply-adds. Every row is computed the same way whatever
// [lo, hi) is (whole blocks of 8 rows are computed, the rows outside [lo, hi) not written).
void CompressedRegionAvx2(const RegionArgs& args);

// One int16 region.
struct QuantRegionArgs : RegionRowsArgs {
  const std::int16_t* vq = nullptr;  // C·R8: V̂[k·R8 + q], R8 = R rounded up to 8 (zeros beyond R)
  const std::int16_t* uq = nullptr;  // Û in blocks of 16 rows (padded): [(l / 16)·16·R + 16·q + l % 16]
  const float* scales = nullptr;     // R: s_q
  const float* origin = nullptr;     // 3: o (CageTable::AffineOrigin)
  const float* residual = nullptr;   // C xyz: d_k = D_k − (M_0 + (P_k − o)·M_1..3) as cage.cpp computes it,
                                     // or null: computed per region, the same bits (QuantResidual)
};

// x_l = r_l + ((M_0 + (r_l − o)·M_1..3) + Σ_q Û_lq G_q), G_q = s_q·Σ_k V̂_kq (D_k − (M_0 + (P_k − o)·M_1..3)),
// with fused multiply-adds in k and q order. The AVX2 build (8 rows to a vector) and the AVX-512
// build (16) do the same operations in every lane: the same bits. Every row is computed the same
// way whatever [lo, hi) is.
void QuantizedRegionAvx2(const QuantRegionArgs& args);
void QuantizedRegionAvx512(const QuantRegionArgs& args);

}  // namespace exo::core::cage_detail
