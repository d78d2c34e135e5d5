// The AVX2 + FMA builds of LBS and of DQS one vertex at a time (exo/core/cpu.h: the code between EXO_AVX2_BEGIN and
// EXO_AVX2_END is compiled for those instructions; skinning.cpp calls it only when
// core::CpuHasAvx2Fma()).
//
// Per vertex the blended matrix Σ w_i M_i is accumulated two columns per 256-bit register:
// c01 = [col0 | col1], c23 = [col2 | col3] of the column-major 4×4 skinning matrices (row 3 is
// carried along and ignored). Then p' = col0·x + col1·y + col2·z + col3 is
// lo(c01·[x|y] + c23·[z|1]) + hi(...). Normals use the cofactor of the blended 3×3, as the
// portable kernel does.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "dqs_kernel.h"
#include "exo/core/cpu.h"
#include "skinning_kernels.h"

#if EXO_AVX2_BUILD
#include <immintrin.h>

EXO_AVX2_BEGIN
namespace exo::rig::detail {
namespace {

inline __m128 Cross(__m128 a, __m128 b) {
  // a × b = (a · b.yzx − a.yzx · b).yzx
  const __m128 a_yzx = _mm_shuffle_ps(a, a, _MM_SHUFFLE(3, 0, 2, 1));
  const __m128 b_yzx = _mm_shuffle_ps(b, b, _MM_SHUFFLE(3, 0, 2, 1));
  const __m128 c = _mm_fmsub_ps(a, b_yzx, _mm_mul_ps(a_yzx, b));
  return _mm_shuffle_ps(c, c, _MM_SHUFFLE(3, 0, 2, 1));
}

inline void Store3(float* out, __m128 v) {
  _mm_storel_pi(reinterpret_cast<__m64*>(out), v);
  _mm_store_ss(out + 2, _mm_movehl_ps(v, v));
}

inline __m128 Normalize3(__m128 v) {
  // |v|² in every lane (w ignored), then 1/√ by rsqrt and one Newton step (relative error ~1e-7).
  const __m128 sq = _mm_mul_ps(v, v);
  const __m128 yzx = _mm_shuffle_ps(sq, sq, _MM_SHUFFLE(3, 0, 2, 1));
  const __m128 zxy = _mm_shuffle_ps(sq, sq, _MM_SHUFFLE(3, 1, 0, 2));
  const __m128 len2 = _mm_add_ps(_mm_add_ps(sq, yzx), zxy);
  const __m128 y = _mm_rsqrt_ps(len2);
  const __m128 inv = _mm_mul_ps(_mm_mul_ps(_mm_set1_ps(0.5f), y),
                                _mm_fnmadd_ps(_mm_mul_ps(len2, y), y, _mm_set1_ps(3.0f)));
  return _mm_and_ps(_mm_mul_ps(v, inv), _mm_cmpgt_ps(len2, _mm_set1_ps(1e-30f)));  // 0 for a zero vector
}

template <int K>
void Kernel(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const int k = K > 0 ? K : job.influences;
  const std::uint32_t last = static_cast<std::uint32_t>(job.world_from_bind.size() - 1);
  const float* mats = job.world_from_bind.data()->data();
  const std::uint16_t* joints = job.joints.data() + begin * static_cast<std::size_t>(k);
  const float* weights = job.weights.data() + begin * static_cast<std::size_t>(k);
  const float* in = reinterpret_cast<const float*>(job.in_positions.data());  // packed (skinning_kernels.h)
  float* out = reinterpret_cast<float*>(job.out_positions.data());
  const float* in_n = reinterpret_cast<const float*>(job.in_normals.data());
  float* out_n = reinterpret_cast<float*>(job.out_normals.data());
  const Vec4f* in_t = job.in_tangents.data();
  Vec4f* out_t = job.out_tangents.data();
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  const __m256 ones_hi = _mm256_set_ps(1, 1, 1, 1, 0, 0, 0, 0);
  for (std::size_t v = begin; v < end; ++v) {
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
    if (v + 1 < end) _mm_storeu_ps(out + 3 * v, q);  // the 4th float is overwritten by vertex v+1
    else Store3(out + 3 * v, q);
    if (normals || tangents) {
      const __m128 col0 = _mm256_castps256_ps128(c01), col1 = _mm256_extractf128_ps(c01, 1);
      const __m128 col2 = _mm256_castps256_ps128(c23);
      if (normals) {
        // cof(A) n = (a1×a2) n_x + (a2×a0) n_y + (a0×a1) n_z. With a×b = (a·b.yzx − a.yzx·b).yzx
        // the columns are rotated once each and the final .yzx, a lane permutation, is taken
        // once for the sum (the same bits as rotating each cross product).
        const float* nn = in_n + 3 * v;
        const __m128 r0 = _mm_shuffle_ps(col0, col0, _MM_SHUFFLE(3, 0, 2, 1));
        const __m128 r1 = _mm_shuffle_ps(col1, col1, _MM_SHUFFLE(3, 0, 2, 1));
        const __m128 r2 = _mm_shuffle_ps(col2, col2, _MM_SHUFFLE(3, 0, 2, 1));
        const __m128 x12 = _mm_fmsub_ps(col1, r2, _mm_mul_ps(r1, col2));
        const __m128 x20 = _mm_fmsub_ps(col2, r0, _mm_mul_ps(r2, col0));
        const __m128 x01 = _mm_fmsub_ps(col0, r1, _mm_mul_ps(r0, col1));
        __m128 o = _mm_mul_ps(x12, _mm_set1_ps(nn[0]));
        o = _mm_fmadd_ps(x20, _mm_set1_ps(nn[1]), o);
        o = _mm_fmadd_ps(x01, _mm_set1_ps(nn[2]), o);
        Store3(out_n + 3 * v, Normalize3(_mm_shuffle_ps(o, o, _MM_SHUFFLE(3, 0, 2, 1))));
      }
      if (tangents) {
        const float* t = in_t[v].data();
        __m128 o = _mm_mul_ps(col0, _mm_set1_ps(t[0]));
        o = _mm_fmadd_ps(col1, _mm_set1_ps(t[1]), o);
        o = _mm_fmadd_ps(col2, _mm_set1_ps(t[2]), o);
        o = Normalize3(o);
        alignas(16) float tmp[4];
        _mm_store_ps(tmp, o);
        out_t[v] = Vec4f(tmp[0], tmp[1], tmp[2], t[3]);
      }
    }
  }
}

// Positions and normals (no tangents), two vertices at a time: each vertex's matrix is blended and
// its position computed as in Kernel, then the two normals share the 256-bit registers (vertex v
// in the low half, v+1 in the high half) for the cofactor and the renormalisation. A last odd
// vertex goes through the same instructions paired with itself, so every vertex takes the same
// path whatever the range it falls in (any split, the same bits).
inline __m256 Normalize3x2(__m256 v) {
  const __m256 sq = _mm256_mul_ps(v, v);
  const __m256 yzx = _mm256_shuffle_ps(sq, sq, _MM_SHUFFLE(3, 0, 2, 1));
  const __m256 zxy = _mm256_shuffle_ps(sq, sq, _MM_SHUFFLE(3, 1, 0, 2));
  const __m256 len2 = _mm256_add_ps(_mm256_add_ps(sq, yzx), zxy);
  const __m256 y = _mm256_rsqrt_ps(len2);
  const __m256 inv = _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.5f), y),
                                   _mm256_fnmadd_ps(_mm256_mul_ps(len2, y), y, _mm256_set1_ps(3.0f)));
  return _mm256_and_ps(_mm256_mul_ps(v, inv), _mm256_cmp_ps(len2, _mm256_set1_ps(1e-30f), _CMP_GT_OQ));
}

