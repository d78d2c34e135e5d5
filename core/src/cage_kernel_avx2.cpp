// The AVX2 + FMA build of the compressed cage layout's kernel (cage_kernel.h), compiled for those
// instructions between EXO_AVX2_BEGIN and EXO_AVX2_END (exo/core/cpu.h); cage.cpp calls it only
// when core::CpuHasAvx2Fma(). Per region: G = [M; Vᵀ·D] with 8 ranks to a vector (D computed per
// cage point as the portable kernel does), then 16 rows at a time (one vector lane per row, the
// region's G broadcast from L1): x_l = r_l + Σ_q c_lq G_q, fused multiply-adds in q order.
#include <cstddef>
#include <cstdint>

#include "cage_kernel.h"
#include "exo/core/cpu.h"

#if EXO_AVX2_BUILD
#include <immintrin.h>

EXO_AVX2_BEGIN
namespace exo::core::cage_detail {
namespace {

constexpr std::size_t kMaxQ = 160 + 4 + 8;  // CageTable::kMaxRank + 4, and a vector of slack

#include "cage_kernel_quant_impl.h"

// The first n (1..8) lanes on.
__m256i FirstLanes(std::size_t n) {
  static const std::int32_t m[16] = {-1, -1, -1, -1, -1, -1, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0};
  return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(m + 8 - n));
}

// G rows 4 + q0 .. 4 + q0 + n of Vᵀ·D (n ≤ 8·NC): NC vectors of 8 ranks, summed over k in order.
// With NC ≤ 2 the even and odd k go to two sums (more chains in flight), added at the end.
template <int NC>
void ProjectChunks(const RegionArgs& a, std::size_t q0, std::size_t n, float* gx, float* gy, float* gz) {
  constexpr int kSets = NC <= 2 ? 2 : 1;
  __m256 ax[kSets][NC], ay[kSets][NC], az[kSets][NC];
  __m256i mask[NC];
  for (int c = 0; c < NC; ++c) {
    const std::size_t done = 8 * static_cast<std::size_t>(c);
    mask[c] = FirstLanes(n - done < 8 ? n - done : 8);
    for (int s = 0; s < kSets; ++s) ax[s][c] = ay[s][c] = az[s][c] = _mm256_setzero_ps();
  }
  const std::size_t C = a.C, R = a.R;
  std::size_t k = 0;
  StreamPrefetch ahead(a.vt, a.vt + C * R, C);
  for (; k + static_cast<std::size_t>(kSets) <= C; k += kSets)
    for (int s = 0; s < kSets; ++s) {
      const std::size_t kk = k + static_cast<std::size_t>(s);
      const float* m = a.moved + 3 * kk;
      const float* p = a.rest + 3 * kk;
      const __m256 dx = _mm256_set1_ps(m[0] - p[0]), dy = _mm256_set1_ps(m[1] - p[1]), dz = _mm256_set1_ps(m[2] - p[2]);
      const float* v = a.vt + kk * R + q0;
      ahead.Step();
      for (int c = 0; c < NC; ++c) {
        const __m256 vv = _mm256_maskload_ps(v + 8 * c, mask[c]);
        ax[s][c] = _mm256_fmadd_ps(vv, dx, ax[s][c]);
        ay[s][c] = _mm256_fmadd_ps(vv, dy, ay[s][c]);
        az[s][c] = _mm256_fmadd_ps(vv, dz, az[s][c]);
      }
    }
  for (; k < C; ++k) {  // kSets = 2 and C odd: the last k into the first sum
    const float* m = a.moved + 3 * k;
    const float* p = a.rest + 3 * k;
    const __m256 dx = _mm256_set1_ps(m[0] - p[0]), dy = _mm256_set1_ps(m[1] - p[1]), dz = _mm256_set1_ps(m[2] - p[2]);
    const float* v = a.vt + k * R + q0;
    for (int c = 0; c < NC; ++c) {
      const __m256 vv = _mm256_maskload_ps(v + 8 * c, mask[c]);
      ax[0][c] = _mm256_fmadd_ps(vv, dx, ax[0][c]);
      ay[0][c] = _mm256_fmadd_ps(vv, dy, ay[0][c]);
      az[0][c] = _mm256_fmadd_ps(vv, dz, az[0][c]);
    }
  }
  for (int c = 0; c < NC; ++c) {
    __m256 x = ax[0][c], y = ay[0][c], z = az[0][c];
    if constexpr (kSets == 2) {
      x = _mm256_add_ps(x, ax[1][c]);
      y = _mm256_add_ps(y, ay[1][c]);
      z = _mm256_add_ps(z, az[1][c]);
    }
    _mm256_storeu_ps(gx + 4 + q0 + 8 * static_cast<std::size_t>(c), x);
    _mm256_storeu_ps(gy + 4 + q0 + 8 * static_cast<std::size_t>(c), y);
    _mm256_storeu_ps(gz + 4 + q0 + 8 * static_cast<std::size_t>(c), z);
  }
}

// Rows [b, b + 8·NB) of the region's blocks (NB = 1 or 2), those in [lo, hi) written.
template <int NB>
void Rows(const RegionArgs& a, std::size_t b, const float* gx, const float* gy, const float* gz) {
  const std::size_t Q = a.R + 4;
  const float* c = a.coeff + b * Q;  // block b / 8 starts at (b / 8)·8·Q
  __m256 x[NB], y[NB], z[NB];
  for (int j = 0; j < NB; ++j) x[j] = y[j] = z[j] = _mm256_setzero_ps();
  // The blocks' coefficients (8·NB·Q floats, read 8·NB a step), then the next blocks' or the next
  // region's Vᵀ and coefficients, which follow in the table.
  StreamPrefetch ahead(c, c + 8 * NB * Q, Q);
  for (std::size_t q = 0; q < Q; ++q) {
    ahead.Step();
    const __m256 g0 = _mm256_broadcast_ss(gx + q), g1 = _mm256_broadcast_ss(gy + q), g2 = _mm256_broadcast_ss(gz + q);
    for (int j = 0; j < NB; ++j) {
      const __m256 u = _mm256_loadu_ps(c + static_cast<std::size_t>(j) * 8 * Q + 8 * q);
      x[j] = _mm256_fmadd_ps(u, g0, x[j]);
      y[j] = _mm256_fmadd_ps(u, g1, y[j]);
      z[j] = _mm256_fmadd_ps(u, g2, z[j]);
    }
  }
  WriteLanes(a, b, x, y, z);
}


// Rows [b, b + 8·NH) of an int16 region (b a multiple of 8; half-blocks of the 16-row blocks),
// those in [lo, hi) written.
template <int NH>
void QuantRows(const QuantRegionArgs& a, std::size_t b, const float* gx, const float* gy, const float* gz) {
  const std::size_t R = a.R;
  const float* M = a.affine;
  const __m256i idx = _mm256_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21);
  const __m256 ox = _mm256_set1_ps(a.origin[0]), oy = _mm256_set1_ps(a.origin[1]), oz = _mm256_set1_ps(a.origin[2]);
  __m256 x[NH], y[NH], z[NH];
  const std::int16_t* u[NH];
  for (int h = 0; h < NH; ++h) {
    const std::size_t row0 = b + 8 * static_cast<std::size_t>(h);
    u[h] = a.uq + row0 / 16 * 16 * R + row0 % 16;
    const std::size_t valid = row0 >= a.rows ? 0 : (a.rows - row0 < 8 ? a.rows - row0 : 8);
    const __m256 mask = _mm256_castsi256_ps(valid ? FirstLanes(valid) : _mm256_setzero_si256());
    const float* base = a.rest_points + 3 * row0;
    const __m256 px = _mm256_sub_ps(_mm256_mask_i32gather_ps(_mm256_setzero_ps(), base, idx, mask, 4), ox);
    const __m256 py = _mm256_sub_ps(_mm256_mask_i32gather_ps(_mm256_setzero_ps(), base + 1, idx, mask, 4), oy);
    const __m256 pz = _mm256_sub_ps(_mm256_mask_i32gather_ps(_mm256_setzero_ps(), base + 2, idx, mask, 4), oz);
    // M_c + (r − o)·M_1..3,c per component (no pointers to the accumulators: they stay in registers).
    auto fit = [&](int c) {
      const __m256 v = _mm256_fmadd_ps(px, _mm256_set1_ps(M[3 + c]), _mm256_set1_ps(M[c]));
      return _mm256_fmadd_ps(pz, _mm256_set1_ps(M[9 + c]), _mm256_fmadd_ps(py, _mm256_set1_ps(M[6 + c]), v));
    };
    x[h] = fit(0);
    y[h] = fit(1);
    z[h] = fit(2);
  }
  // Û of the rows [b, b + 8·NH): 8·NH·R values read 8·NH a step (as a linear stream from b·R: the
  // half-blocks of a block share their lines, the calls' streams follow one another).
  StreamPrefetch ahead(a.uq + b * R, a.uq + (b + 8 * NH) * R, R);
  for (std::size_t q = 0; q < R; ++q) {
    const __m256 g0 = _mm256_broadcast_ss(gx + q), g1 = _mm256_broadcast_ss(gy + q), g2 = _mm256_broadcast_ss(gz + q);
    ahead.Step();
    for (int h = 0; h < NH; ++h) {
      const __m256 uu =
          _mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(u[h] + 16 * q))));
      x[h] = _mm256_fmadd_ps(uu, g0, x[h]);
      y[h] = _mm256_fmadd_ps(uu, g1, y[h]);
      z[h] = _mm256_fmadd_ps(uu, g2, z[h]);
    }
  }
  WriteLanes(a, b, x, y, z);
}

