// The AVX-512 build of DQS, 16 vertices in the lanes of 512-bit registers (structure of arrays):
// positions, normals and tangents. exo/core/cpu.h: the code between EXO_AVX512_BEGIN and
// EXO_AVX512_END is compiled for AVX-512 F/VL/DQ/BW; skinning.cpp calls it only when
// core::CpuHasAvx512().
//
// The 8-lane kernel's operations (skinning_dqs_avx2.cpp) on 16 lanes, so on the same bits as the
// portable kernel: compiled without FMA contraction (rig/CMakeLists.txt), the blend, its scale
// 2/λ² (one division), the stretch, the rotation and the renormalisation of
// normals and tangents in the portable kernel's order. The joints' dual quaternions come into lanes
// as in the 8-lane kernel: per influence, the 16 vertices' real parts are loaded as 16-byte pieces
// four to a register (register m holds vertices m, 4 + m, 8 + m, 12 + m, one per 128-bit lane, put
// there by the loads), and one 4×4 transpose inside the 128-bit lanes leaves component c of
// vertices 0..15 in register c, in order: 8 shuffles for 16 vertices' real parts and 8 for their
// dual parts.

#if defined(__GNUC__) && !defined(__clang__)
// GCC 12's AVX-512 intrinsics start some results from _mm512_undefined_*() (`__m512 __Y = __Y;`),
// which -Wall reports as uninitialised once inlined; the pragmas come before any header that may
// bring <immintrin.h>, as GCC checks them where the warning points (the intrinsics' header).
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include <algorithm>
#include <cstdint>

#include <Eigen/Core>

#include "exo/core/cpu.h"
#include "skinning_kernels.h"

#if EXO_AVX512_BUILD
#include <immintrin.h>

EXO_AVX512_BEGIN
namespace exo::rig::detail {
namespace {

// The 16-byte pieces at a, b, c, d in the four 128-bit lanes of one register.
inline __m512 Load4x128(const float* a, const float* b, const float* c, const float* d) {
  __m512 r = _mm512_castps128_ps512(_mm_loadu_ps(a));
  r = _mm512_insertf32x4(r, _mm_loadu_ps(b), 1);
  r = _mm512_insertf32x4(r, _mm_loadu_ps(c), 2);
  return _mm512_insertf32x4(r, _mm_loadu_ps(d), 3);
}

// In each 128-bit lane L: out[c] element m = r[m] element c (the 4×4 transpose, lane by lane).
inline void Transpose4InLanes(const __m512 r[4], __m512 out[4]) {
  const __m512 t0 = _mm512_unpacklo_ps(r[0], r[1]), t1 = _mm512_unpackhi_ps(r[0], r[1]);
  const __m512 t2 = _mm512_unpacklo_ps(r[2], r[3]), t3 = _mm512_unpackhi_ps(r[2], r[3]);
  out[0] = _mm512_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0));
  out[1] = _mm512_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  out[2] = _mm512_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0));
  out[3] = _mm512_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
}

// Permutation indices (element i of the result takes element idx[i] of a, or of b from 16 on).
struct Indices {
  alignas(64) std::int32_t xyz_in[6][16];   // LoadXyz16: x, y, z from (p0, p1) then with p2
  alignas(64) std::int32_t xyz_out[6][16];  // StoreXyz16: p0, p1, p2 from (x, y) then with z
  alignas(64) std::int32_t quad[16];        // element 4L + e ↔ element 4e + L
};
constexpr Indices MakeIndices() {
  Indices ix{};
  for (int c = 0; c < 3; ++c)
    for (int v = 0; v < 16; ++v) {
      const int f = 3 * v + c;  // float f of the 48 (16 packed xyz)
      ix.xyz_in[2 * c][v] = f < 32 ? f : 0;
      ix.xyz_in[2 * c + 1][v] = f < 32 ? v : 16 + (f - 32);
    }
  for (int r = 0; r < 3; ++r)
    for (int e = 0; e < 16; ++e) {
      const int f = 16 * r + e, v = f / 3, c = f % 3;  // float f is component c of vertex v
      ix.xyz_out[2 * r][e] = c == 0 ? v : c == 1 ? 16 + v : 0;
      ix.xyz_out[2 * r + 1][e] = c == 2 ? 16 + v : e;
    }
  for (int p = 0; p < 16; ++p) ix.quad[p] = 4 * (p % 4) + p / 4;
  return ix;
}
constexpr Indices kIx = MakeIndices();

inline __m512i Idx(const std::int32_t* i) { return _mm512_load_si512(i); }