// [*a × 4 | *b × 4].
inline __m256 BroadcastPair(const float* a, const float* b) { return _mm256_set_m128(_mm_set1_ps(*b), _mm_set1_ps(*a)); }

template <int K>
void KernelPositionsNormals(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const int k = K > 0 ? K : job.influences;
  const std::uint32_t last = static_cast<std::uint32_t>(job.world_from_bind.size() - 1);
  const float* mats = job.world_from_bind.data()->data();
  const std::uint16_t* joints = job.joints.data();
  const float* weights = job.weights.data();
  const float* in = reinterpret_cast<const float*>(job.in_positions.data());  // packed (skinning_kernels.h)
  float* out = reinterpret_cast<float*>(job.out_positions.data());
  const float* in_n = reinterpret_cast<const float*>(job.in_normals.data());
  float* out_n = reinterpret_cast<float*>(job.out_normals.data());
  const __m256 ones_hi = _mm256_set_ps(1, 1, 1, 1, 0, 0, 0, 0);
  // Blends vertex v's matrix (c01 = [col0 | col1], c23 = [col2 | col3]) and writes its position.
  auto position = [&](std::size_t v, __m256& c01, __m256& c23) {
    c01 = _mm256_setzero_ps();
    c23 = _mm256_setzero_ps();
    const std::uint16_t* jv = joints + v * static_cast<std::size_t>(k);
    const float* wv = weights + v * static_cast<std::size_t>(k);
    for (int i = 0; i < k; ++i) {
      const std::uint32_t j = std::min<std::uint32_t>(jv[i], last);
      const float* m = mats + 16 * static_cast<std::size_t>(j);
      const __m256 w = _mm256_broadcast_ss(wv + i);
      c01 = _mm256_fmadd_ps(w, _mm256_loadu_ps(m), c01);
      c23 = _mm256_fmadd_ps(w, _mm256_loadu_ps(m + 8), c23);
    }
    const float* p = in + 3 * v;
    const __m256 xy = _mm256_blend_ps(_mm256_broadcast_ss(p), _mm256_broadcast_ss(p + 1), 0xF0);
    const __m256 z1 = _mm256_blend_ps(_mm256_broadcast_ss(p + 2), ones_hi, 0xF0);
    const __m256 r = _mm256_fmadd_ps(c01, xy, _mm256_mul_ps(c23, z1));
    const __m128 q = _mm_add_ps(_mm256_castps256_ps128(r), _mm256_extractf128_ps(r, 1));
    if (v + 1 < end) _mm_storeu_ps(out + 3 * v, q);  // the 4th float is overwritten by vertex v+1
    else Store3(out + 3 * v, q);
  };
  // cof(A) n = (a1×a2) n_x + (a2×a0) n_y + (a0×a1) n_z, a×b = (a·b.yzx − a.yzx·b).yzx: the columns
  // rotated once each, the final .yzx (a lane permutation) once for the sum.
  auto normals = [&](std::size_t a, __m256 a01, __m256 a23, std::size_t b, __m256 b01, __m256 b23) {
    const __m256 col0 = _mm256_permute2f128_ps(a01, b01, 0x20), col1 = _mm256_permute2f128_ps(a01, b01, 0x31);
    const __m256 col2 = _mm256_permute2f128_ps(a23, b23, 0x20);
    const __m256 r0 = _mm256_shuffle_ps(col0, col0, _MM_SHUFFLE(3, 0, 2, 1));
    const __m256 r1 = _mm256_shuffle_ps(col1, col1, _MM_SHUFFLE(3, 0, 2, 1));
    const __m256 r2 = _mm256_shuffle_ps(col2, col2, _MM_SHUFFLE(3, 0, 2, 1));
    const __m256 x12 = _mm256_fmsub_ps(col1, r2, _mm256_mul_ps(r1, col2));
    const __m256 x20 = _mm256_fmsub_ps(col2, r0, _mm256_mul_ps(r2, col0));
    const __m256 x01 = _mm256_fmsub_ps(col0, r1, _mm256_mul_ps(r0, col1));
    const float* na = in_n + 3 * a;
    const float* nb = in_n + 3 * b;
    __m256 o = _mm256_mul_ps(x12, BroadcastPair(na, nb));
    o = _mm256_fmadd_ps(x20, BroadcastPair(na + 1, nb + 1), o);
    o = _mm256_fmadd_ps(x01, BroadcastPair(na + 2, nb + 2), o);
    const __m256 n = Normalize3x2(_mm256_shuffle_ps(o, o, _MM_SHUFFLE(3, 0, 2, 1)));
    Store3(out_n + 3 * a, _mm256_castps256_ps128(n));
    if (b != a) Store3(out_n + 3 * b, _mm256_extractf128_ps(n, 1));
  };
  std::size_t v = begin;
  for (; v + 1 < end; v += 2) {
    __m256 a01, a23, b01, b23;
    position(v, a01, a23);
    position(v + 1, b01, b23);
    normals(v, a01, a23, v + 1, b01, b23);
  }
  if (v < end) {
    __m256 a01, a23;
    position(v, a01, a23);
    normals(v, a01, a23, v, a01, a23);
  }
}

