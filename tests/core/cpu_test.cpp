// The CPU dispatch (exo/core/cpu.h): the AVX2 builds run exactly when the CPU has AVX2 and FMA
// and the environment does not force the portable ones (ctest runs the kernel tests once more
// with EXO_PORTABLE_KERNELS=1: the portable.* tests); the AVX-512 builds when the CPU also has
// AVX-512 F, VL, DQ and BW and EXO_KERNELS does not cap them (the avx2.* tests set
// EXO_KERNELS=avx2).
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>

#include "exo/core/cpu.h"

namespace exo::core {
namespace {

bool EnvIs(const char* name, const char* value) {
  const char* v = std::getenv(name);
  return v && std::strcmp(v, value) == 0;
}

TEST(Cpu, DispatchFollowsTheCpuAndTheOverride) {
  const bool portable = EnvIs("EXO_PORTABLE_KERNELS", "1") || EnvIs("EXO_KERNELS", "portable");
  const bool avx2_cap = EnvIs("EXO_KERNELS", "avx2");
#if defined(__x86_64__)
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  const bool avx512 = avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw");
#else
  const bool avx2 = false, avx512 = false;
#endif
  const bool want2 = avx2 && !portable, want512 = avx512 && !portable && !avx2_cap;
  EXPECT_EQ(CpuHasAvx2Fma(), want2);
  EXPECT_EQ(CpuHasAvx512(), want512);
  EXPECT_STREQ(CpuKernelName(), want512 ? "avx512" : want2 ? "avx2-fma" : "portable");
}

}  // namespace
}  // namespace exo::core
