// Internal: the interface between FfdJob (ffd.cpp) and the apply kernels (ffd_kernel_*.cpp).
// Plain pointers only, so the AVX2 translation unit includes no Eigen or standard library inline
// code that the linker could merge into code running on CPUs without AVX2.
#pragma once

#include <cstddef>
#include <cstdint>

namespace exo::core::ffd_detail {

inline constexpr int kMaxOrder = 8;  // kFfdMaxDegree + 1

struct KernelArgs {
  // Lattice.
  int order[3];            // degree + 1 per axis
  int cells[3];            // cells per axis
  int stride_i, stride_j;  // control point index strides along S and T ((m+1)(n+1), n+1)
  const double* basis[3];  // per axis: [cell][q][p] coefficients of N_q in x = 2r − 1
  float origin[3];
  float axes[9];           // S, T, U, each xyz
  float axes_t[9];         // sign(det A)·Aᵀ, row-major: maps a rest normal before cof(M)
  int outside;             // 0 keep, 1 extrapolate, 2 falloff
  float falloff;
  // Control points, xyz interleaved, flattened order.
  const float* control_points;
  // Bind table.
  const float* s;
  const float* t;
  const float* u;
  const std::uint32_t* cell;   // null: one cell
  const std::uint32_t* order_out;  // null: identity
  std::size_t begin, end;
  // Outputs (xyz of entry i at base + stride·i, output order; stride 3 is packed, the fast path).
  float* out_positions;
  const float* in_normals;     // null: positions only
  float* out_normals;
  std::size_t out_positions_stride, in_normals_stride, out_normals_stride;  // in floats, ≥ 3
  // Normals of falloff points outside the lattice (a non-linear blend): computed one by one by
  // the reference, identically whatever the split; `normal` holds the input normal on entry.
  void (*outside_normal)(const void* context, std::size_t slot, float* normal);
  const void* context;
};

void RunPortable(const KernelArgs& args);
void RunAvx2(const KernelArgs& args);

}  // namespace exo::core::ffd_detail
