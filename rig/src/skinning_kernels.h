// Internal: the SIMD skinning kernels (skinning_avx2.cpp), chosen at run time by skinning.cpp.
#pragma once

#include "exo/rig/skinning.h"

namespace exo::rig::detail {

/// LBS with AVX2 + FMA; call only when the CPU has both. Same formulas as the portable kernel.
void RunLbsAvx2(const SkinningJob& job);

}  // namespace exo::rig::detail
