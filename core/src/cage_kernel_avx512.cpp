// The AVX-512 build of the int16 regions of the compressed cage layout (cage_kernel.h), compiled
// between EXO_AVX512_BEGIN and EXO_AVX512_END (exo/core/cpu.h); cage.cpp calls it only when
// core::CpuHasAvx512(). The projection is the AVX2 build's (cage_kernel_quant_impl.h); the rows
// go 16 to a vector (one 16-row block of Û), 32 at a time, with the AVX2 build's operations in
// every lane: the same bits.
#include <cstddef>
#include <cstdint>

#include "cage_kernel.h"
#include "exo/core/cpu.h"

#if EXO_AVX512_BUILD
#include <immintrin.h>

EXO_AVX512_BEGIN
namespace exo::core::cage_detail {
namespace {

constexpr std::size_t kMaxQ = 160 + 16;         // CageTable::kMaxRank, and a vector of slack

#include "cage_kernel_quant_impl.h"

// G with 16 ranks to a vector, up to 64 ranks per pass over the cage points (one pass for ranks
// up to 64): lane q is the AVX2 build's sum (cage_kernel_quant_impl.h) in the same order.
template <int NC>
void ProjectPass(const QuantRegionArgs& a, std::size_t R8, std::size_t q0, float* gx, float* gy, float* gz) {
  __m512 ax[NC], ay[NC], az[NC];
  __mmask16 mask[NC];
  for (int c = 0; c < NC; ++c) {
    ax[c] = ay[c] = az[c] = _mm512_setzero_ps();
    const std::size_t at = q0 + 16 * static_cast<std::size_t>(c);
    const std::size_t n = R8 - at < 16 ? R8 - at : 16;
    mask[c] = static_cast<__mmask16>((1u << n) - 1u);
  }
  StreamPrefetch ahead(a.vq, a.vq + a.C * R8, a.C);
  for (std::size_t k = 0; k < a.C; ++k) {
    float dk[3];
    const float* d = a.residual ? a.residual + 3 * k : (QuantResidual(a, k, dk), dk);
    const __m512 dx = _mm512_set1_ps(d[0]), dy = _mm512_set1_ps(d[1]), dz = _mm512_set1_ps(d[2]);
    const std::int16_t* v = a.vq + k * R8 + q0;
    ahead.Step();
    for (int c = 0; c < NC; ++c) {
      const __m256i w = _mm256_maskz_loadu_epi16(mask[c], v + 16 * c);
      const __m512 vv = _mm512_maskz_cvtepi32_ps(0xffff, _mm512_maskz_cvtepi16_epi32(0xffff, w));
      ax[c] = _mm512_fmadd_ps(vv, dx, ax[c]);
      ay[c] = _mm512_fmadd_ps(vv, dy, ay[c]);
      az[c] = _mm512_fmadd_ps(vv, dz, az[c]);
    }
  }
  for (int c = 0; c < NC; ++c) {
    _mm512_storeu_ps(gx + q0 + 16 * static_cast<std::size_t>(c), ax[c]);
    _mm512_storeu_ps(gy + q0 + 16 * static_cast<std::size_t>(c), ay[c]);
    _mm512_storeu_ps(gz + q0 + 16 * static_cast<std::size_t>(c), az[c]);
  }
}

void Project512(const QuantRegionArgs& a, float* gx, float* gy, float* gz) {
  const std::size_t R8 = (a.R + 7) / 8 * 8;
  for (std::size_t q0 = 0; q0 < R8; q0 += 64) {
    switch ((R8 - q0 + 15) / 16) {
      case 1: ProjectPass<1>(a, R8, q0, gx, gy, gz); break;
      case 2: ProjectPass<2>(a, R8, q0, gx, gy, gz); break;
      case 3: ProjectPass<3>(a, R8, q0, gx, gy, gz); break;
      default: ProjectPass<4>(a, R8, q0, gx, gy, gz); break;
    }
  }
  ScaleRanks(a, gx, gy, gz);
}

// Lane i of x, y, z from 16 xyz triples in three vectors (AoS → SoA) and back.
struct Transpose16 {
  __m512i ab[3], abc[3], xy[3], xyz[3];
  Transpose16() {
    alignas(64) std::int32_t t[3][16], u[3][16], v[3][16], w[3][16];
    for (int c = 0; c < 3; ++c)
      for (int i = 0; i < 16; ++i) {
        const int e = 3 * i + c;  // element of the 48 floats a, b, c
        // Step 1 (a, b): elements below 32; the rest of the lanes taken in step 2 from c.
        t[c][i] = e < 32 ? e : 0;
        u[c][i] = e < 32 ? i : 16 + (e - 32);
      }
    for (int o = 0; o < 3; ++o)
      for (int j = 0; j < 16; ++j) {
        const int e = 16 * o + j, i = e / 3, c = e % 3;  // output element e is component c of lane i
        // Step 1 (x, y): components 0 and 1; step 2 brings z.
        v[o][j] = c == 0 ? i : c == 1 ? 16 + i : 0;
        w[o][j] = c == 2 ? 16 + i : j;
      }
    for (int c = 0; c < 3; ++c) {
      ab[c] = _mm512_load_si512(t[c]);
      abc[c] = _mm512_load_si512(u[c]);
      xy[c] = _mm512_load_si512(v[c]);
      xyz[c] = _mm512_load_si512(w[c]);
    }
  }
};

// Blocks [b, b + 16·NB) of an int16 region (b a multiple of 16), the rows in [lo, hi) written.
// `direct`: every row of the blocks is in [lo, hi) and the output is packed: the rest points are
// read and the outputs written as whole vectors (transposed in registers); otherwise gathered and
// written row by row. The same bits either way.
template <int NB>
void QuantBlocks(const QuantRegionArgs& a, std::size_t b, const float* gx, const float* gy, const float* gz,
                 const Transpose16& tr) {
  const std::size_t R = a.R;
  const float* M = a.affine;
  const bool direct = a.stride == 12 && b >= a.lo && b + 16 * NB <= a.hi;
  const __m512 ox = _mm512_set1_ps(a.origin[0]), oy = _mm512_set1_ps(a.origin[1]), oz = _mm512_set1_ps(a.origin[2]);
  __m512 x[NB], y[NB], z[NB];
  __m512 rv[NB][3];
  const std::int16_t* u = a.uq + b * R;
  for (int j = 0; j < NB; ++j) {
    const std::size_t row0 = b + 16 * static_cast<std::size_t>(j);
    const float* base = a.rest_points + 3 * row0;
    __m512 px, py, pz;
    if (direct) {
      for (int c = 0; c < 3; ++c) rv[j][c] = _mm512_loadu_ps(base + 16 * c);
      px = _mm512_permutex2var_ps(_mm512_permutex2var_ps(rv[j][0], tr.ab[0], rv[j][1]), tr.abc[0], rv[j][2]);
      py = _mm512_permutex2var_ps(_mm512_permutex2var_ps(rv[j][0], tr.ab[1], rv[j][1]), tr.abc[1], rv[j][2]);
      pz = _mm512_permutex2var_ps(_mm512_permutex2var_ps(rv[j][0], tr.ab[2], rv[j][1]), tr.abc[2], rv[j][2]);
    } else {
      const __m512i idx = _mm512_setr_epi32(0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30, 33, 36, 39, 42, 45);
      const std::size_t valid = row0 >= a.rows ? 0 : (a.rows - row0 < 16 ? a.rows - row0 : 16);
      const __mmask16 mask = static_cast<__mmask16>((1u << valid) - 1u);
      px = _mm512_mask_i32gather_ps(_mm512_setzero_ps(), mask, idx, base, 4);
      py = _mm512_mask_i32gather_ps(_mm512_setzero_ps(), mask, idx, base + 1, 4);
      pz = _mm512_mask_i32gather_ps(_mm512_setzero_ps(), mask, idx, base + 2, 4);
    }
    px = _mm512_sub_ps(px, ox);
    py = _mm512_sub_ps(py, oy);
    pz = _mm512_sub_ps(pz, oz);
    // M_c + (r − o)·M_1..3,c per component (no pointers to the accumulators: they stay in registers).
    auto fit = [&](int c) {
      const __m512 v = _mm512_fmadd_ps(px, _mm512_set1_ps(M[3 + c]), _mm512_set1_ps(M[c]));
      return _mm512_fmadd_ps(pz, _mm512_set1_ps(M[9 + c]), _mm512_fmadd_ps(py, _mm512_set1_ps(M[6 + c]), v));
    };
    x[j] = fit(0);
    y[j] = fit(1);
    z[j] = fit(2);
  }
  // The blocks' Û (NB·16·R values, read NB·16 a step), and after them the next blocks' or region's.
  StreamPrefetch ahead(u, u + NB * 16 * R, R);
  for (std::size_t q = 0; q < R; ++q) {
    const __m512 g0 = _mm512_set1_ps(gx[q]), g1 = _mm512_set1_ps(gy[q]), g2 = _mm512_set1_ps(gz[q]);
    ahead.Step();
    for (int j = 0; j < NB; ++j) {
      const __m256i w = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(u + static_cast<std::size_t>(j) * 16 * R + 16 * q));
      const __m512 uu = _mm512_maskz_cvtepi32_ps(0xffff, _mm512_maskz_cvtepi16_epi32(0xffff, w));
      x[j] = _mm512_fmadd_ps(uu, g0, x[j]);
      y[j] = _mm512_fmadd_ps(uu, g1, y[j]);
      z[j] = _mm512_fmadd_ps(uu, g2, z[j]);
    }
  }
  if (direct) {
    for (int j = 0; j < NB; ++j) {
      float* o = reinterpret_cast<float*>(a.out + (b + 16 * static_cast<std::size_t>(j)) * 12);
      for (int c = 0; c < 3; ++c) {
        const __m512 s = _mm512_permutex2var_ps(_mm512_permutex2var_ps(x[j], tr.xy[c], y[j]), tr.xyz[c], z[j]);
        _mm512_storeu_ps(o + 16 * c, _mm512_add_ps(rv[j][c], s));
      }
    }
    return;
  }
  WriteLanes(a, b, x, y, z);
}

// Dense blocks: 4 blocks of 4 rows to a vector (16 rows); lane i is row l0 + i's sum in k order
// (a multiply, then an add), as DenseBlocks128 sums the last 1–3 blocks.
void DenseGroup16(const DenseArgs& a, std::size_t l0) {
  const std::size_t C = a.C;
  const float* w = a.w + l0 * C;  // block l0 / 4 starts at (l0 / 4)·4·C
  StreamPrefetch ahead(w, w + 16 * C, C);
  __m512 x[1] = {_mm512_setzero_ps()}, y[1] = {x[0]}, z[1] = {x[0]};
  for (std::size_t k = 0; k < C; ++k) {
    ahead.Step();
    const float* wk = w + 4 * k;
    __m512 v = _mm512_castps128_ps512(_mm_loadu_ps(wk));
    v = _mm512_insertf32x4(v, _mm_loadu_ps(wk + 4 * C), 1);
    v = _mm512_insertf32x4(v, _mm_loadu_ps(wk + 8 * C), 2);
    v = _mm512_insertf32x4(v, _mm_loadu_ps(wk + 12 * C), 3);
    x[0] = _mm512_add_ps(x[0], _mm512_mul_ps(v, _mm512_set1_ps(a.d[3 * k])));
    y[0] = _mm512_add_ps(y[0], _mm512_mul_ps(v, _mm512_set1_ps(a.d[3 * k + 1])));
    z[0] = _mm512_add_ps(z[0], _mm512_mul_ps(v, _mm512_set1_ps(a.d[3 * k + 2])));
  }
  WriteLanes(a, l0, x, y, z);
}

}  // namespace

