// Internal: the SIMD skinning kernels (skinning_avx2.cpp), chosen at run time by skinning.cpp.
#pragma once

#include "exo/rig/skinning.h"

namespace exo::rig::detail {

/// LBS with AVX2 + FMA; call only when the CPU has both. Same formulas as the portable kernel.
void RunLbsAvx2(const SkinningJob& job);
/// LBS in portable C++ (Eigen); the fallback, and the reference the AVX2 kernel is tested against.
void RunLbsPortable(const SkinningJob& job);
/// DQS compiled for AVX2 + FMA (same code as the portable DqsKernel).
void RunDqsAvx2(const SkinningJob& job);
/// True when the CPU runs AVX2 and FMA (checked once).
bool HasAvx2Fma();

}  // namespace exo::rig::detail
