// Internal: the interface between CageJob (cage.cpp) and the AVX2 build of the compressed
// layout's kernel (cage_kernel_avx2.cpp). Plain pointers only, so the AVX2 translation unit
// includes no Eigen or standard library inline code (exo/core/cpu.h).
#pragma once

#include <cstddef>

namespace exo::core::cage_detail {

// One low-rank region of the compressed layout (exo/core/cage.h, CageTable), rows [lo, hi) of it.
struct RegionArgs {
  const float* vt = nullptr;      // C·R: V[k·R + q]
  const float* coeff = nullptr;   // the rows' coefficients [α, U] in blocks of 8 rows (padded)
  const float* moved = nullptr;   // C xyz: P', the deformed cage points
  const float* rest = nullptr;    // C xyz: P, the rest cage points
  const float* affine = nullptr;  // 12: M = F·D, M[q·3 + c] (the same for every region)
  const float* rest_points = nullptr;  // the region's rest points, xyz of row l at 3·l
  unsigned char* out = nullptr;        // row l's xyz at out + l·stride (3 floats)
  std::size_t stride = 12;
  std::size_t C = 0, R = 0, rows = 0;  // cage points, rank, the region's rows
  std::size_t lo = 0, hi = 0;          // the rows written, local to the region
};

// x_l = r_l + c_l·G, G = [M; Vᵀ·D] ((R + 4) by 3): G summed over k in order, then each row's
// sum over q in order with fused multiply-adds. Every row is computed the same way whatever
// [lo, hi) is (whole blocks of 8 rows are computed, the rows outside [lo, hi) not written).
void CompressedRegionAvx2(const RegionArgs& args);

}  // namespace exo::core::cage_detail
