// The AVX-512 build of LBS, positions alone or with normals (exo/core/cpu.h: the code between
// EXO_AVX512_BEGIN and EXO_AVX512_END is compiled for AVX-512 F/VL/DQ/BW; skinning.cpp calls it
// only when core::CpuHasAvx512(); a job with tangents runs the AVX2 build).
//
// The AVX2 build's operations, element by element, so its bits: one vertex at a time, its
// blended matrix Σ w_i M_i in one 512-bit register (the column-major 4×4 skinning matrices load
// whole, row 3 carried along and ignored), p' = col0·x + col1·y + col2·z + col3 as the AVX2 build
// sums it. The joints' byte offsets are computed 16 vertices at a time in vectors, a block ahead,
// and read back as the loads' addresses (one scalar load each where clamping and scaling in
// scalar code cost 5 instructions apiece), in a table on a 64-byte boundary (copied there if need
// be, below). Normals: the block's 16 blended matrices go to the stack and come back transposed
// (16 vertices in the lanes: 16-byte pieces four to a register, a 4×4 transpose inside the
// 128-bit lanes), and the cofactor, cof(A) n and its renormalisation run in lanes with the AVX2
// build's operations (1.4× its speed, which pairs two vertices; a first try with one vertex's
// cofactor across the 128-bit lanes was slower than it). Every vertex takes the same
// instructions whatever block or range it falls in (any split, the same bits).
#if defined(__GNUC__) && !defined(__clang__)
// GCC 12's AVX-512 intrinsics start some results from _mm512_undefined_*() (`__m512 __Y = __Y;`),
// which -Wall reports as uninitialised once inlined (see skinning_dqs_avx512.cpp).
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include <algorithm>
#include <cstdint>
#include <cstring>

#include "exo/core/cpu.h"
#include "skinning_kernels.h"

#if EXO_AVX512_BUILD
#include <immintrin.h>

EXO_AVX512_BEGIN
namespace exo::rig::detail {
namespace {

constexpr int kMaxInfluences = 8;

// The byte offsets of 16 vertices' 16k joints (clamped to #J − 1) in the 64-byte matrix table;
// the empty asm (a compiler barrier) keeps GCC from moving the lanes out of the vectors one
// shuffle at a time instead of reading them back.
inline void MatrixOffsets16(const std::uint16_t* jj, int k, std::uint32_t last, std::uint32_t* off) {
  const __m512i last16 = _mm512_set1_epi32(static_cast<int>(last));
  for (int t = 0; t < 16 * k; t += 16) {
    const __m512i j = _mm512_cvtepu16_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(jj + t)));
    _mm512_store_si512(off + t, _mm512_slli_epi32(_mm512_min_epu32(j, last16), 6));
  }
  asm volatile("" : : "r"(off) : "memory");
}

