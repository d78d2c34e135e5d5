#include "exo/core/cpu.h"

#include <cstdlib>
#include <cstring>

namespace exo::core {

namespace {

enum class Level { kPortable, kAvx2, kAvx512 };

// The widest level EXO_KERNELS (or EXO_PORTABLE_KERNELS=1) allows; unset or unknown: no cap.
Level Cap() {
  const char* portable = std::getenv("EXO_PORTABLE_KERNELS");
  if (portable && std::strcmp(portable, "1") == 0) return Level::kPortable;
  const char* kernels = std::getenv("EXO_KERNELS");
  if (kernels && std::strcmp(kernels, "portable") == 0) return Level::kPortable;
  if (kernels && std::strcmp(kernels, "avx2") == 0) return Level::kAvx2;
  return Level::kAvx512;
}

Level Detect() {
#if EXO_AVX2_BUILD
  Level cpu = Level::kPortable;
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
    cpu = Level::kAvx2;
    // libgcc's and compiler-rt's feature bits for AVX-512 include the operating system's support
    // for the ZMM state (XGETBV), not only the CPUID bits.
    if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
        __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw"))
      cpu = Level::kAvx512;
  }
  const Level cap = Cap();
  return cpu < cap ? cpu : cap;
#else
  return Level::kPortable;
#endif
}

Level Current() {
  static const Level level = Detect();
  return level;
}

}  // namespace

bool CpuHasAvx2Fma() { return Current() >= Level::kAvx2; }

bool CpuHasAvx512() { return Current() >= Level::kAvx512; }

const char* CpuKernelName() {
  switch (Current()) {
    case Level::kAvx512: return "avx512";
    case Level::kAvx2: return "avx2-fma";
    default: return "portable";
  }
}

}  // namespace exo::core