// Dense blocks: 2 blocks of 4 rows to a vector (8 rows), NV vectors a step; lane i is row l0 + i's
// sum in k order (a multiply, then an add), as DenseBlocks128 sums a last block.
template <int NV>
void DenseGroup(const DenseArgs& a, std::size_t l0) {
  const std::size_t C = a.C;
  const float* w = a.w + l0 * C;  // block l0 / 4 starts at (l0 / 4)·4·C
  StreamPrefetch ahead(w, w + 8 * NV * C, C);
  __m256 x[NV], y[NV], z[NV];
  for (int j = 0; j < NV; ++j) x[j] = y[j] = z[j] = _mm256_setzero_ps();
  for (std::size_t k = 0; k < C; ++k) {
    ahead.Step();
    const __m256 dx = _mm256_set1_ps(a.d[3 * k]), dy = _mm256_set1_ps(a.d[3 * k + 1]), dz = _mm256_set1_ps(a.d[3 * k + 2]);
    for (int j = 0; j < NV; ++j) {
      const float* wk = w + static_cast<std::size_t>(j) * 8 * C + 4 * k;
      const __m256 v = _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(wk)), _mm_loadu_ps(wk + 4 * C), 1);
      x[j] = _mm256_add_ps(x[j], _mm256_mul_ps(v, dx));
      y[j] = _mm256_add_ps(y[j], _mm256_mul_ps(v, dy));
      z[j] = _mm256_add_ps(z[j], _mm256_mul_ps(v, dz));
    }
  }
  WriteLanes(a, l0, x, y, z);
}

}  // namespace

