#include "exo/core/cpu.h"

#include <cstdlib>
#include <cstring>

namespace exo::core {

namespace {

bool Detect() {
  const char* force = std::getenv("EXO_PORTABLE_KERNELS");
  if (force && std::strcmp(force, "1") == 0) return false;
#if EXO_AVX2_BUILD
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

}  // namespace

bool CpuHasAvx2Fma() {
  static const bool has = Detect();
  return has;
}

const char* CpuKernelName() { return CpuHasAvx2Fma() ? "avx2-fma" : "portable"; }

}  // namespace exo::core
