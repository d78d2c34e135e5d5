// The AVX-512 build of the fast mean value coordinates' lanes (mean_value_kernel.h with
// EXO_MEAN_VALUE_LANES_ONLY: 8 lanes of double in zmm registers), between EXO_AVX512_BEGIN and
// EXO_AVX512_END (exo/core/cpu.h); MeanValueCoordinatesLanes and ComposeLanes call it only when
// core::CpuHasAvx512(). Compiled with the options of mean_value.cpp (core/CMakeLists.txt): no FMA
// contraction, so each lane's operations are the portable build's and give its bits. (The
// one-point kernel is not built here: GCC's vectoriser fuses its complex product into
// vfmaddsub, which AVX-512 F carries whatever the target's "fma" says; its AVX2 build stays.)
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

#include "exo/core/cpu.h"
#include "exo/core/offline/cage_bind.h"

#if EXO_AVX512_BUILD
#include <immintrin.h>

EXO_AVX512_BEGIN
namespace exo::core::mean_value_detail {
namespace {

#define EXO_MEAN_VALUE_LANES_ONLY 1
#define EXO_MEAN_VALUE_WIDTH 8
#define EXO_MEAN_VALUE_AVX512 1
#include "mean_value_kernel.h"
#undef EXO_MEAN_VALUE_AVX512
#undef EXO_MEAN_VALUE_WIDTH
#undef EXO_MEAN_VALUE_LANES_ONLY

}  // namespace

unsigned MeanValueLanesAvx512(const MeanValueMesh& mesh, const Eigen::Vector3d* x, double* U, double* W,
                              MeanValuePoint* out) {
  return MeanValueLanesAll(mesh, x, U, W, out);
}

void ComposeLanesAvx512(std::size_t C, const std::int32_t* col_offsets, const std::int32_t* rows,
                        const double* values, const double* b, double* w) {
  ComposeLanesKernel(C, col_offsets, rows, values, b, w);
}

}  // namespace exo::core::mean_value_detail
EXO_AVX512_END

#else

namespace exo::core::mean_value_detail {
unsigned MeanValueLanesAvx512(const MeanValueMesh&, const Eigen::Vector3d*, double*, double*, MeanValuePoint*) {
  return 0;  // never called: no AVX-512 build here
}
void ComposeLanesAvx512(std::size_t, const std::int32_t*, const std::int32_t*, const double*, const double*, double*) {}
}  // namespace exo::core::mean_value_detail

#endif
