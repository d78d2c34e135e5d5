// The AVX2 + FMA build of DQS, 8 vertices in the lanes of 256-bit registers (structure of
// arrays): positions, normals and tangents. exo/core/cpu.h: the code between EXO_AVX2_BEGIN and
// EXO_AVX2_END is compiled for those instructions; skinning.cpp calls it only when
// core::CpuHasAvx2Fma().
//
// Compiled without FMA contraction (rig/CMakeLists.txt): the blend, its scale 2/λ², the stretch,
// the rotation and the normals' renormalisation are the portable kernel's operations (dqs_kernel.h)
// in its order (Eigen's where it uses Eigen), so the two give the same bits here (GCC, this Eigen;
// the tests ask for 1e-6).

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
// portable kernel takes it), and the positions rotated and translated, normals and tangents
// rotated and renormalised, in lanes, by the blend scaled with h = 2/λ² (one division; the blend
// itself is not normalised, as in the portable kernel).
// Stretch: a block where some vertex has a weighted joint with a stretch blends S = Σ w_i S_i per
// vertex in scalar code (as the portable kernel) and applies S (cof(S) for normals) in lanes,
// selected per lane, so a vertex whose joints are all rigid gets the bits of the rigid path. A
// range's last < 8 vertices run through the same lane code from padded copies, so every vertex
// takes the same instructions whatever block or range it falls in (any split, the same bits).
// DqsBlocks can interleave NB blocks operation by operation; the kernel runs one block a step:
// two (16 vertices a step) were 1.3× faster while a square root and two divisions lengthened each
// block's dependency chain, and 3–5% slower since (register spills).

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

constexpr int kMax = 8;  // influences

// The byte offsets in the joint table of a block's 8k joints jj (clamped to #J − 1), 8 at a time.
// The blocks' loads take their addresses from memory, one scalar load each; the kernel computes
// them a step ahead, so those loads do not wait on the stores (the stores' lanes cannot be
// forwarded to them), and the empty asm (a compiler barrier) keeps GCC from moving the lanes out of
// the vectors one shuffle at a time instead.
inline void JointOffsets8(const std::uint16_t* jj, int k, std::uint32_t last, std::uint32_t* off) {
  const __m256i last8 = _mm256_set1_epi32(static_cast<int>(last));
  const __m256i size8 = _mm256_set1_epi32(static_cast<int>(sizeof(DualQuatJoint)));
  for (int t = 0; t < 8 * k; t += 8) {
    const __m256i j = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(jj + t)));
    _mm256_store_si256(reinterpret_cast<__m256i*>(off + t), _mm256_mullo_epi32(_mm256_min_epu32(j, last8), size8));
  }
  asm volatile("" : : "r"(off) : "memory");
}

