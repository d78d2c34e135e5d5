// The portable build of the FFD apply kernel (ffd_kernel_impl.h): 8-lane float arrays, compiled
// for the base instruction set (the compiler vectorises the lane loops where it can). Runs on CPUs
// without AVX2/FMA, and on request (FfdKernel::kPortable).
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "ffd_kernel.h"

namespace exo::core::ffd_detail {
namespace {

struct Mask {
  bool b[8];
  friend Mask operator&(Mask a, Mask c) {
    Mask r;
    for (int l = 0; l < 8; ++l) r.b[l] = a.b[l] && c.b[l];
    return r;
  }
};

struct V {
  float v[8];
  static V Set(float x) {
    V r;
    for (int l = 0; l < 8; ++l) r.v[l] = x;
    return r;
  }
  static V Load(const float* p) {
    V r;
    for (int l = 0; l < 8; ++l) r.v[l] = p[l];
    return r;
  }
  static V Bcast(const float* p) { return Set(*p); }
  void Store(float* p) const {
    for (int l = 0; l < 8; ++l) p[l] = v[l];
  }
#define EXO_FFD_BINARY(op)                                   \
  friend V operator op(V a, V b) {                           \
    V r;                                                     \
    for (int l = 0; l < 8; ++l) r.v[l] = a.v[l] op b.v[l];   \
    return r;                                                \
  }
  EXO_FFD_BINARY(+)
  EXO_FFD_BINARY(-)
  EXO_FFD_BINARY(*)
  EXO_FFD_BINARY(/)
#undef EXO_FFD_BINARY
  friend Mask operator==(V a, V b) {
    Mask m;
    for (int l = 0; l < 8; ++l) m.b[l] = a.v[l] == b.v[l];
    return m;
  }
  friend Mask operator>(V a, V b) {
    Mask m;
    for (int l = 0; l < 8; ++l) m.b[l] = a.v[l] > b.v[l];
    return m;
  }
};

inline V Fma(V a, V b, V c) {
  V r;
  for (int l = 0; l < 8; ++l) r.v[l] = a.v[l] * b.v[l] + c.v[l];
  return r;
}
inline V Min(V a, V b) {
  V r;
  for (int l = 0; l < 8; ++l) r.v[l] = b.v[l] < a.v[l] ? b.v[l] : a.v[l];
  return r;
}
inline V Max(V a, V b) {
  V r;
  for (int l = 0; l < 8; ++l) r.v[l] = a.v[l] < b.v[l] ? b.v[l] : a.v[l];
  return r;
}
inline V Sqrt(V a) {
  V r;
  for (int l = 0; l < 8; ++l) r.v[l] = std::sqrt(a.v[l]);
  return r;
}
inline V Select(Mask m, V a, V b) {
  V r;
  for (int l = 0; l < 8; ++l) r.v[l] = m.b[l] ? a.v[l] : b.v[l];
  return r;
}
inline Mask AllTrue() {
  Mask m;
  for (int l = 0; l < 8; ++l) m.b[l] = true;
  return m;
}
inline bool AnyFalse(Mask m) {
  for (int l = 0; l < 8; ++l)
    if (!m.b[l]) return true;
  return false;
}
inline bool LaneTrue(Mask m, std::size_t l) { return m.b[l]; }

inline void LoadAoS8(const float* p, V& x, V& y, V& z) {
  for (int l = 0; l < 8; ++l) {
    x.v[l] = p[3 * l];
    y.v[l] = p[3 * l + 1];
    z.v[l] = p[3 * l + 2];
  }
}
inline void StoreAoS8(float* p, V x, V y, V z) {
  for (int l = 0; l < 8; ++l) {
    p[3 * l] = x.v[l];
    p[3 * l + 1] = y.v[l];
    p[3 * l + 2] = z.v[l];
  }
}

#include "ffd_kernel_impl.h"

}  // namespace

void RunPortable(const KernelArgs& args) { RunKernel(args); }

}  // namespace exo::core::ffd_detail