// 16 packed xyz (48 floats) into x, y, z lanes, and back.
inline void LoadXyz16(const float* p, __m512& x, __m512& y, __m512& z) {
  const __m512 a = _mm512_loadu_ps(p), b = _mm512_loadu_ps(p + 16), c = _mm512_loadu_ps(p + 32);
  __m512* out[3] = {&x, &y, &z};
  for (int k = 0; k < 3; ++k)
    *out[k] = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, Idx(kIx.xyz_in[2 * k]), b), Idx(kIx.xyz_in[2 * k + 1]), c);
}
inline void StoreXyz16(float* p, __m512 x, __m512 y, __m512 z) {
  for (int r = 0; r < 3; ++r)
    _mm512_storeu_ps(p + 16 * r, _mm512_permutex2var_ps(_mm512_permutex2var_ps(x, Idx(kIx.xyz_out[2 * r]), y),
                                                        Idx(kIx.xyz_out[2 * r + 1]), z));
}
// 16 packed groups of 4 floats (64 floats) into 4 registers (register c: float c of each group),
// and back.
inline void Load4x16(const float* p, __m512 out[4]) {
  const __m512 r[4] = {_mm512_loadu_ps(p), _mm512_loadu_ps(p + 16), _mm512_loadu_ps(p + 32), _mm512_loadu_ps(p + 48)};
  __m512 t[4];
  Transpose4InLanes(r, t);  // t[c] element 4L + e = float c of group 4e + L
  for (int c = 0; c < 4; ++c) out[c] = _mm512_permutexvar_ps(Idx(kIx.quad), t[c]);
}
inline void Store4x16(float* p, const __m512 in[4]) {
  __m512 t[4], r[4];
  for (int c = 0; c < 4; ++c) t[c] = _mm512_permutexvar_ps(Idx(kIx.quad), in[c]);
  Transpose4InLanes(t, r);
  for (int i = 0; i < 4; ++i) _mm512_storeu_ps(p + 16 * i, r[i]);
}

struct V3 {
  __m512 x, y, z;
};
inline V3 Cross16(const V3& a, const V3& b) {
  return {_mm512_sub_ps(_mm512_mul_ps(a.y, b.z), _mm512_mul_ps(a.z, b.y)),
          _mm512_sub_ps(_mm512_mul_ps(a.z, b.x), _mm512_mul_ps(a.x, b.z)),
          _mm512_sub_ps(_mm512_mul_ps(a.x, b.y), _mm512_mul_ps(a.y, b.x))};
}
inline V3 Select16(const V3& a, const V3& b, __mmask16 take_b) {
  return {_mm512_mask_blend_ps(take_b, a.x, b.x), _mm512_mask_blend_ps(take_b, a.y, b.y),
          _mm512_mask_blend_ps(take_b, a.z, b.z)};
}

constexpr int kMax = 8;  // influences

// The byte offsets in the joint table of a block's 16k joints jj (clamped to #J − 1), 16 at a time.
// The block's loads take their addresses from memory, one scalar load each: computed in scalar code
// (clamp, multiply) they cost 5 instructions apiece, and GCC moves vector lanes out one shuffle at a
// time. The kernel computes them a block ahead, so the loads do not wait on the stores; the empty
// asm (a compiler barrier) keeps GCC from forwarding the stores' lanes anyway.
inline void JointOffsets16(const std::uint16_t* jj, int k, std::uint32_t last, std::uint32_t* off) {
  const __m512i last16 = _mm512_set1_epi32(static_cast<int>(last));
  const __m512i size16 = _mm512_set1_epi32(static_cast<int>(sizeof(DualQuatJoint)));
  for (int t = 0; t < 16 * k; t += 16) {
    const __m512i j = _mm512_cvtepu16_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(jj + t)));
    _mm512_store_si512(off + t, _mm512_mullo_epi32(_mm512_min_epu32(j, last16), size16));
  }
  asm volatile("" : : "r"(off) : "memory");
}

