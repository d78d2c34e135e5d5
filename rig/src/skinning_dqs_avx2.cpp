// The AVX2 + FMA build of DQS, 8 vertices in the lanes of 256-bit registers (structure of
// arrays), for jobs without tangents; jobs with tangents take RunDqsAvx2PerVertex
// (skinning_avx2.cpp). exo/core/cpu.h: the code between EXO_AVX2_BEGIN and EXO_AVX2_END is
// compiled for those instructions; skinning.cpp calls it only when core::CpuHasAvx2Fma().
//
// Compiled without FMA contraction (rig/CMakeLists.txt): after the blend (explicit FMAs) every
// operation is the portable kernel's (dqs_kernel.h), in its order, so a vertex whose joints are
// all rigid gets the portable kernel's position up to the rounding of the blend's multiply-adds.
#include <algorithm>
#include <cstdint>

#include <Eigen/Core>

#include "exo/core/cpu.h"
#include "skinning_kernels.h"

#if EXO_AVX2_BUILD
#include <immintrin.h>

EXO_AVX2_BEGIN
namespace exo::rig::detail {
namespace {

// ---- DQS, 8 vertices in the lanes of 256-bit registers (structure of arrays) ----------------
//
// Per block of 8 vertices: the weights and, per influence, the real and dual quaternions of the 8
// vertices' joints are transposed into lanes (register c holds component c of 8 vertices), blended
// with the sign of their dot product with the pivot (the first influence with a weight, as the
// portable kernel takes it), normalised (sqrt and divide, as the portable kernel), and the
// positions (normals) rotated and translated in lanes. Stretch: a block where some vertex has a
// weighted joint with a stretch blends S = Σ w_i S_i per vertex in scalar code (as the portable
// kernel) and applies S (cof(S) for normals) in lanes, selected per lane, so a vertex whose joints
// are all rigid gets the bits of the rigid path. A range's last < 8 vertices run through the same
// lane code from padded copies, so every vertex takes the same instructions whatever block or
// range it falls in (any split, the same bits).

// Lane order of every SoA register: [v0 v1 v2 v3 | v4 v5 v6 v7].
inline __m256 Load2x128(const float* lo, const float* hi) {
  return _mm256_insertf128_ps(_mm256_castps128_ps256(_mm_loadu_ps(lo)), _mm_loadu_ps(hi), 1);
}

// r[L] = [a_L | b_L] (4 floats each): out[c] = [a_0c a_1c a_2c a_3c | b_0c b_1c b_2c b_3c].
inline void Transpose4x4x2(const __m256 r[4], __m256 out[4]) {
  const __m256 t0 = _mm256_unpacklo_ps(r[0], r[1]), t1 = _mm256_unpackhi_ps(r[0], r[1]);
  const __m256 t2 = _mm256_unpacklo_ps(r[2], r[3]), t3 = _mm256_unpackhi_ps(r[2], r[3]);
  out[0] = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0));
  out[1] = _mm256_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  out[2] = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0));
  out[3] = _mm256_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
}

