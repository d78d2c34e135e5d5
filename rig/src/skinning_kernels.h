// Internal: the skinning kernels, chosen at run time by skinning.cpp (core::CpuHasAvx512(),
// core::CpuHasAvx2Fma()).
//
// Every kernel skins the vertices [begin, end) of a job whose attribute spans are all packed
// (SkinningJob::Run copies strided attributes through packed blocks first), so a kernel reads
// in_positions.data()[v] and writes out_positions.data()[v], v in [begin, end).
#pragma once

#include <cstddef>

#include "exo/rig/skinning.h"

namespace exo::rig::detail {

/// LBS with AVX2 + FMA; call only when the CPU has both. Same formulas as the portable kernel.
void RunLbsAvx2(const SkinningJob& job, std::size_t begin, std::size_t end);
/// LBS with AVX-512 (skinning_lbs_avx512.cpp), positions alone or with normals (with tangents it
/// runs RunLbsAvx2); call only when core::CpuHasAvx512(). The same bits as RunLbsAvx2.
void RunLbsAvx512(const SkinningJob& job, std::size_t begin, std::size_t end);
/// LBS in portable C++ (Eigen); the fallback, and the reference the AVX2 kernel is tested against.
void RunLbsPortable(const SkinningJob& job, std::size_t begin, std::size_t end);
/// DQS with AVX2 + FMA (skinning_dqs_avx2.cpp): 8 vertices in the lanes of 256-bit registers.
/// Agrees with the portable DqsKernel to 1e-6 (the same bits with GCC and this Eigen).
void RunDqsAvx2(const SkinningJob& job, std::size_t begin, std::size_t end);
/// DQS with AVX-512 F/VL/DQ/BW (skinning_dqs_avx512.cpp): 16 vertices in the lanes of 512-bit
/// registers; call only when core::CpuHasAvx512(). The same operations as RunDqsAvx2, so the same
/// bits as the portable DqsKernel (GCC, this Eigen; the tests ask for 1e-6).
void RunDqsAvx512(const SkinningJob& job, std::size_t begin, std::size_t end);
/// DQS with AVX2 + FMA one vertex at a time (skinning_avx2.cpp), vertices with a stretched joint
/// through the scalar DqsKernel; RunDqsAvx2's fallback should DualQuatJoint's real and dual parts
/// ever not be adjacent.
void RunDqsAvx2PerVertex(const SkinningJob& job, std::size_t begin, std::size_t end);

}  // namespace exo::rig::detail