void DenseRowsAvx2(const DenseArgs& a) {
  std::size_t l = a.lo;
  for (; l + 16 <= a.hi; l += 16) DenseGroup<2>(a, l);
  if (l + 8 <= a.hi) {
    DenseGroup<1>(a, l);
    l += 8;
  }
  if (l < a.hi) DenseBlocks128<1>(a, l);
}

void QuantizedRegionAvx2(const QuantRegionArgs& a) {
  alignas(32) float gx[kMaxQ], gy[kMaxQ], gz[kMaxQ];
  QuantProject(a, gx, gy, gz);
  std::size_t b = a.lo / 8 * 8;
  while (b < a.hi) {
    if (b + 16 < a.hi) {  // 3 half-blocks: 9 accumulators, 3 broadcasts, one value (4 would spill)
      QuantRows<3>(a, b, gx, gy, gz);
      b += 24;
    } else if (b + 8 < a.hi) {
      QuantRows<2>(a, b, gx, gy, gz);
      b += 16;
    } else {
      QuantRows<1>(a, b, gx, gy, gz);
      b += 8;
    }
  }
}

void CompressedRegionAvx2(const RegionArgs& a) {
  alignas(32) float gx[kMaxQ], gy[kMaxQ], gz[kMaxQ];
  for (std::size_t q = 0; q < 4; ++q) {
    gx[q] = a.affine[3 * q];
    gy[q] = a.affine[3 * q + 1];
    gz[q] = a.affine[3 * q + 2];
  }
  for (std::size_t q0 = 0; q0 < a.R; q0 += 32) {
    const std::size_t n = a.R - q0 < 32 ? a.R - q0 : 32;
    switch ((n + 7) / 8) {
      case 1: ProjectChunks<1>(a, q0, n, gx, gy, gz); break;
      case 2: ProjectChunks<2>(a, q0, n, gx, gy, gz); break;
      case 3: ProjectChunks<3>(a, q0, n, gx, gy, gz); break;
      default: ProjectChunks<4>(a, q0, n, gx, gy, gz); break;
    }
  }
  std::size_t b = a.lo / 8 * 8;
  while (b < a.hi) {
    if (b + 8 < a.hi) {  // the next block has rows to write too (and is within the padded rows)
      Rows<2>(a, b, gx, gy, gz);
      b += 16;
    } else {
      Rows<1>(a, b, gx, gy, gz);
      b += 8;
    }
  }
}

}  // namespace exo::core::cage_detail
EXO_AVX2_END

#else

namespace exo::core::cage_detail {
void DenseRowsAvx2(const DenseArgs&) {}
void CompressedRegionAvx2(const RegionArgs&) {}
void QuantizedRegionAvx2(const QuantRegionArgs&) {}
}  // namespace exo::core::cage_detail

#endif