// 8 packed xyz (24 floats) into x, y, z lanes, and back.
inline void LoadXyz8(const float* p, __m256& x, __m256& y, __m256& z) {
  const __m256 m03 = Load2x128(p, p + 12), m14 = Load2x128(p + 4, p + 16), m25 = Load2x128(p + 8, p + 20);
  const __m256 xy = _mm256_shuffle_ps(m14, m25, _MM_SHUFFLE(2, 1, 3, 2));
  const __m256 yz = _mm256_shuffle_ps(m03, m14, _MM_SHUFFLE(1, 0, 2, 1));
  x = _mm256_shuffle_ps(m03, xy, _MM_SHUFFLE(2, 0, 3, 0));
  y = _mm256_shuffle_ps(yz, xy, _MM_SHUFFLE(3, 1, 2, 0));
  z = _mm256_shuffle_ps(yz, m25, _MM_SHUFFLE(3, 0, 3, 1));
}
inline void StoreXyz8(float* p, __m256 x, __m256 y, __m256 z) {
  const __m256 rxy = _mm256_shuffle_ps(x, y, _MM_SHUFFLE(2, 0, 2, 0));
  const __m256 ryz = _mm256_shuffle_ps(y, z, _MM_SHUFFLE(3, 1, 3, 1));
  const __m256 rzx = _mm256_shuffle_ps(z, x, _MM_SHUFFLE(3, 1, 2, 0));
  const __m256 r03 = _mm256_shuffle_ps(rxy, rzx, _MM_SHUFFLE(2, 0, 2, 0));
  const __m256 r14 = _mm256_shuffle_ps(ryz, rxy, _MM_SHUFFLE(3, 1, 2, 0));
  const __m256 r25 = _mm256_shuffle_ps(rzx, ryz, _MM_SHUFFLE(3, 1, 3, 1));
  _mm_storeu_ps(p, _mm256_castps256_ps128(r03));
  _mm_storeu_ps(p + 4, _mm256_castps256_ps128(r14));
  _mm_storeu_ps(p + 8, _mm256_castps256_ps128(r25));
  _mm_storeu_ps(p + 12, _mm256_extractf128_ps(r03, 1));
  _mm_storeu_ps(p + 16, _mm256_extractf128_ps(r14, 1));
  _mm_storeu_ps(p + 20, _mm256_extractf128_ps(r25, 1));
}

struct V3 {
  __m256 x, y, z;
};
inline V3 Cross8(const V3& a, const V3& b) {
  return {_mm256_sub_ps(_mm256_mul_ps(a.y, b.z), _mm256_mul_ps(a.z, b.y)),
          _mm256_sub_ps(_mm256_mul_ps(a.z, b.x), _mm256_mul_ps(a.x, b.z)),
          _mm256_sub_ps(_mm256_mul_ps(a.x, b.y), _mm256_mul_ps(a.y, b.x))};
}
inline V3 Select8(const V3& a, const V3& b, __m256 take_b) {
  return {_mm256_blendv_ps(a.x, b.x, take_b), _mm256_blendv_ps(a.y, b.y, take_b), _mm256_blendv_ps(a.z, b.z, take_b)};
}

