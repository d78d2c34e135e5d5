// The AVX2 + FMA build of the FFD apply kernel (ffd_kernel_impl.h), compiled for those
// instructions between EXO_AVX2_BEGIN and EXO_AVX2_END (exo/core/cpu.h); ffd.cpp calls RunAvx2
// only when core::CpuHasAvx2Fma().
#include <cstddef>
#include <cstdint>

#include "exo/core/cpu.h"
#include "ffd_kernel.h"

#if EXO_AVX2_BUILD
#include <immintrin.h>

EXO_AVX2_BEGIN
namespace exo::core::ffd_detail {
namespace {

// Operators are namespace-scope functions, not in-class friends: GCC does not apply the target
// pragma of EXO_AVX2_BEGIN to friend functions defined in a class.
struct Mask {
  __m256 m;
};
inline Mask operator&(Mask a, Mask b) { return {_mm256_and_ps(a.m, b.m)}; }

struct V {
  __m256 v;
  static V Set(float x) { return {_mm256_set1_ps(x)}; }
  static V Load(const float* p) { return {_mm256_loadu_ps(p)}; }
  static V Bcast(const float* p) { return {_mm256_broadcast_ss(p)}; }
  void Store(float* p) const { _mm256_storeu_ps(p, v); }
};
inline V operator+(V a, V b) { return {_mm256_add_ps(a.v, b.v)}; }
inline V operator-(V a, V b) { return {_mm256_sub_ps(a.v, b.v)}; }
inline V operator*(V a, V b) { return {_mm256_mul_ps(a.v, b.v)}; }
inline V operator/(V a, V b) { return {_mm256_div_ps(a.v, b.v)}; }
inline Mask operator==(V a, V b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_EQ_OQ)}; }
inline Mask operator>(V a, V b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_GT_OQ)}; }

inline V Fma(V a, V b, V c) { return {_mm256_fmadd_ps(a.v, b.v, c.v)}; }
inline V Min(V a, V b) { return {_mm256_min_ps(a.v, b.v)}; }
inline V Max(V a, V b) { return {_mm256_max_ps(a.v, b.v)}; }
inline V Sqrt(V a) { return {_mm256_sqrt_ps(a.v)}; }
inline V Select(Mask m, V a, V b) { return {_mm256_blendv_ps(b.v, a.v, m.m)}; }
inline Mask AllTrue() { return {_mm256_castsi256_ps(_mm256_set1_epi32(-1))}; }
inline bool AnyFalse(Mask m) { return _mm256_movemask_ps(m.m) != 0xff; }
inline bool LaneTrue(Mask m, std::size_t l) { return (_mm256_movemask_ps(m.m) >> l) & 1; }

// 8 xyz points (24 floats, AoS) ↔ three registers (Intel, "3D vector normalization using 256-bit
// Intel AVX", the 128-bit-lane shuffle transpose).
inline void LoadAoS8(const float* p, V& x, V& y, V& z) {
  __m256 m03 = _mm256_castps128_ps256(_mm_loadu_ps(p + 0));
  __m256 m14 = _mm256_castps128_ps256(_mm_loadu_ps(p + 4));
  __m256 m25 = _mm256_castps128_ps256(_mm_loadu_ps(p + 8));
  m03 = _mm256_insertf128_ps(m03, _mm_loadu_ps(p + 12), 1);
  m14 = _mm256_insertf128_ps(m14, _mm_loadu_ps(p + 16), 1);
  m25 = _mm256_insertf128_ps(m25, _mm_loadu_ps(p + 20), 1);
  const __m256 xy = _mm256_shuffle_ps(m14, m25, _MM_SHUFFLE(2, 1, 3, 2));
  const __m256 yz = _mm256_shuffle_ps(m03, m14, _MM_SHUFFLE(1, 0, 2, 1));
  x.v = _mm256_shuffle_ps(m03, xy, _MM_SHUFFLE(2, 0, 3, 0));
  y.v = _mm256_shuffle_ps(yz, xy, _MM_SHUFFLE(3, 1, 2, 0));
  z.v = _mm256_shuffle_ps(yz, m25, _MM_SHUFFLE(3, 0, 3, 1));
}

inline void StoreAoS8(float* p, V x, V y, V z) {
  const __m256 rxy = _mm256_shuffle_ps(x.v, y.v, _MM_SHUFFLE(2, 0, 2, 0));
  const __m256 ryz = _mm256_shuffle_ps(y.v, z.v, _MM_SHUFFLE(3, 1, 3, 1));
  const __m256 rzx = _mm256_shuffle_ps(z.v, x.v, _MM_SHUFFLE(3, 1, 2, 0));
  const __m256 r03 = _mm256_shuffle_ps(rxy, rzx, _MM_SHUFFLE(2, 0, 2, 0));
  const __m256 r14 = _mm256_shuffle_ps(ryz, rxy, _MM_SHUFFLE(3, 1, 2, 0));
  const __m256 r25 = _mm256_shuffle_ps(rzx, ryz, _MM_SHUFFLE(3, 1, 3, 1));
  _mm_storeu_ps(p + 0, _mm256_castps256_ps128(r03));
  _mm_storeu_ps(p + 4, _mm256_castps256_ps128(r14));
  _mm_storeu_ps(p + 8, _mm256_castps256_ps128(r25));
  _mm_storeu_ps(p + 12, _mm256_extractf128_ps(r03, 1));
  _mm_storeu_ps(p + 16, _mm256_extractf128_ps(r14, 1));
  _mm_storeu_ps(p + 20, _mm256_extractf128_ps(r25, 1));
}

#include "ffd_kernel_impl.h"

}  // namespace

void RunAvx2(const KernelArgs& args) { RunKernel(args); }

}  // namespace exo::core::ffd_detail
EXO_AVX2_END

#else
namespace exo::core::ffd_detail {
void RunAvx2(const KernelArgs& args) { RunPortable(args); }  // never called: no AVX2 build here
}  // namespace exo::core::ffd_detail
#endif