// The 16-byte pieces at a, b, c, d in the four 128-bit lanes of one register.
inline __m512 Load4x128(const float* a, const float* b, const float* c, const float* d) {
  __m512 r = _mm512_castps128_ps512(_mm_loadu_ps(a));
  r = _mm512_insertf32x4(r, _mm_loadu_ps(b), 1);
  r = _mm512_insertf32x4(r, _mm_loadu_ps(c), 2);
  return _mm512_insertf32x4(r, _mm_loadu_ps(d), 3);
}
// In each 128-bit lane: out[c] element m = r[m] element c.
inline void Transpose4InLanes(const __m512 r[4], __m512 out[4]) {
  const __m512 t0 = _mm512_unpacklo_ps(r[0], r[1]), t1 = _mm512_unpackhi_ps(r[0], r[1]);
  const __m512 t2 = _mm512_unpacklo_ps(r[2], r[3]), t3 = _mm512_unpackhi_ps(r[2], r[3]);
  out[0] = _mm512_shuffle_ps(t0, t2, _MM_SHUFFLE(1, 0, 1, 0));
  out[1] = _mm512_shuffle_ps(t0, t2, _MM_SHUFFLE(3, 2, 3, 2));
  out[2] = _mm512_shuffle_ps(t1, t3, _MM_SHUFFLE(1, 0, 1, 0));
  out[3] = _mm512_shuffle_ps(t1, t3, _MM_SHUFFLE(3, 2, 3, 2));
}
struct Idx16 {
  alignas(64) std::int32_t in[6][16];   // x, y, z of 16 packed xyz: from (p0, p1), then with p2
  alignas(64) std::int32_t out[6][16];  // p0, p1, p2 from (x, y), then with z
};
constexpr Idx16 MakeIdx16() {
  Idx16 ix{};
  for (int c = 0; c < 3; ++c)
    for (int v = 0; v < 16; ++v) {
      const int f = 3 * v + c;
      ix.in[2 * c][v] = f < 32 ? f : 0;
      ix.in[2 * c + 1][v] = f < 32 ? v : 16 + (f - 32);
    }
  for (int r = 0; r < 3; ++r)
    for (int e = 0; e < 16; ++e) {
      const int f = 16 * r + e, v = f / 3, c = f % 3;
      ix.out[2 * r][e] = c == 0 ? v : c == 1 ? 16 + v : 0;
      ix.out[2 * r + 1][e] = c == 2 ? 16 + v : e;
    }
  return ix;
}
constexpr Idx16 kIdx16 = MakeIdx16();
inline __m512i I16(const std::int32_t* i) { return _mm512_load_si512(i); }

// Normals of a block of 16 vertices whose blended matrices are mats[l] (l < 16, column-major 4×4,
// row 3 ignored): cof(A) n = (a1×a2) n_x + (a2×a0) n_y + (a0×a1) n_z in lanes, renormalised by
// rsqrtps and one Newton step as the AVX2 build (0 for a zero vector). in_n[48] → out_n[48].
inline void BlockNormals16(const float (*mats)[16], const float* in_n, float* out_n) {
  __m512 col[3][3];  // col[c][r]: row r of column c, vertices 0..15
  for (int c = 0; c < 3; ++c) {
    __m512 r[4], t[4];
    for (int m = 0; m < 4; ++m) r[m] = Load4x128(mats[m] + 4 * c, mats[4 + m] + 4 * c, mats[8 + m] + 4 * c, mats[12 + m] + 4 * c);
    Transpose4InLanes(r, t);
    for (int e = 0; e < 3; ++e) col[c][e] = t[e];
  }
  auto cross = [](const __m512* a, const __m512* b, __m512* o) {
    o[0] = _mm512_fmsub_ps(a[1], b[2], _mm512_mul_ps(a[2], b[1]));
    o[1] = _mm512_fmsub_ps(a[2], b[0], _mm512_mul_ps(a[0], b[2]));
    o[2] = _mm512_fmsub_ps(a[0], b[1], _mm512_mul_ps(a[1], b[0]));
  };
  __m512 k0[3], k1[3], k2[3];
  cross(col[1], col[2], k0);
  cross(col[2], col[0], k1);
  cross(col[0], col[1], k2);
  const __m512 a = _mm512_loadu_ps(in_n), b = _mm512_loadu_ps(in_n + 16), c = _mm512_loadu_ps(in_n + 32);
  __m512 n[3];
  for (int e = 0; e < 3; ++e)
    n[e] = _mm512_permutex2var_ps(_mm512_permutex2var_ps(a, I16(kIdx16.in[2 * e]), b), I16(kIdx16.in[2 * e + 1]), c);
  __m512 o[3];
  for (int e = 0; e < 3; ++e) o[e] = _mm512_fmadd_ps(k2[e], n[2], _mm512_fmadd_ps(k1[e], n[1], _mm512_mul_ps(k0[e], n[0])));
  // The AVX2 build's Normalize3x2, component by component: |v|² summed from that component on
  // ((x² + y²) + z² for x, (y² + z²) + x² for y, (z² + x²) + y² for z), rsqrtps (in two 256-bit
  // halves: the same estimate) and one Newton step, 0 where |v|² ≤ 1e-30.
  const __m512 sq[3] = {_mm512_mul_ps(o[0], o[0]), _mm512_mul_ps(o[1], o[1]), _mm512_mul_ps(o[2], o[2])};
  for (int e = 0; e < 3; ++e) {
    const __m512 len2 = _mm512_add_ps(_mm512_add_ps(sq[e], sq[(e + 1) % 3]), sq[(e + 2) % 3]);
    const __m512 y = _mm512_insertf32x8(_mm512_castps256_ps512(_mm256_rsqrt_ps(_mm512_castps512_ps256(len2))),
                                        _mm256_rsqrt_ps(_mm512_extractf32x8_ps(len2, 1)), 1);
    const __m512 inv = _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5f), y),
                                     _mm512_fnmadd_ps(_mm512_mul_ps(len2, y), y, _mm512_set1_ps(3.0f)));
    o[e] = _mm512_maskz_mul_ps(_mm512_cmp_ps_mask(len2, _mm512_set1_ps(1e-30f), _CMP_GT_OQ), o[e], inv);
  }
  for (int r = 0; r < 3; ++r)
    _mm512_storeu_ps(out_n + 16 * r, _mm512_permutex2var_ps(_mm512_permutex2var_ps(o[0], I16(kIdx16.out[2 * r]), o[1]),
                                                            I16(kIdx16.out[2 * r + 1]), o[2]));
}

