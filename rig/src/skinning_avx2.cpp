// LBS with AVX2 + FMA (compiled for those instructions through target attributes; skinning.cpp
// calls it only when the CPU has them).
//
// Per vertex the blended matrix Σ w_i M_i is accumulated two columns per 256-bit register:
// c01 = [col0 | col1], c23 = [col2 | col3] of the column-major 4×4 skinning matrices (row 3 is
// carried along and ignored). Then p' = col0·x + col1·y + col2·z + col3 is
// lo(c01·[x|y] + c23·[z|1]) + hi(...). Normals use the cofactor of the blended 3×3, as the
// portable kernel does.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "skinning_kernels.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>

namespace exo::rig::detail {
namespace {

#define EXO_AVX2 __attribute__((target("avx2,fma")))

EXO_AVX2 inline __m128 Cross(__m128 a, __m128 b) {
  // a × b = (a · b.yzx − a.yzx · b).yzx
  const __m128 a_yzx = _mm_shuffle_ps(a, a, _MM_SHUFFLE(3, 0, 2, 1));
  const __m128 b_yzx = _mm_shuffle_ps(b, b, _MM_SHUFFLE(3, 0, 2, 1));
  const __m128 c = _mm_fmsub_ps(a, b_yzx, _mm_mul_ps(a_yzx, b));
  return _mm_shuffle_ps(c, c, _MM_SHUFFLE(3, 0, 2, 1));
}

EXO_AVX2 inline void Store3(float* out, __m128 v) {
  _mm_storel_pi(reinterpret_cast<__m64*>(out), v);
  _mm_store_ss(out + 2, _mm_movehl_ps(v, v));
}

EXO_AVX2 inline __m128 Normalize3(__m128 v) {
  const __m128 len2 = _mm_dp_ps(v, v, 0x7F);
  const __m128 len = _mm_sqrt_ps(len2);
  const __m128 r = _mm_div_ps(v, len);
  return _mm_and_ps(r, _mm_cmpgt_ps(len, _mm_setzero_ps()));  // 0 for a zero vector
}

template <int K>
EXO_AVX2 void Kernel(const SkinningJob& job) {
  const std::size_t n = job.in_positions.size();
  const int k = K > 0 ? K : job.influences;
  const std::uint32_t last = static_cast<std::uint32_t>(job.world_from_bind.size() - 1);
  const float* mats = job.world_from_bind.data()->data();
  const std::uint16_t* joints = job.joints.data();
  const float* weights = job.weights.data();
  const float* in = job.in_positions.data()->data();
  float* out = job.out_positions.data()->data();
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  const __m256 ones_hi = _mm256_set_ps(1, 1, 1, 1, 0, 0, 0, 0);
  for (std::size_t v = 0; v < n; ++v) {
    __m256 c01 = _mm256_setzero_ps(), c23 = _mm256_setzero_ps();
    for (int i = 0; i < k; ++i) {
      const std::uint32_t j = std::min<std::uint32_t>(joints[i], last);
      const float* m = mats + 16 * static_cast<std::size_t>(j);
      const __m256 w = _mm256_broadcast_ss(weights + i);
      c01 = _mm256_fmadd_ps(w, _mm256_loadu_ps(m), c01);
      c23 = _mm256_fmadd_ps(w, _mm256_loadu_ps(m + 8), c23);
    }
    joints += k;
    weights += k;
    const float* p = in + 3 * v;
    const __m256 xy = _mm256_blend_ps(_mm256_broadcast_ss(p), _mm256_broadcast_ss(p + 1), 0xF0);
    const __m256 z1 = _mm256_blend_ps(_mm256_broadcast_ss(p + 2), ones_hi, 0xF0);
    const __m256 r = _mm256_fmadd_ps(c01, xy, _mm256_mul_ps(c23, z1));
    const __m128 q = _mm_add_ps(_mm256_castps256_ps128(r), _mm256_extractf128_ps(r, 1));
    if (v + 1 < n) _mm_storeu_ps(out + 3 * v, q);  // the 4th float is overwritten by vertex v+1
    else Store3(out + 3 * v, q);
    if (normals || tangents) {
      const __m128 col0 = _mm256_castps256_ps128(c01), col1 = _mm256_extractf128_ps(c01, 1);
      const __m128 col2 = _mm256_castps256_ps128(c23);
      if (normals) {
        const float* nn = job.in_normals[v].data();
        __m128 o = _mm_mul_ps(Cross(col1, col2), _mm_set1_ps(nn[0]));
        o = _mm_fmadd_ps(Cross(col2, col0), _mm_set1_ps(nn[1]), o);
        o = _mm_fmadd_ps(Cross(col0, col1), _mm_set1_ps(nn[2]), o);
        Store3(job.out_normals[v].data(), Normalize3(o));
      }
      if (tangents) {
        const float* t = job.in_tangents[v].data();
        __m128 o = _mm_mul_ps(col0, _mm_set1_ps(t[0]));
        o = _mm_fmadd_ps(col1, _mm_set1_ps(t[1]), o);
        o = _mm_fmadd_ps(col2, _mm_set1_ps(t[2]), o);
        o = Normalize3(o);
        alignas(16) float tmp[4];
        _mm_store_ps(tmp, o);
        job.out_tangents[v] = Vec4f(tmp[0], tmp[1], tmp[2], t[3]);
      }
    }
  }
}

}  // namespace

void RunLbsAvx2(const SkinningJob& job) {
  switch (job.influences) {
    case 4: Kernel<4>(job); break;
    case 8: Kernel<8>(job); break;
    default: Kernel<0>(job); break;
  }
}

}  // namespace exo::rig::detail

#else

namespace exo::rig::detail {
void RunLbsAvx2(const SkinningJob&) {}  // never called: HasAvx2Fma() is false off x86-64
}  // namespace exo::rig::detail

#endif