// One block of 8 vertices whose inputs are jj[8k], ww[8k], in_p[24] (in_n[24]); writes out_p[24]
// (out_n[24]). `stretch`: some joint of the job has a stretch.
template <int K, bool kNormals>
inline void DqsBlock8(const DualQuatJoint* dqs, std::uint32_t last, int k_dyn, bool stretch, const std::uint16_t* jj,
                      const float* ww, const float* in_p, float* out_p, const float* in_n, float* out_n) {
  constexpr int kMax = 8;
  const int k = K > 0 ? K : k_dyn;
  // The joints' quaternions: real at +0, dual at +4 floats from each pointer's row.
  const float* real[8 * kMax];
  const float* dual[8 * kMax];
  for (int t = 0; t < 8 * k; ++t) {
    const DualQuatJoint& d = dqs[std::min<std::uint32_t>(jj[t], last)];
    real[t] = d.real.coeffs().data();
    dual[t] = d.dual.coeffs().data();
  }
  // Weights in lanes: w[i] = weight i of the 8 vertices.
  __m256 w[kMax];
  if constexpr (K == 4) {
    const __m256 r[4] = {Load2x128(ww, ww + 16), Load2x128(ww + 4, ww + 20), Load2x128(ww + 8, ww + 24),
                         Load2x128(ww + 12, ww + 28)};
    Transpose4x4x2(r, w);
  } else {
    alignas(32) float wl[kMax][8];
    for (int l = 0; l < 8; ++l)
      for (int i = 0; i < k; ++i) wl[i][l] = ww[l * k + i];
    for (int i = 0; i < k; ++i) w[i] = _mm256_load_ps(wl[i]);
  }
  auto quat = [&](const float* const* rows, int i, __m256 q[4]) {
    const __m256 r[4] = {Load2x128(rows[0 * k + i], rows[4 * k + i]), Load2x128(rows[1 * k + i], rows[5 * k + i]),
                         Load2x128(rows[2 * k + i], rows[6 * k + i]), Load2x128(rows[3 * k + i], rows[7 * k + i])};
    Transpose4x4x2(r, q);
  };
  const __m256 zero = _mm256_setzero_ps();
  // The pivot: the real part of each vertex's first influence with a weight.
  __m256 r0[4], pivot[4];
  quat(real, 0, r0);
  for (int c = 0; c < 4; ++c) pivot[c] = r0[c];
  __m256 have = _mm256_cmp_ps(w[0], zero, _CMP_NEQ_UQ);
  for (int i = 1; i < k && _mm256_movemask_ps(have) != 0xFF; ++i) {
    __m256 ri[4];
    quat(real, i, ri);
    const __m256 take = _mm256_andnot_ps(have, _mm256_cmp_ps(w[i], zero, _CMP_NEQ_UQ));
    for (int c = 0; c < 4; ++c) pivot[c] = _mm256_blendv_ps(pivot[c], ri[c], take);
    have = _mm256_or_ps(have, take);
  }
  // Blend, each quaternion in the pivot's hemisphere: sw = copysign(w, pivot · real).
  const __m256 sign = _mm256_set1_ps(-0.0f);
  __m256 br[4] = {zero, zero, zero, zero}, bd[4] = {zero, zero, zero, zero};
  for (int i = 0; i < k; ++i) {
    __m256 ri[4], di[4];
    if (i == 0) {
      for (int c = 0; c < 4; ++c) ri[c] = r0[c];
    } else {
      quat(real, i, ri);
    }
    quat(dual, i, di);
    __m256 dot = _mm256_mul_ps(pivot[0], ri[0]);
    dot = _mm256_fmadd_ps(pivot[1], ri[1], dot);
    dot = _mm256_fmadd_ps(pivot[2], ri[2], dot);
    dot = _mm256_fmadd_ps(pivot[3], ri[3], dot);
    const __m256 sw = _mm256_or_ps(_mm256_andnot_ps(sign, w[i]), _mm256_and_ps(sign, dot));
    for (int c = 0; c < 4; ++c) {
      br[c] = _mm256_add_ps(br[c], _mm256_mul_ps(sw, ri[c]));
      bd[c] = _mm256_add_ps(bd[c], _mm256_mul_ps(sw, di[c]));
    }
  }
  __m256 len2 = _mm256_mul_ps(br[0], br[0]);
  len2 = _mm256_add_ps(len2, _mm256_mul_ps(br[1], br[1]));
  len2 = _mm256_add_ps(len2, _mm256_mul_ps(br[2], br[2]));
  len2 = _mm256_add_ps(len2, _mm256_mul_ps(br[3], br[3]));
  const __m256 skinned = _mm256_cmp_ps(len2, zero, _CMP_GT_OQ);  // else no influence: the bind attributes
  const __m256 inv = _mm256_div_ps(_mm256_set1_ps(1.0f), _mm256_sqrt_ps(len2));
  const V3 r = {_mm256_mul_ps(br[0], inv), _mm256_mul_ps(br[1], inv), _mm256_mul_ps(br[2], inv)};
  const V3 dv = {_mm256_mul_ps(bd[0], inv), _mm256_mul_ps(bd[1], inv), _mm256_mul_ps(bd[2], inv)};
  const __m256 rw = _mm256_mul_ps(br[3], inv), dw = _mm256_mul_ps(bd[3], inv);
  const __m256 two = _mm256_set1_ps(2.0f);
  // t = 2 (w d_v − d_w r + r × d_v)
  const V3 rxd = Cross8(r, dv);
  auto tc = [&](__m256 d, __m256 rc, __m256 x) {
    return _mm256_mul_ps(two, _mm256_add_ps(_mm256_sub_ps(_mm256_mul_ps(rw, d), _mm256_mul_ps(dw, rc)), x));
  };
  const V3 t = {tc(dv.x, r.x, rxd.x), tc(dv.y, r.y, rxd.y), tc(dv.z, r.z, rxd.z)};
  // x + 2 r × (r × x + w x)
  auto rotate = [&](const V3& x) -> V3 {
    const V3 c0 = Cross8(r, x);
    const V3 c = {_mm256_add_ps(c0.x, _mm256_mul_ps(rw, x.x)), _mm256_add_ps(c0.y, _mm256_mul_ps(rw, x.y)),
                  _mm256_add_ps(c0.z, _mm256_mul_ps(rw, x.z))};
    const V3 e = Cross8(r, c);
    return {_mm256_add_ps(x.x, _mm256_mul_ps(two, e.x)), _mm256_add_ps(x.y, _mm256_mul_ps(two, e.y)),
            _mm256_add_ps(x.z, _mm256_mul_ps(two, e.z))};
  };
  V3 p, p0;
  LoadXyz8(in_p, p0.x, p0.y, p0.z);
  p = p0;
  V3 n, n0;
  if constexpr (kNormals) {
    LoadXyz8(in_n, n0.x, n0.y, n0.z);
    n = n0;
  }
  // The stretch, for the vertices with a weighted stretched joint (per-lane select).
  bool any = false;
  if (stretch)
    for (int t8 = 0; t8 < 8 * k && !any; ++t8) any = ww[t8] != 0.0f && !dqs[std::min<std::uint32_t>(jj[t8], last)].rigid;
  if (any) {
    alignas(32) float sm[9][8];
    alignas(32) std::uint32_t stretched[8];
    for (int l = 0; l < 8; ++l) {
      Eigen::Matrix3f s = Eigen::Matrix3f::Zero();
      bool rigid = true;
      for (int i = 0; i < k; ++i) {
        const float wi = ww[l * k + i];
        if (wi == 0.0f) continue;
        const DualQuatJoint& d = dqs[std::min<std::uint32_t>(jj[l * k + i], last)];
        s += wi * d.stretch;
        rigid = rigid && d.rigid;
      }
      for (int e = 0; e < 9; ++e) sm[e][l] = s.data()[e];  // column-major
      stretched[l] = rigid ? 0u : ~0u;
    }
    const __m256 mask = _mm256_load_ps(reinterpret_cast<const float*>(stretched));
    const V3 c0 = {_mm256_load_ps(sm[0]), _mm256_load_ps(sm[1]), _mm256_load_ps(sm[2])};
    const V3 c1 = {_mm256_load_ps(sm[3]), _mm256_load_ps(sm[4]), _mm256_load_ps(sm[5])};
    const V3 c2 = {_mm256_load_ps(sm[6]), _mm256_load_ps(sm[7]), _mm256_load_ps(sm[8])};
    auto apply = [](const V3& a, const V3& b, const V3& c, const V3& x) -> V3 {  // [a b c] x
      auto row = [&](__m256 ar, __m256 br_, __m256 cr) {
        return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(ar, x.x), _mm256_mul_ps(br_, x.y)), _mm256_mul_ps(cr, x.z));
      };
      return {row(a.x, b.x, c.x), row(a.y, b.y, c.y), row(a.z, b.z, c.z)};
    };
    p = Select8(p, apply(c0, c1, c2, p), mask);
    if constexpr (kNormals) n = Select8(n, apply(Cross8(c1, c2), Cross8(c2, c0), Cross8(c0, c1), n), mask);
  }
  const V3 q = rotate(p);
  const V3 o = Select8(p0, {_mm256_add_ps(q.x, t.x), _mm256_add_ps(q.y, t.y), _mm256_add_ps(q.z, t.z)}, skinned);
  StoreXyz8(out_p, o.x, o.y, o.z);
  if constexpr (kNormals) {
    const V3 m = rotate(n);
    __m256 l2 = _mm256_mul_ps(m.x, m.x);
    l2 = _mm256_fmadd_ps(m.y, m.y, l2);
    l2 = _mm256_fmadd_ps(m.z, m.z, l2);
    // 1/√ by rsqrt and one Newton step (relative error ~1e-7), 0 for a zero vector.
    const __m256 y = _mm256_rsqrt_ps(l2);
    const __m256 il = _mm256_and_ps(
        _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(0.5f), y), _mm256_fnmadd_ps(_mm256_mul_ps(l2, y), y, _mm256_set1_ps(3.0f))),
        _mm256_cmp_ps(l2, _mm256_set1_ps(1e-30f), _CMP_GT_OQ));
    const V3 nn = Select8(n0, {_mm256_mul_ps(m.x, il), _mm256_mul_ps(m.y, il), _mm256_mul_ps(m.z, il)}, skinned);
    StoreXyz8(out_n, nn.x, nn.y, nn.z);
  }
}