// One block of 16 vertices: reads jj[16k] (off[16k], their JointOffsets16), ww[16k], in_p[48] (in_n[48], in_t[64]) and writes
// out_p[48] (out_n[48], out_t[64]). `stretch`: some joint of the job has a stretch. A vertex's
// operations are those of the portable kernel, in its order, whatever its block.
template <int K, bool kNormals, bool kTangents>
inline void DqsBlock16(const DualQuatJoint* dqs, std::uint32_t last, int k_dyn, bool stretch, const std::uint16_t* jj,
                       const std::uint32_t* off, const float* ww, const float* in_p, float* out_p, const float* in_n,
                       float* out_n, const float* in_t, float* out_t) {
  const int k = K > 0 ? K : k_dyn;
  const char* real = reinterpret_cast<const char*>(dqs[0].real.coeffs().data());
  // Weights in lanes: w[i] = weight i of the 16 vertices.
  __m512 w[kMax];
  if constexpr (K == 4) {
    Load4x16(ww, w);
  } else {
    alignas(64) float wl[kMax][16];
    for (int l = 0; l < 16; ++l)
      for (int i = 0; i < k; ++i) wl[i][l] = ww[l * k + i];
    for (int i = 0; i < k; ++i) w[i] = _mm512_load_ps(wl[i]);
  }
  // Influence i's real and dual quaternions of the 16 vertices, component c in q[c] and d[c].
  auto quat = [&](int i, __m512 q[4], __m512 d[4]) {
    auto at = [&](int l) { return reinterpret_cast<const float*>(real + off[l * k + i]); };
    __m512 rq[4], rd[4];
    for (int m = 0; m < 4; ++m) {
      const float *a = at(m), *b = at(4 + m), *c = at(8 + m), *e = at(12 + m);
      rq[m] = Load4x128(a, b, c, e);
      rd[m] = Load4x128(a + 4, b + 4, c + 4, e + 4);
    }
    Transpose4InLanes(rq, q);
    Transpose4InLanes(rd, d);
  };
  const __m512 zero = _mm512_setzero_ps();
  // The pivot: the real part of each vertex's first influence with a weight.
  __m512 r0[4], d0[4], pivot[4];
  quat(0, r0, d0);
  for (int c = 0; c < 4; ++c) pivot[c] = r0[c];
  __mmask16 have = _mm512_cmp_ps_mask(w[0], zero, _CMP_NEQ_UQ);
  for (int i = 1; i < k && have != 0xFFFF; ++i) {
    __m512 ri[4], di[4];
    quat(i, ri, di);
    const __mmask16 take = static_cast<__mmask16>(~have) & _mm512_cmp_ps_mask(w[i], zero, _CMP_NEQ_UQ);
    for (int c = 0; c < 4; ++c) pivot[c] = _mm512_mask_blend_ps(take, pivot[c], ri[c]);
    have = static_cast<__mmask16>(have | take);
  }
  // Blend, each quaternion in the pivot's hemisphere: sw = copysign(w, pivot · real).
  const __m512 sign = _mm512_set1_ps(-0.0f);
  __m512 br[4], bd[4];
  for (int c = 0; c < 4; ++c) br[c] = bd[c] = zero;
  for (int i = 0; i < k; ++i) {
    __m512 ri[4], di[4];
    if (i == 0) {
      for (int c = 0; c < 4; ++c) ri[c] = r0[c], di[c] = d0[c];
    } else {
      quat(i, ri, di);
    }
    // Influence 0, where weighted, is the pivot: its dot product, a sum of squares, is ≥ +0 and
    // sw = |w|; where its weight is 0, sw · q adds ±0 to +0, which leaves +0.
    __m512 sw = _mm512_andnot_ps(sign, w[i]);
    if (i > 0) {
      __m512 dot = _mm512_mul_ps(pivot[0], ri[0]);  // in the portable kernel's order, for the same sign
      for (int c = 1; c < 4; ++c) dot = _mm512_add_ps(dot, _mm512_mul_ps(pivot[c], ri[c]));
      sw = _mm512_or_ps(sw, _mm512_and_ps(sign, dot));
    }
    for (int c = 0; c < 4; ++c) {
      br[c] = _mm512_add_ps(br[c], _mm512_mul_ps(sw, ri[c]));
      bd[c] = _mm512_add_ps(bd[c], _mm512_mul_ps(sw, di[c]));
    }
  }
  const __m512 two = _mm512_set1_ps(2.0f);
  __m512 len2 = _mm512_mul_ps(br[0], br[0]);
  len2 = _mm512_add_ps(len2, _mm512_mul_ps(br[1], br[1]));
  len2 = _mm512_add_ps(len2, _mm512_mul_ps(br[2], br[2]));
  len2 = _mm512_add_ps(len2, _mm512_mul_ps(br[3], br[3]));
  const __mmask16 skinned = _mm512_cmp_ps_mask(len2, zero, _CMP_GT_OQ);  // else no influence: the bind attributes
  const __m512 h = _mm512_div_ps(two, len2);  // 2/λ²: the blend is not normalised (dqs_kernel.h)
  const V3 r = {br[0], br[1], br[2]}, dv = {bd[0], bd[1], bd[2]};
  const __m512 rw = br[3], dw = bd[3];
  // t = h (w d_v − d_w r + r × d_v)
  const V3 rxd = Cross16(r, dv);
  auto tc = [&](__m512 d, __m512 rc, __m512 x) {
    return _mm512_mul_ps(h, _mm512_add_ps(_mm512_sub_ps(_mm512_mul_ps(rw, d), _mm512_mul_ps(dw, rc)), x));
  };
  const V3 t = {tc(dv.x, r.x, rxd.x), tc(dv.y, r.y, rxd.y), tc(dv.z, r.z, rxd.z)};
  // x + h r × (r × x + w x)
  auto rotate = [&](const V3& x) -> V3 {
    const V3 c0 = Cross16(r, x);
    const V3 c = {_mm512_add_ps(c0.x, _mm512_mul_ps(rw, x.x)), _mm512_add_ps(c0.y, _mm512_mul_ps(rw, x.y)),
                  _mm512_add_ps(c0.z, _mm512_mul_ps(rw, x.z))};
    const V3 e = Cross16(r, c);
    return {_mm512_add_ps(x.x, _mm512_mul_ps(h, e.x)), _mm512_add_ps(x.y, _mm512_mul_ps(h, e.y)),
            _mm512_add_ps(x.z, _mm512_mul_ps(h, e.z))};
  };
  V3 p0, n0, g0;
  LoadXyz16(in_p, p0.x, p0.y, p0.z);
  V3 p = p0, n = p0, g = p0;
  __m512 gw = zero;  // the tangents' w (handedness), copied
  if constexpr (kNormals) {
    LoadXyz16(in_n, n0.x, n0.y, n0.z);
    n = n0;
  }
  if constexpr (kTangents) {
    __m512 c[4];
    Load4x16(in_t, c);
    g0 = {c[0], c[1], c[2]};
    gw = c[3];
    g = g0;
  }
  // The stretch, for the vertices with a weighted stretched joint (per-lane select).
  bool any = false;
  for (int t16 = 0; stretch && t16 < 16 * k && !any; ++t16)
    any = ww[t16] != 0.0f && !dqs[std::min<std::uint32_t>(jj[t16], last)].rigid;
  if (any) {
    alignas(64) float sm[9][16];
    __mmask16 stretched = 0;
    for (int l = 0; l < 16; ++l) {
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
      if (!rigid) stretched = static_cast<__mmask16>(stretched | (1u << l));
    }
    const V3 c0 = {_mm512_load_ps(sm[0]), _mm512_load_ps(sm[1]), _mm512_load_ps(sm[2])};
    const V3 c1 = {_mm512_load_ps(sm[3]), _mm512_load_ps(sm[4]), _mm512_load_ps(sm[5])};
    const V3 c2 = {_mm512_load_ps(sm[6]), _mm512_load_ps(sm[7]), _mm512_load_ps(sm[8])};
    auto apply = [](const V3& a, const V3& bb, const V3& c, const V3& x) -> V3 {  // [a bb c] x
      auto row = [&](__m512 ar, __m512 br_, __m512 cr) {
        return _mm512_add_ps(_mm512_mul_ps(ar, x.x), _mm512_add_ps(_mm512_mul_ps(br_, x.y), _mm512_mul_ps(cr, x.z)));
      };
      return {row(a.x, bb.x, c.x), row(a.y, bb.y, c.y), row(a.z, bb.z, c.z)};
    };
    p = Select16(p, apply(c0, c1, c2, p), stretched);
    if constexpr (kNormals) n = Select16(n, apply(Cross16(c1, c2), Cross16(c2, c0), Cross16(c0, c1), n), stretched);
    if constexpr (kTangents) g = Select16(g, apply(c0, c1, c2, g), stretched);
  }
  {
    const V3 q = rotate(p);
    const V3 o = Select16(p0, {_mm512_add_ps(q.x, t.x), _mm512_add_ps(q.y, t.y), _mm512_add_ps(q.z, t.z)}, skinned);
    StoreXyz16(out_p, o.x, o.y, o.z);
  }
  // core::SafeNormalized: v / |v| (|v|² summed as Eigen's unrolled sum: x² + (y² + z²)), 0 for a
  // zero vector.
  auto normalized = [&](const V3& m) -> V3 {
    const __m512 len = _mm512_sqrt_ps(
        _mm512_add_ps(_mm512_mul_ps(m.x, m.x), _mm512_add_ps(_mm512_mul_ps(m.y, m.y), _mm512_mul_ps(m.z, m.z))));
    const __mmask16 nonzero = _mm512_cmp_ps_mask(len, zero, _CMP_GT_OQ);
    return {_mm512_maskz_div_ps(nonzero, m.x, len), _mm512_maskz_div_ps(nonzero, m.y, len),
            _mm512_maskz_div_ps(nonzero, m.z, len)};
  };
  if constexpr (kNormals) {
    const V3 nn = Select16(n0, normalized(rotate(n)), skinned);
    StoreXyz16(out_n, nn.x, nn.y, nn.z);
  }
  if constexpr (kTangents) {
    const V3 u = Select16(g0, normalized(rotate(g)), skinned);
    const __m512 c[4] = {u.x, u.y, u.z, gw};
    Store4x16(out_t, c);
  }
}