// NB blocks of 8 vertices, interleaved operation by operation so the blocks' long dependency
// chains (gather, blend, division, rotation) overlap. Block b reads jj[b][8k] (off[b][8k], their
// JointOffsets8), ww[b][8k], in_p[b][24] (in_n[b][24], in_t[b][32]) and writes out_p[b][24]
// (out_n[b][24], out_t[b][32]). `stretch`: some joint of the job has a stretch. A vertex's
// operations are the same whatever NB and its block.
template <int NB, int K, bool kNormals, bool kTangents>
inline void DqsBlocks(const DualQuatJoint* dqs, std::uint32_t last, int k_dyn, bool stretch,
                      const std::uint16_t* const* jj, const std::uint32_t* const* off, const float* const* ww,
                      const float* const* in_p, float* const* out_p, const float* const* in_n, float* const* out_n,
                      const float* const* in_t, float* const* out_t) {
  const int k = K > 0 ? K : k_dyn;
  const char* real = reinterpret_cast<const char*>(dqs[0].real.coeffs().data());
  // Weights in lanes: w[b][i] = weight i of block b's 8 vertices.
  __m256 w[NB][kMax];
  for (int b = 0; b < NB; ++b) {
    const float* wb = ww[b];
    if constexpr (K == 4) {
      const __m256 r[4] = {Load2x128(wb, wb + 16), Load2x128(wb + 4, wb + 20), Load2x128(wb + 8, wb + 24),
                           Load2x128(wb + 12, wb + 28)};
      Transpose4x4x2(r, w[b]);
    } else {
      alignas(32) float wl[kMax][8];
      for (int l = 0; l < 8; ++l)
        for (int i = 0; i < k; ++i) wl[i][l] = wb[l * k + i];
      for (int i = 0; i < k; ++i) w[b][i] = _mm256_load_ps(wl[i]);
    }
  }
  // Influence i's real and dual quaternions of block b's 8 vertices, component c in q[c] (real)
  // and d[c] (dual): register m of the loads holds vertices m and 4 + m (16 bytes each, one per
  // 128-bit lane, put there by the loads), and one 4×4 transpose inside the lanes leaves component
  // c of vertices 0..7 in order (8 shuffles for the real parts, 8 for the dual ones).
  auto quat = [&](int b, int i, __m256 q[4], __m256 d[4]) {
    auto at = [&](int l) { return reinterpret_cast<const float*>(real + off[b][l * k + i]); };
    __m256 rq[4], rd[4];
    for (int m = 0; m < 4; ++m) {
      const float *lo = at(m), *hi = at(4 + m);
      rq[m] = Load2x128(lo, hi);
      rd[m] = Load2x128(lo + 4, hi + 4);
    }
    Transpose4x4x2(rq, q);
    Transpose4x4x2(rd, d);
  };
  const __m256 zero = _mm256_setzero_ps();
  // The pivot: the real part of each vertex's first influence with a weight.
  __m256 r0[NB][4], d0[NB][4], pivot[NB][4], have[NB];
  for (int b = 0; b < NB; ++b) {
    quat(b, 0, r0[b], d0[b]);
    for (int c = 0; c < 4; ++c) pivot[b][c] = r0[b][c];
    have[b] = _mm256_cmp_ps(w[b][0], zero, _CMP_NEQ_UQ);
  }
  for (int b = 0; b < NB; ++b)
    for (int i = 1; i < k && _mm256_movemask_ps(have[b]) != 0xFF; ++i) {
      __m256 ri[4], di[4];
      quat(b, i, ri, di);
      const __m256 take = _mm256_andnot_ps(have[b], _mm256_cmp_ps(w[b][i], zero, _CMP_NEQ_UQ));
      for (int c = 0; c < 4; ++c) pivot[b][c] = _mm256_blendv_ps(pivot[b][c], ri[c], take);
      have[b] = _mm256_or_ps(have[b], take);
    }
  // Blend, each quaternion in the pivot's hemisphere: sw = copysign(w, pivot · real).
  const __m256 sign = _mm256_set1_ps(-0.0f);
  __m256 br[NB][4], bd[NB][4];
  for (int b = 0; b < NB; ++b)
    for (int c = 0; c < 4; ++c) br[b][c] = bd[b][c] = zero;
  for (int i = 0; i < k; ++i)
    for (int b = 0; b < NB; ++b) {
      __m256 ri[4], di[4];
      if (i == 0) {
        for (int c = 0; c < 4; ++c) ri[c] = r0[b][c], di[c] = d0[b][c];
      } else {
        quat(b, i, ri, di);
      }
      // Influence 0, where weighted, is the pivot: its dot product, a sum of squares, is ≥ +0 and
      // sw = |w|; where its weight is 0, sw · q adds ±0 to +0, which leaves +0.
      __m256 sw = _mm256_andnot_ps(sign, w[b][i]);
      if (i > 0) {
        __m256 dot = _mm256_mul_ps(pivot[b][0], ri[0]);  // in the portable kernel's order, for the same sign
        for (int c = 1; c < 4; ++c) dot = _mm256_add_ps(dot, _mm256_mul_ps(pivot[b][c], ri[c]));
        sw = _mm256_or_ps(sw, _mm256_and_ps(sign, dot));
      }
      for (int c = 0; c < 4; ++c) {
        br[b][c] = _mm256_add_ps(br[b][c], _mm256_mul_ps(sw, ri[c]));
        bd[b][c] = _mm256_add_ps(bd[b][c], _mm256_mul_ps(sw, di[c]));
      }
    }
  const __m256 two = _mm256_set1_ps(2.0f);
  __m256 skinned[NB], rw[NB], h[NB];
  V3 r[NB], t[NB];
  for (int b = 0; b < NB; ++b) {
    __m256 len2 = _mm256_mul_ps(br[b][0], br[b][0]);
    len2 = _mm256_add_ps(len2, _mm256_mul_ps(br[b][1], br[b][1]));
    len2 = _mm256_add_ps(len2, _mm256_mul_ps(br[b][2], br[b][2]));
    len2 = _mm256_add_ps(len2, _mm256_mul_ps(br[b][3], br[b][3]));
    skinned[b] = _mm256_cmp_ps(len2, zero, _CMP_GT_OQ);  // else no influence: the bind attributes
    h[b] = _mm256_div_ps(two, len2);  // 2/λ²: the blend is not normalised (dqs_kernel.h)
    r[b] = {br[b][0], br[b][1], br[b][2]};
    const V3 dv = {bd[b][0], bd[b][1], bd[b][2]};
    rw[b] = br[b][3];
    const __m256 dw = bd[b][3];
    // t = h (w d_v − d_w r + r × d_v)
    const V3 rxd = Cross8(r[b], dv);
    auto tc = [&](__m256 d, __m256 rc, __m256 x) {
      return _mm256_mul_ps(h[b], _mm256_add_ps(_mm256_sub_ps(_mm256_mul_ps(rw[b], d), _mm256_mul_ps(dw, rc)), x));
    };
    t[b] = {tc(dv.x, r[b].x, rxd.x), tc(dv.y, r[b].y, rxd.y), tc(dv.z, r[b].z, rxd.z)};
  }
  // x + h r × (r × x + w x)
  auto rotate = [&](int b, const V3& x) -> V3 {
    const V3 c0 = Cross8(r[b], x);
    const V3 c = {_mm256_add_ps(c0.x, _mm256_mul_ps(rw[b], x.x)), _mm256_add_ps(c0.y, _mm256_mul_ps(rw[b], x.y)),
                  _mm256_add_ps(c0.z, _mm256_mul_ps(rw[b], x.z))};
    const V3 e = Cross8(r[b], c);
    return {_mm256_add_ps(x.x, _mm256_mul_ps(h[b], e.x)), _mm256_add_ps(x.y, _mm256_mul_ps(h[b], e.y)),
            _mm256_add_ps(x.z, _mm256_mul_ps(h[b], e.z))};
  };
  V3 p[NB], p0[NB], n[NB], n0[NB], g[NB], g0[NB];
  __m256 gw[NB];  // the tangents' w (handedness), copied
  for (int b = 0; b < NB; ++b) {
    LoadXyz8(in_p[b], p0[b].x, p0[b].y, p0[b].z);
    p[b] = p0[b];
    if constexpr (kNormals) {
      LoadXyz8(in_n[b], n0[b].x, n0[b].y, n0[b].z);
      n[b] = n0[b];
    }
    if constexpr (kTangents) {
      const float* tb = in_t[b];
      const __m256 rows[4] = {Load2x128(tb, tb + 16), Load2x128(tb + 4, tb + 20), Load2x128(tb + 8, tb + 24),
                              Load2x128(tb + 12, tb + 28)};
      __m256 c[4];
      Transpose4x4x2(rows, c);
      g0[b] = {c[0], c[1], c[2]};
      gw[b] = c[3];
      g[b] = g0[b];
    }
  }
  // The stretch, for the vertices with a weighted stretched joint (per-lane select).
  for (int b = 0; b < NB && stretch; ++b) {
    bool any = false;
    for (int t8 = 0; t8 < 8 * k && !any; ++t8)
      any = ww[b][t8] != 0.0f && !dqs[std::min<std::uint32_t>(jj[b][t8], last)].rigid;
    if (!any) continue;
    alignas(32) float sm[9][8];
    alignas(32) std::uint32_t stretched[8];
    for (int l = 0; l < 8; ++l) {
      Eigen::Matrix3f s = Eigen::Matrix3f::Zero();
      bool rigid = true;
      for (int i = 0; i < k; ++i) {
        const float wi = ww[b][l * k + i];
        if (wi == 0.0f) continue;
        const DualQuatJoint& d = dqs[std::min<std::uint32_t>(jj[b][l * k + i], last)];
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
    auto apply = [](const V3& a, const V3& bb, const V3& c, const V3& x) -> V3 {  // [a bb c] x
      auto row = [&](__m256 ar, __m256 br_, __m256 cr) {
        return _mm256_add_ps(_mm256_mul_ps(ar, x.x), _mm256_add_ps(_mm256_mul_ps(br_, x.y), _mm256_mul_ps(cr, x.z)));
      };
      return {row(a.x, bb.x, c.x), row(a.y, bb.y, c.y), row(a.z, bb.z, c.z)};
    };
    p[b] = Select8(p[b], apply(c0, c1, c2, p[b]), mask);
    if constexpr (kNormals) n[b] = Select8(n[b], apply(Cross8(c1, c2), Cross8(c2, c0), Cross8(c0, c1), n[b]), mask);
    if constexpr (kTangents) g[b] = Select8(g[b], apply(c0, c1, c2, g[b]), mask);
  }
  for (int b = 0; b < NB; ++b) {
    const V3 q = rotate(b, p[b]);
    const V3 o = Select8(p0[b], {_mm256_add_ps(q.x, t[b].x), _mm256_add_ps(q.y, t[b].y), _mm256_add_ps(q.z, t[b].z)},
                         skinned[b]);
    StoreXyz8(out_p[b], o.x, o.y, o.z);
  }
  // core::SafeNormalized: v / |v| (|v|² summed as Eigen's unrolled sum: x² + (y² + z²)), 0 for a
  // zero vector.
  auto normalized = [&](const V3& m) -> V3 {
    const __m256 len = _mm256_sqrt_ps(
        _mm256_add_ps(_mm256_mul_ps(m.x, m.x), _mm256_add_ps(_mm256_mul_ps(m.y, m.y), _mm256_mul_ps(m.z, m.z))));
    const __m256 nonzero = _mm256_cmp_ps(len, zero, _CMP_GT_OQ);
    return {_mm256_and_ps(_mm256_div_ps(m.x, len), nonzero), _mm256_and_ps(_mm256_div_ps(m.y, len), nonzero),
            _mm256_and_ps(_mm256_div_ps(m.z, len), nonzero)};
  };
  if constexpr (kNormals)
    for (int b = 0; b < NB; ++b) {
      const V3 nn = Select8(n0[b], normalized(rotate(b, n[b])), skinned[b]);
      StoreXyz8(out_n[b], nn.x, nn.y, nn.z);
    }
  if constexpr (kTangents)
    for (int b = 0; b < NB; ++b) {
      const V3 u = Select8(g0[b], normalized(rotate(b, g[b])), skinned[b]);
      const __m256 rows[4] = {u.x, u.y, u.z, gw[b]};
      __m256 c[4];  // c[l] = [vertex l | vertex l + 4]
      Transpose4x4x2(rows, c);
      float* tb = out_t[b];
      for (int l = 0; l < 4; ++l) {
        _mm_storeu_ps(tb + 4 * l, _mm256_castps256_ps128(c[l]));
        _mm_storeu_ps(tb + 16 + 4 * l, _mm256_extractf128_ps(c[l], 1));
      }
    }
}

template <int K, bool kNormals, bool kTangents>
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
  const float* in_t = kTangents ? job.in_tangents.data()->data() : nullptr;
  float* out_t = kTangents ? job.out_tangents.data()->data() : nullptr;
  auto normal_at = [&](auto* base, std::size_t v) { return kNormals ? base + 3 * v : nullptr; };
  auto tangent_at = [&](auto* base, std::size_t v) { return kTangents ? base + 4 * v : nullptr; };
  std::size_t v = begin;
  alignas(32) std::uint32_t offsets[2][8 * kMax];  // this block's joint offsets and the next one's
  if (v + 8 <= end) JointOffsets8(joints + v * kk, k, last, offsets[0]);
  for (int s = 0; v + 8 <= end; v += 8, s ^= 1) {
    if (v + 16 <= end) JointOffsets8(joints + (v + 8) * kk, k, last, offsets[s ^ 1]);
    const std::uint32_t* off[1] = {offsets[s]};
    const std::uint16_t* jj[1] = {joints + v * kk};
    const float* ww[1] = {weights + v * kk};
    const float* ip[1] = {in + 3 * v};
    float* op[1] = {out + 3 * v};
    const float* inn[1] = {normal_at(in_n, v)};
    float* on[1] = {normal_at(out_n, v)};
    const float* it[1] = {tangent_at(in_t, v)};
    float* ot[1] = {tangent_at(out_t, v)};
    DqsBlocks<1, K, kNormals, kTangents>(dqs, last, k, stretch, jj, off, ww, ip, op, inn, on, it, ot);
  }
  if (v == end) return;
  // The last < 8 vertices: padded copies (weight 0, so the padding lanes compute nothing used).
  const std::size_t m = end - v;
  std::uint16_t jj[8 * 8] = {};
  float ww[8 * 8] = {}, ip[24] = {}, op[24], inn[24] = {}, on[24], itt[32] = {}, ott[32];
  std::copy(joints + v * kk, joints + end * kk, jj);
  std::copy(weights + v * kk, weights + end * kk, ww);
  std::copy(in + 3 * v, in + 3 * end, ip);
  if constexpr (kNormals) std::copy(in_n + 3 * v, in_n + 3 * end, inn);
  if constexpr (kTangents) std::copy(in_t + 4 * v, in_t + 4 * end, itt);
  const std::uint16_t* pj[1] = {jj};
  const float* pw[1] = {ww};
  const float* pip[1] = {ip};
  float* pop[1] = {op};
  const float* pinn[1] = {inn};
  float* pon[1] = {on};
  const float* pit[1] = {itt};
  float* pot[1] = {ott};
  JointOffsets8(jj, k, last, offsets[0]);
  const std::uint32_t* po[1] = {offsets[0]};
  DqsBlocks<1, K, kNormals, kTangents>(dqs, last, k, stretch, pj, po, pw, pip, pop, pinn, pon, pit, pot);
  std::copy(op, op + 3 * m, out + 3 * v);
  if constexpr (kNormals) std::copy(on, on + 3 * m, out_n + 3 * v);
  if constexpr (kTangents) std::copy(ott, ott + 4 * m, out_t + 4 * v);
}

template <bool kNormals, bool kTangents>
void DqsLanesFor(const SkinningJob& job, std::size_t begin, std::size_t end, bool stretch) {
  switch (job.influences) {
    case 4: DqsLanes<4, kNormals, kTangents>(job, begin, end, stretch); break;
    case 8: DqsLanes<8, kNormals, kTangents>(job, begin, end, stretch); break;
    default: DqsLanes<0, kNormals, kTangents>(job, begin, end, stretch); break;
  }
}

}  // namespace

void RunDqsAvx2(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const DualQuatJoint& j0 = job.dual_quats[0];
  if (j0.dual.coeffs().data() != j0.real.coeffs().data() + 4) {  // never with this DualQuatJoint
    RunDqsAvx2PerVertex(job, begin, end);
    return;
  }
  bool stretch = false;  // some joint has a stretch: the blocks then look for it per vertex
  for (const DualQuatJoint& d : job.dual_quats) stretch = stretch || !d.rigid;
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  if (tangents) {
    if (normals) DqsLanesFor<true, true>(job, begin, end, stretch);
    else DqsLanesFor<false, true>(job, begin, end, stretch);
  } else if (normals) {
    DqsLanesFor<true, false>(job, begin, end, stretch);
  } else {
    DqsLanesFor<false, false>(job, begin, end, stretch);
  }
}

}  // namespace exo::rig::detail
EXO_AVX2_END

#else

namespace exo::rig::detail {
void RunDqsAvx2(const SkinningJob&, std::size_t, std::size_t) {}  // never called: no AVX2 build here
}  // namespace exo::rig::detail

#endif