// A matrix table not on a 64-byte boundary (Eigen aligns a std::vector<Matrix4f> to 16) has every
// 64-byte load straddle two cache lines: 1.3× slower here (exo bench's data). Up to this many
// joints the kernel copies it to an aligned table on the stack when the range has at least 4
// vertices a joint (the copy costs about a vertex a joint).
constexpr std::size_t kAlignedJoints = 256;

template <int K, bool kNormals>
void Kernel(const SkinningJob& job, std::size_t begin, std::size_t end) {
  const int k = K > 0 ? K : job.influences;
  const std::size_t kk = static_cast<std::size_t>(k);
  const std::uint32_t last = static_cast<std::uint32_t>(job.world_from_bind.size() - 1);
  const char* mats = reinterpret_cast<const char*>(job.world_from_bind.data()->data());
  alignas(64) float aligned[kAlignedJoints * 16];
  const std::size_t joint_count = job.world_from_bind.size();
  if (reinterpret_cast<std::uintptr_t>(mats) % 64 != 0 && joint_count <= kAlignedJoints && end - begin >= 4 * joint_count) {
    std::memcpy(aligned, mats, joint_count * sizeof(Eigen::Matrix4f));
    mats = reinterpret_cast<const char*>(aligned);
  }
  const std::uint16_t* joints = job.joints.data();
  const float* weights = job.weights.data();
  const float* in = reinterpret_cast<const float*>(job.in_positions.data());  // packed (skinning_kernels.h)
  float* out = reinterpret_cast<float*>(job.out_positions.data());
  const __m256 ones_hi = _mm256_set_ps(1, 1, 1, 1, 0, 0, 0, 0);
  auto matrix = [&](std::uint32_t offset) { return _mm512_loadu_ps(reinterpret_cast<const float*>(mats + offset)); };
  const float* in_n = kNormals ? reinterpret_cast<const float*>(job.in_normals.data()) : nullptr;
  float* out_n = kNormals ? reinterpret_cast<float*>(job.out_normals.data()) : nullptr;
  alignas(64) float blended[16][16];  // a block's blended matrices, for its normals
  // Vertex v, its joints' byte offsets at o[0..k); its blended matrix into `keep`.
  auto vertex = [&](std::size_t v, const std::uint32_t* o, float* keep) {
    // The AVX2 build's operations element by element (the same bits): A = Σ w_i M_i by fused
    // multiply-adds from 0, in order, then lo(c01·[x|y] + c23·[z|1]) + hi(...), fused.
    const float* w = weights + v * kk;
    __m512 a = _mm512_setzero_ps();
    for (int i = 0; i < k; ++i) a = _mm512_fmadd_ps(_mm512_set1_ps(w[i]), matrix(o[i]), a);
    const float* p = in + 3 * v;
    const __m256 xy = _mm256_blend_ps(_mm256_broadcast_ss(p), _mm256_broadcast_ss(p + 1), 0xF0);
    const __m256 z1 = _mm256_blend_ps(_mm256_broadcast_ss(p + 2), ones_hi, 0xF0);
    const __m256 r = _mm256_fmadd_ps(_mm512_castps512_ps256(a), xy, _mm256_mul_ps(_mm512_extractf32x8_ps(a, 1), z1));
    const __m128 q = _mm_add_ps(_mm256_castps256_ps128(r), _mm256_extractf128_ps(r, 1));
    if (v + 1 < end) _mm_storeu_ps(out + 3 * v, q);  // the 4th float is overwritten by vertex v+1
    else _mm_mask_storeu_ps(out + 3 * v, 0x7, q);
    if constexpr (kNormals) _mm512_store_ps(keep, a);
  };
  alignas(64) std::uint32_t off[2][16 * kMaxInfluences];  // this block's offsets and the next one's
  std::size_t v = begin;
  if (v + 16 <= end) MatrixOffsets16(joints + v * kk, k, last, off[0]);
  for (int s = 0; v + 16 <= end; v += 16, s ^= 1) {
    if (v + 32 <= end) MatrixOffsets16(joints + (v + 16) * kk, k, last, off[s ^ 1]);
    for (int l = 0; l < 16; ++l) vertex(v + static_cast<std::size_t>(l), off[s] + l * k, blended[l]);
    if constexpr (kNormals) BlockNormals16(blended, in_n + 3 * v, out_n + 3 * v);
  }
  if (v == end) return;
  // The last < 16 vertices: their offsets in scalar code (the same values); their normals from
  // padded copies (zero matrices, whose normals are 0, in the other lanes).
  const std::size_t m = end - v;
  if constexpr (kNormals) std::fill(&blended[0][0], &blended[0][0] + 16 * 16, 0.0f);
  std::uint32_t o[kMaxInfluences];
  for (std::size_t l = 0; l < m; ++l) {
    for (int i = 0; i < k; ++i) o[i] = std::min<std::uint32_t>(joints[(v + l) * kk + static_cast<std::size_t>(i)], last) << 6;
    vertex(v + l, o, blended[l]);
  }
  if constexpr (kNormals) {
    float inn[48] = {}, on[48];
    std::copy(in_n + 3 * v, in_n + 3 * end, inn);
    BlockNormals16(blended, inn, on);
    std::copy(on, on + 3 * m, out_n + 3 * v);
  }
}

}  // namespace

void RunLbsAvx512(const SkinningJob& job, std::size_t begin, std::size_t end) {
  if (!job.in_tangents.empty()) {
    RunLbsAvx2(job, begin, end);
    return;
  }
  const bool normals = !job.in_normals.empty();
  switch (job.influences) {
    case 4: normals ? Kernel<4, true>(job, begin, end) : Kernel<4, false>(job, begin, end); break;
    case 8: normals ? Kernel<8, true>(job, begin, end) : Kernel<8, false>(job, begin, end); break;
    default: normals ? Kernel<0, true>(job, begin, end) : Kernel<0, false>(job, begin, end); break;
  }
}

}  // namespace exo::rig::detail
EXO_AVX512_END

#else

namespace exo::rig::detail {
void RunLbsAvx512(const SkinningJob&, std::size_t, std::size_t) {}  // never called: no AVX-512 build here
}  // namespace exo::rig::detail

#endif
