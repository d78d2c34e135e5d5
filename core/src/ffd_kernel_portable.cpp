// The portable build of the FFD apply kernel (ffd_kernel_impl.h): 8 lanes as two GCC/Clang generic
// 4-float vectors, compiled for the base instruction set (SSE2 on x86-64). Runs on CPUs without
// AVX2/FMA, under EXO_PORTABLE_KERNELS=1 and on request (FfdKernel::kPortable).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "ffd_kernel.h"

namespace exo::core::ffd_detail {
namespace {

// Eight lanes as two 4-float GCC/Clang vectors (SSE2 registers on x86-64; plain code elsewhere).
typedef float F4 __attribute__((vector_size(16)));
typedef int I4 __attribute__((vector_size(16)));

struct Mask {
  I4 lo, hi;  // all bits set where true
  friend Mask operator&(Mask a, Mask b) { return {a.lo & b.lo, a.hi & b.hi}; }
};

struct V {
  F4 lo, hi;
  static V Set(float x) {
    const F4 v = F4{} + x;
    return {v, v};
  }
  static V Load(const float* p) {
    V r;
    std::memcpy(&r.lo, p, sizeof(F4));
    std::memcpy(&r.hi, p + 4, sizeof(F4));
    return r;
  }
  static V Bcast(const float* p) { return Set(*p); }
  void Store(float* p) const {
    std::memcpy(p, &lo, sizeof(F4));
    std::memcpy(p + 4, &hi, sizeof(F4));
  }
  float Lane(int l) const { return l < 4 ? lo[l] : hi[l - 4]; }
  friend V operator+(V a, V b) { return {a.lo + b.lo, a.hi + b.hi}; }
  friend V operator-(V a, V b) { return {a.lo - b.lo, a.hi - b.hi}; }
  friend V operator*(V a, V b) { return {a.lo * b.lo, a.hi * b.hi}; }
  friend V operator/(V a, V b) { return {a.lo / b.lo, a.hi / b.hi}; }
  friend Mask operator==(V a, V b) { return {a.lo == b.lo, a.hi == b.hi}; }
  friend Mask operator>(V a, V b) { return {a.lo > b.lo, a.hi > b.hi}; }
};

inline V Fma(V a, V b, V c) { return {a.lo * b.lo + c.lo, a.hi * b.hi + c.hi}; }
inline V Min(V a, V b) { return {b.lo < a.lo ? b.lo : a.lo, b.hi < a.hi ? b.hi : a.hi}; }
inline V Max(V a, V b) { return {a.lo < b.lo ? b.lo : a.lo, a.hi < b.hi ? b.hi : a.hi}; }
inline V Sqrt(V a) {
  float r[8];
  for (int l = 0; l < 8; ++l) r[l] = std::sqrt(a.Lane(l));
  return V::Load(r);
}
inline V Select(Mask m, V a, V b) { return {m.lo != 0 ? a.lo : b.lo, m.hi != 0 ? a.hi : b.hi}; }
inline Mask AllTrue() {
  const I4 t = I4{} - 1;
  return {t, t};
}
inline bool LaneTrue(Mask m, std::size_t l) { return (l < 4 ? m.lo[l] : m.hi[l - 4]) != 0; }
inline bool AnyFalse(Mask m) {
  for (std::size_t l = 0; l < 8; ++l)
    if (!LaneTrue(m, l)) return true;
  return false;
}

inline void LoadAoS8(const float* p, V& x, V& y, V& z) {
  float lx[8], ly[8], lz[8];
  for (int l = 0; l < 8; ++l) {
    lx[l] = p[3 * l];
    ly[l] = p[3 * l + 1];
    lz[l] = p[3 * l + 2];
  }
  x = V::Load(lx);
  y = V::Load(ly);
  z = V::Load(lz);
}
inline void StoreAoS8(float* p, V x, V y, V z) {
  for (int l = 0; l < 8; ++l) {
    p[3 * l] = x.Lane(l);
    p[3 * l + 1] = y.Lane(l);
    p[3 * l + 2] = z.Lane(l);
  }
}

#include "ffd_kernel_impl.h"

}  // namespace

void RunPortable(const KernelArgs& args) { RunKernel(args); }

}  // namespace exo::core::ffd_detail
