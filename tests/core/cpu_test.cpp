// The CPU dispatch (exo/core/cpu.h): the AVX2 builds run exactly when the CPU has AVX2 and FMA
// and EXO_PORTABLE_KERNELS=1 does not force the portable ones (ctest runs the kernel tests once
// more with it set: the portable.* tests).
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>

#include "exo/core/cpu.h"

namespace exo::core {
namespace {

TEST(Cpu, DispatchFollowsTheCpuAndTheOverride) {
  const char* force = std::getenv("EXO_PORTABLE_KERNELS");
  const bool forced = force && std::strcmp(force, "1") == 0;
#if defined(__x86_64__)
  const bool cpu = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  const bool cpu = false;
#endif
  EXPECT_EQ(CpuHasAvx2Fma(), cpu && !forced);
  EXPECT_STREQ(CpuKernelName(), cpu && !forced ? "avx2-fma" : "portable");
}

}  // namespace
}  // namespace exo::core
