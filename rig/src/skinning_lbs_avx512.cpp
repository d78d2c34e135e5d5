// The AVX-512 build of LBS, positions only (exo/core/cpu.h: the code between EXO_AVX512_BEGIN and
// EXO_AVX512_END is compiled for AVX-512 F/VL/DQ/BW; skinning.cpp calls it only when
// core::CpuHasAvx512(); a job with normals or tangents runs the AVX2 build, which was faster for
// normals than this kernel's first try, a cofactor per vertex across the 128-bit lanes).
//
// One vertex at a time, its blended matrix Σ w_i M_i in one 512-bit register: the column-major
// 4×4 skinning matrices load whole, column c in 128-bit lane c (row 3 carried along and ignored),
// accumulated in two chains (even and odd influences). Then p' = col0·x + col1·y + col2·z + col3
// is the sum of the four lanes of A·[x x x x | y y y y | z z z z | 1 1 1 1]. The joints' byte
// offsets are computed 16 vertices at a time in vectors, a block ahead, and read back as the
// loads' addresses (one scalar load each where clamping and scaling in scalar code cost 5
// instructions apiece), in a table on a 64-byte boundary (copied there if need be, below). Every
// vertex takes the same instructions whatever block or range it falls in (any split, the same
// bits).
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

// The sum of the four 128-bit lanes.
inline __m128 SumLanes(__m512 r) {
  const __m256 s = _mm256_add_ps(_mm512_castps512_ps256(r), _mm512_extractf32x8_ps(r, 1));
  return _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps(s, 1));
}

// A matrix table not on a 64-byte boundary (Eigen aligns a std::vector<Matrix4f> to 16) has every
// 64-byte load straddle two cache lines: 1.3× slower here (exo bench's data). Up to this many
// joints the kernel copies it to an aligned table on the stack when the range has at least 4
// vertices a joint (the copy costs about a vertex a joint).
constexpr std::size_t kAlignedJoints = 256;

template <int K>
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
  const __m512i lanes = _mm512_setr_epi32(0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3);  // x→lane 0, y→1, z→2
  const __m512 one_in_lane3 = _mm512_setr_ps(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1);
  auto matrix = [&](std::uint32_t offset) { return _mm512_loadu_ps(reinterpret_cast<const float*>(mats + offset)); };
  // Vertex v, its joints' byte offsets at o[0..k).
  auto vertex = [&](std::size_t v, const std::uint32_t* o) {
    const float* w = weights + v * kk;
    __m512 a = _mm512_mul_ps(_mm512_set1_ps(w[0]), matrix(o[0]));
    __m512 b = _mm512_setzero_ps();
    if (k > 1) b = _mm512_mul_ps(_mm512_set1_ps(w[1]), matrix(o[1]));
    for (int i = 2; i < k; i += 2) {
      a = _mm512_fmadd_ps(_mm512_set1_ps(w[i]), matrix(o[i]), a);
      if (i + 1 < k) b = _mm512_fmadd_ps(_mm512_set1_ps(w[i + 1]), matrix(o[i + 1]), b);
    }
    a = _mm512_add_ps(a, b);
    // 16 bytes at vertex v: the 4th float is vertex v+1's x, or not read at the range's end (where
    // the masked load is slow: only there).
    const __m128 xyz = v + 1 < end ? _mm_loadu_ps(in + 3 * v) : _mm_maskz_loadu_ps(0x7, in + 3 * v);
    const __m512 p = _mm512_mask_permutexvar_ps(one_in_lane3, 0x0FFF, lanes, _mm512_castps128_ps512(xyz));
    const __m128 q = SumLanes(_mm512_mul_ps(a, p));
    if (v + 1 < end) _mm_storeu_ps(out + 3 * v, q);  // the 4th float is overwritten by vertex v+1
    else _mm_mask_storeu_ps(out + 3 * v, 0x7, q);
  };
  alignas(64) std::uint32_t off[2][16 * kMaxInfluences];  // this block's offsets and the next one's
  std::size_t v = begin;
  if (v + 16 <= end) MatrixOffsets16(joints + v * kk, k, last, off[0]);
  for (int s = 0; v + 16 <= end; v += 16, s ^= 1) {
    if (v + 32 <= end) MatrixOffsets16(joints + (v + 16) * kk, k, last, off[s ^ 1]);
    for (int l = 0; l < 16; ++l) vertex(v + static_cast<std::size_t>(l), off[s] + l * k);
  }
  // The last < 16 vertices: their offsets in scalar code (the same values).
  std::uint32_t o[kMaxInfluences];
  for (; v < end; ++v) {
    for (int i = 0; i < k; ++i) o[i] = std::min<std::uint32_t>(joints[v * kk + static_cast<std::size_t>(i)], last) << 6;
    vertex(v, o);
  }
}

}  // namespace

void RunLbsAvx512(const SkinningJob& job, std::size_t begin, std::size_t end) {
  if (!job.in_normals.empty() || !job.in_tangents.empty()) {
    RunLbsAvx2(job, begin, end);
    return;
  }
  switch (job.influences) {
    case 4: Kernel<4>(job, begin, end); break;
    case 8: Kernel<8>(job, begin, end); break;
    default: Kernel<0>(job, begin, end); break;
  }
}

}  // namespace exo::rig::detail
EXO_AVX512_END

#else

namespace exo::rig::detail {
void RunLbsAvx512(const SkinningJob&, std::size_t, std::size_t) {}  // never called: no AVX-512 build here
}  // namespace exo::rig::detail

#endif
