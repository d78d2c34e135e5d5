// The AVX2 build of the fast mean value coordinates (mean_value_kernel.h), between
// EXO_AVX2_BEGIN and EXO_AVX2_END (exo/core/cpu.h); MeanValueCoordinates calls it only when
// core::CpuHasAvx2Fma(). Compiled with the options of mean_value.cpp (core/CMakeLists.txt).
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <unordered_map>

#include "exo/core/cpu.h"
#include "exo/core/offline/cage_bind.h"

#if EXO_AVX2_BUILD
#include <immintrin.h>

EXO_AVX2_BEGIN
#if defined(__GNUC__) && !defined(__clang__)
// AVX2 without FMA here: GCC's vectoriser turns the winding number's complex product into
// vfmaddsub even under -ffp-contract=off, and the baseline's bits need separate roundings.
#pragma GCC target("no-fma")
#endif
namespace exo::core::mean_value_detail {
namespace {

#define EXO_MEAN_VALUE_AVX2 1
#include "mean_value_kernel.h"
#undef EXO_MEAN_VALUE_AVX2

}  // namespace

MeanValuePoint MeanValueAvx2(const MeanValueMesh& mesh, const Eigen::Vector3d& x, std::span<double> weights,
                             MeanValueScratch& s, bool want_winding) {
  return MeanValueKernel(mesh, x, weights, s, want_winding);
}

unsigned MeanValueLanesAvx2(const MeanValueMesh& mesh, const Eigen::Vector3d* x, double* U, double* W,
                            MeanValuePoint* out) {
  return MeanValueLanesAll(mesh, x, U, W, out);
}

void ComposeLanesAvx2(std::size_t C, const std::int32_t* col_offsets, const std::int32_t* rows, const double* values,
                      const double* b, double* w) {
  ComposeLanesKernel(C, col_offsets, rows, values, b, w);
}

}  // namespace exo::core::mean_value_detail
EXO_AVX2_END

#else

namespace exo::core::mean_value_detail {
MeanValuePoint MeanValueAvx2(const MeanValueMesh&, const Eigen::Vector3d&, std::span<double>, MeanValueScratch&,
                             bool) {
  return {};  // never called: no AVX2 build here
}
unsigned MeanValueLanesAvx2(const MeanValueMesh&, const Eigen::Vector3d*, double*, double*, MeanValuePoint*) { return 0; }
void ComposeLanesAvx2(std::size_t, const std::int32_t*, const std::int32_t*, const double*, const double*, double*) {}
}  // namespace exo::core::mean_value_detail

#endif