template <int K, bool kNormals>
void DqsLanes(const SkinningJob& job, std::size_t begin, std::size_t end, bool stretch) {
  const int k = K > 0 ? K : job.influences;
  const std::size_t kk = static_cast<std::size_t>(k);
  const std::uint32_t last = static_cast<std::uint32_t>(job.dual_quats.size() - 1);
  const DualQuatJoint* dqs = job.dual_quats.data();
  const std::uint16_t* joints = job.joints.data();
  const float* weights = job.weights.data();
  const float* in = reinterpret_cast<const float*>(job.in_positions.data());  // packed (skinning_kernels.h)
  float* out = reinterpret_cast<float*>(job.out_positions.data());
  const float* in_n = kNormals ? reinterpret_cast<const float*>(job.in_normals.data()) : nullptr;
  float* out_n = kNormals ? reinterpret_cast<float*>(job.out_normals.data()) : nullptr;
  std::size_t v = begin;
  for (; v + 8 <= end; v += 8)
    DqsBlock8<K, kNormals>(dqs, last, k, stretch, joints + v * kk, weights + v * kk, in + 3 * v, out + 3 * v,
                           kNormals ? in_n + 3 * v : nullptr, kNormals ? out_n + 3 * v : nullptr);
  if (v == end) return;
  // The last < 8 vertices: padded copies (weight 0, so the padding lanes compute nothing used).
  const std::size_t m = end - v;
  std::uint16_t jj[8 * 8] = {};
  float ww[8 * 8] = {}, ip[24] = {}, op[24], inn[24] = {}, on[24];
  std::copy(joints + v * kk, joints + end * kk, jj);
  std::copy(weights + v * kk, weights + end * kk, ww);
  std::copy(in + 3 * v, in + 3 * end, ip);
  if constexpr (kNormals) std::copy(in_n + 3 * v, in_n + 3 * end, inn);
  DqsBlock8<K, kNormals>(dqs, last, k, stretch, jj, ww, ip, op, inn, on);
  std::copy(op, op + 3 * m, out + 3 * v);
  if constexpr (kNormals) std::copy(on, on + 3 * m, out_n + 3 * v);
}