template <int K, bool kNormals, bool kTangents>
void DqsLanes16(const SkinningJob& job, std::size_t begin, std::size_t end, bool stretch) {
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
  alignas(64) std::uint32_t off[2][16 * kMax];  // this block's joint offsets and the next one's
  if (v + 16 <= end) JointOffsets16(joints + v * kk, k, last, off[0]);
  for (int b = 0; v + 16 <= end; v += 16, b ^= 1) {
    if (v + 32 <= end) JointOffsets16(joints + (v + 16) * kk, k, last, off[b ^ 1]);
    DqsBlock16<K, kNormals, kTangents>(dqs, last, k, stretch, joints + v * kk, off[b], weights + v * kk, in + 3 * v,
                                       out + 3 * v, normal_at(in_n, v), normal_at(out_n, v), tangent_at(in_t, v),
                                       tangent_at(out_t, v));
  }
  if (v == end) return;
  // The last < 16 vertices: padded copies (weight 0, so the padding lanes compute nothing used).
  const std::size_t m = end - v;
  std::uint16_t jj[16 * 8] = {};
  float ww[16 * 8] = {}, ip[48] = {}, op[48], inn[48] = {}, on[48], itt[64] = {}, ott[64];
  std::copy(joints + v * kk, joints + end * kk, jj);
  std::copy(weights + v * kk, weights + end * kk, ww);
  std::copy(in + 3 * v, in + 3 * end, ip);
  if constexpr (kNormals) std::copy(in_n + 3 * v, in_n + 3 * end, inn);
  if constexpr (kTangents) std::copy(in_t + 4 * v, in_t + 4 * end, itt);
  JointOffsets16(jj, k, last, off[0]);
  DqsBlock16<K, kNormals, kTangents>(dqs, last, k, stretch, jj, off[0], ww, ip, op, inn, on, itt, ott);
  std::copy(op, op + 3 * m, out + 3 * v);
  if constexpr (kNormals) std::copy(on, on + 3 * m, out_n + 3 * v);
  if constexpr (kTangents) std::copy(ott, ott + 4 * m, out_t + 4 * v);
}

