// exo/core/cpu.h — the one run-time CPU dispatch of the SIMD kernels.
//
// A kernel with an AVX2 build keeps it in a `*_avx2.cpp` file beside its portable build, and the
// caller picks one with CpuHasAvx2Fma(). In the `*_avx2.cpp` file the kernel's code sits between
// EXO_AVX2_BEGIN and EXO_AVX2_END (after every #include): each function defined there is compiled
// for AVX2 + FMA (GCC's target pragma), while the standard library's and Eigen's templates, defined
// before the region, keep the baseline instruction set even when the region instantiates them. So
// no AVX2 instruction can reach a weak (inline or template) symbol that the linker might pick for
// a baseline caller — which compiling the whole file with -mavx2 -mfma does (std::max<float> and
// std::fill come out with VEX code). Put the region's code in an anonymous namespace.
#pragma once

namespace exo::core {

/// True when this CPU runs AVX2 and FMA and the portable kernels are not forced: then every kernel
/// with an AVX2 build runs it (or its AVX-512 build, see CpuHasAvx512). Checked once, on the first
/// call. In the environment, EXO_KERNELS=portable (or EXO_PORTABLE_KERNELS=1) forces the portable
/// kernels and EXO_KERNELS=avx2 the AVX2 builds even on an AVX-512 CPU (for tests and for
/// comparing the builds).
bool CpuHasAvx2Fma();

/// True when CpuHasAvx2Fma(), the CPU and the operating system run AVX-512 F, VL, DQ and BW, and
/// EXO_KERNELS does not cap the kernels at avx2 or portable: then a kernel with an AVX-512 build
/// (a `*_avx512.cpp` file) runs it; the kernels without one keep their AVX2 build.
bool CpuHasAvx512();

/// "avx512", "avx2-fma" or "portable": the widest instruction set the dispatch allows in this
/// process (a kernel without a build for it runs its next narrower one).
const char* CpuKernelName();

}  // namespace exo::core

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
/// 1 where `*_avx2.cpp` files compile their AVX2 build (x86-64 with GCC or Clang).
#define EXO_AVX2_BUILD 1
#if defined(__clang__)
#define EXO_AVX2_BEGIN _Pragma("clang attribute push (__attribute__((target(\"avx2,fma\"))), apply_to = function)")
#define EXO_AVX2_END _Pragma("clang attribute pop")
#else
#define EXO_AVX2_BEGIN _Pragma("GCC push_options") _Pragma("GCC target(\"avx2,fma\")")
#define EXO_AVX2_END _Pragma("GCC pop_options")
#endif
/// The same for `*_avx512.cpp` files: AVX-512 F, VL, DQ and BW with AVX2, FMA and F16C, between
/// EXO_AVX512_BEGIN and EXO_AVX512_END; called only when core::CpuHasAvx512().
#define EXO_AVX512_BUILD 1
#if defined(__clang__)
#define EXO_AVX512_BEGIN \
  _Pragma("clang attribute push (__attribute__((target(\"avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,f16c\"))), apply_to = function)")
#define EXO_AVX512_END _Pragma("clang attribute pop")
#else
#define EXO_AVX512_BEGIN _Pragma("GCC push_options") _Pragma("GCC target(\"avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,f16c\")")
#define EXO_AVX512_END _Pragma("GCC pop_options")
#endif
#else
#define EXO_AVX2_BUILD 0
#define EXO_AVX2_BEGIN
#define EXO_AVX2_END
#define EXO_AVX512_BUILD 0
#define EXO_AVX512_BEGIN
#define EXO_AVX512_END
#endif