// DQS with the rigid path in SIMD: real and dual parts blended as __m128 (x y z w), the sign of
// each influence taken from its dot product with the pivot (antipodality), then
// p' = p + 2 r×(r×p + w p) + t, t = 2 (w d_v − d_w r + r × d_v). Vertices with a stretched
// influence take the scalar DqsKernel (same formulas as the portable path).
inline __m128 Dot4(__m128 a, __m128 b) {
  __m128 m = _mm_mul_ps(a, b);
  m = _mm_add_ps(m, _mm_shuffle_ps(m, m, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_add_ps(m, _mm_shuffle_ps(m, m, _MM_SHUFFLE(1, 0, 3, 2)));  // the sum in every lane
}

inline __m128 Load3(const float* p) { return _mm_setr_ps(p[0], p[1], p[2], 0.0f); }

}  // namespace

void RunLbsAvx2(const SkinningJob& job, std::size_t begin, std::size_t end) {
  if (!job.in_normals.empty() && job.in_tangents.empty()) {
    switch (job.influences) {
      case 4: KernelPositionsNormals<4>(job, begin, end); return;
      case 8: KernelPositionsNormals<8>(job, begin, end); return;
      default: KernelPositionsNormals<0>(job, begin, end); return;
    }
  }
  switch (job.influences) {
    case 4: Kernel<4>(job, begin, end); break;
    case 8: Kernel<8>(job, begin, end); break;
    default: Kernel<0>(job, begin, end); break;
  }
}

void RunDqsAvx2PerVertex(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const std::size_t k = static_cast<std::size_t>(job.influences);
  const std::uint32_t last = static_cast<std::uint32_t>(job.dual_quats.size() - 1);
  const DualQuatJoint* dqs = job.dual_quats.data();
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  const float* in = reinterpret_cast<const float*>(job.in_positions.data());  // packed (skinning_kernels.h)
  float* out = reinterpret_cast<float*>(job.out_positions.data());
  const float* in_n = reinterpret_cast<const float*>(job.in_normals.data());
  float* out_n = reinterpret_cast<float*>(job.out_normals.data());
  const Vec4f* in_t = job.in_tangents.data();
  Vec4f* out_t = job.out_tangents.data();
  const __m128 sign_mask = _mm_set1_ps(-0.0f), two = _mm_set1_ps(2.0f);
  for (std::size_t v = begin; v < end; ++v) {
    const std::uint16_t* jj = job.joints.data() + v * k;
    const float* ww = job.weights.data() + v * k;
    bool rigid = true;
    std::size_t first = k;
    for (std::size_t i = 0; i < k; ++i) {
      if (ww[i] == 0.0f) continue;
      if (first == k) first = i;
      rigid = rigid && dqs[std::min<std::uint32_t>(jj[i], last)].rigid;
    }
    if (!rigid || first == k) {
      DqsKernel<1>(job, v, v + 1);
      continue;
    }
    const __m128 pivot = _mm_loadu_ps(dqs[std::min<std::uint32_t>(jj[first], last)].real.coeffs().data());
    __m128 br = _mm_setzero_ps(), bd = _mm_setzero_ps();
    for (std::size_t i = first; i < k; ++i) {
      const DualQuatJoint& d = dqs[std::min<std::uint32_t>(jj[i], last)];
      const __m128 r = _mm_loadu_ps(d.real.coeffs().data()), du = _mm_loadu_ps(d.dual.coeffs().data());
      const __m128 sw = _mm_xor_ps(_mm_set1_ps(ww[i]), _mm_and_ps(Dot4(pivot, r), sign_mask));
      br = _mm_fmadd_ps(sw, r, br);
      bd = _mm_fmadd_ps(sw, du, bd);
    }
    const __m128 inv = _mm_div_ps(_mm_set1_ps(1.0f), _mm_sqrt_ps(Dot4(br, br)));
    br = _mm_mul_ps(br, inv);
    bd = _mm_mul_ps(bd, inv);
    const __m128 rw = _mm_shuffle_ps(br, br, _MM_SHUFFLE(3, 3, 3, 3));
    const __m128 dw = _mm_shuffle_ps(bd, bd, _MM_SHUFFLE(3, 3, 3, 3));
    const __m128 t = _mm_mul_ps(two, _mm_add_ps(_mm_fmsub_ps(rw, bd, _mm_mul_ps(dw, br)), Cross(br, bd)));
    auto rotate = [&](__m128 x) {
      return _mm_fmadd_ps(two, Cross(br, _mm_fmadd_ps(rw, x, Cross(br, x))), x);
    };
    const __m128 p = v + 1 < end ? _mm_loadu_ps(in + 3 * v) : Load3(in + 3 * v);
    const __m128 q = _mm_add_ps(rotate(p), t);
    if (v + 1 < end) _mm_storeu_ps(out + 3 * v, q);  // the 4th float is overwritten by vertex v+1
    else Store3(out + 3 * v, q);
    if (normals) Store3(out_n + 3 * v, Normalize3(rotate(Load3(in_n + 3 * v))));
    if (tangents) {
      const float* tg = in_t[v].data();
      alignas(16) float tmp[4];
      _mm_store_ps(tmp, Normalize3(rotate(Load3(tg))));
      out_t[v] = Vec4f(tmp[0], tmp[1], tmp[2], tg[3]);
    }
  }
}

}  // namespace exo::rig::detail
EXO_AVX2_END

#else

namespace exo::rig::detail {
void RunLbsAvx2(const SkinningJob&, std::size_t, std::size_t) {}  // never called: no AVX2 build here
void RunDqsAvx2PerVertex(const SkinningJob&, std::size_t, std::size_t) {}
}  // namespace exo::rig::detail

#endif