template <bool kNormals, bool kTangents>
void DqsLanes16For(const SkinningJob& job, std::size_t begin, std::size_t end, bool stretch) {
  switch (job.influences) {
    case 4: DqsLanes16<4, kNormals, kTangents>(job, begin, end, stretch); break;
    case 8: DqsLanes16<8, kNormals, kTangents>(job, begin, end, stretch); break;
    default: DqsLanes16<0, kNormals, kTangents>(job, begin, end, stretch); break;
  }
}

}  // namespace

void RunDqsAvx512(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const DualQuatJoint& j0 = job.dual_quats[0];
  if (j0.dual.coeffs().data() != j0.real.coeffs().data() + 4) {  // never with this DualQuatJoint
    RunDqsAvx2(job, begin, end);
    return;
  }
  bool stretch = false;  // some joint has a stretch: the blocks then look for it per vertex
  for (const DualQuatJoint& d : job.dual_quats) stretch = stretch || !d.rigid;
  const bool normals = !job.in_normals.empty(), tangents = !job.in_tangents.empty();
  if (tangents) {
    if (normals) DqsLanes16For<true, true>(job, begin, end, stretch);
    else DqsLanes16For<false, true>(job, begin, end, stretch);
  } else if (normals) {
    DqsLanes16For<true, false>(job, begin, end, stretch);
  } else {
    DqsLanes16For<false, false>(job, begin, end, stretch);
  }
}

}  // namespace exo::rig::detail
EXO_AVX512_END

#else

namespace exo::rig::detail {
void RunDqsAvx512(const SkinningJob&, std::size_t, std::size_t) {}  // never called: no AVX-512 build here
}  // namespace exo::rig::detail

#endif