template <bool kNormals>
void DqsLanesFor(const SkinningJob& job, std::size_t begin, std::size_t end, bool stretch) {
  switch (job.influences) {
    case 4: DqsLanes<4, kNormals>(job, begin, end, stretch); break;
    case 8: DqsLanes<8, kNormals>(job, begin, end, stretch); break;
    default: DqsLanes<0, kNormals>(job, begin, end, stretch); break;
  }
}

}  // namespace

void RunDqsAvx2(const SkinningJob& job, std::size_t begin, std::size_t end) {
  if (!job.in_tangents.empty()) {  // tangents: one vertex at a time
    RunDqsAvx2PerVertex(job, begin, end);
    return;
  }
  bool stretch = false;  // some joint has a stretch: the blocks then look for it per vertex
  for (const DualQuatJoint& d : job.dual_quats) stretch = stretch || !d.rigid;
  if (job.in_normals.empty()) DqsLanesFor<false>(job, begin, end, stretch);
  else DqsLanesFor<true>(job, begin, end, stretch);
}

}  // namespace exo::rig::detail
EXO_AVX2_END

#else

namespace exo::rig::detail {
void RunDqsAvx2(const SkinningJob&, std::size_t, std::size_t) {}  // never called: no AVX2 build here
}  // namespace exo::rig::detail

#endif