void DenseRowsAvx512(const DenseArgs& a) {
  std::size_t l = a.lo;
  for (; l + 16 <= a.hi; l += 16) DenseGroup16(a, l);
  switch ((a.hi - l) / 4) {
    case 1: DenseBlocks128<1>(a, l); break;
    case 2: DenseBlocks128<2>(a, l); break;
    case 3: DenseBlocks128<3>(a, l); break;
    default: break;
  }
}

void QuantizedRegionAvx512(const QuantRegionArgs& a) {
  alignas(64) float gx[kMaxQ], gy[kMaxQ], gz[kMaxQ];
  Project512(a, gx, gy, gz);
  const Transpose16 tr;
  std::size_t b = a.lo / 16 * 16;
  while (b < a.hi) {
    if (b + 48 < a.hi) {
      QuantBlocks<4>(a, b, gx, gy, gz, tr);
      b += 64;
    } else if (b + 16 < a.hi) {
      QuantBlocks<2>(a, b, gx, gy, gz, tr);
      b += 32;
    } else {
      QuantBlocks<1>(a, b, gx, gy, gz, tr);
      b += 16;
    }
  }
}

}  // namespace exo::core::cage_detail
EXO_AVX512_END

#else

namespace exo::core::cage_detail {
void DenseRowsAvx512(const DenseArgs&) {}
void QuantizedRegionAvx512(const QuantRegionArgs&) {}
}  // namespace exo::core::cage_detail

#endif
