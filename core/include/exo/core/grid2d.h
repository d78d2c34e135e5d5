// exo/core/grid2d.h — 2D grid deformation (the film "Hunger", Burtnyk &
// Wein 1976): a point is located in its cell of a rest grid, given its bilinear coordinates
// (u, v) there (offline/grid2d_bind.h, by inverse bilinear mapping), and placed at the same (u, v)
// of the deformed cell:
//   P(u, v) = (1−u)(1−v)·P00 + (1−u)v·P01 + u(1−v)·P10 + uv·P11,
// with P00 = point (i, j), P10 = (i+1, j), P01 = (i, j+1), P11 = (i+1, j+1) of the grid.
// Grids have nu by nv points, point (i, j) at index i + nu·j, i along the plane's first axis.
// The coordinate normal to the plane passes through; points outside the rest grid are unchanged.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "exo/core/job.h"
#include "exo/core/mesh.h"

namespace exo::core {

using Vec2f = Eigen::Vector2f;

/// The plane a 2D grid lies in: its (first, second) axes, the third passes through.
enum class GridPlane { kXY, kYZ, kZX };
inline int PlaneFirstAxis(GridPlane p) { return p == GridPlane::kXY ? 0 : p == GridPlane::kYZ ? 1 : 2; }
inline int PlaneSecondAxis(GridPlane p) { return p == GridPlane::kXY ? 1 : p == GridPlane::kYZ ? 2 : 0; }

/// The bilinear patch P(u, v) above, with corners in the order P00, P10, P01, P11.
template <class Vec2>
Vec2 Bilinear(const Vec2& p00, const Vec2& p10, const Vec2& p01, const Vec2& p11,
              typename Vec2::Scalar u, typename Vec2::Scalar v) {
  using S = typename Vec2::Scalar;
  return (S(1) - u) * (S(1) - v) * p00 + (S(1) - u) * v * p01 + u * (S(1) - v) * p10 + u * v * p11;
}

/// The bind table: each vertex's cell in the rest grid and its (u, v) there.
struct Grid2dBinding {
  GridPlane plane = GridPlane::kXY;
  std::int32_t nu = 0, nv = 0;     ///< grid points along the plane's first and second axes (≥ 2)
  std::vector<std::int32_t> cells; ///< #V: cell i + (nu−1)·j (corner (i, j)), or −1 outside the grid
  std::vector<Vec2f> uv;           ///< #V: bilinear coordinates in [0, 1]² (unused outside)

  std::size_t vertex_count() const { return cells.size(); }
  std::size_t inside_count() const;
  bool IsValid(std::string* error) const;
};

/// The 2D grid apply job (exo/core/job.h's contract): vertex k of [begin, end) reads
/// in_positions[k] and its bind row k and writes out_positions[k]. Positions are strided spans
/// (packed is the fast path, any stride gives the same bits); out may be in itself (in place) but
/// may not overlap it otherwise.
struct Grid2dJob {
  const Grid2dBinding* binding = nullptr;
  std::span<const Vec2f> deformed;        ///< nu·nv points of the deformed grid, in the plane
  StridedSpan<const Vec3f> in_positions;  ///< #V by 3 rest positions, world
  StridedSpan<Vec3f> out_positions;       ///< #V by 3, world; may be in_positions itself
  std::size_t begin = 0, end = kJobEnd;   ///< the vertices placed

  bool Validate(const char** reason = nullptr) const;
  bool Run() const;
  std::size_t size() const { return in_positions.size(); }
  Grid2dJob Slice(std::size_t b, std::size_t e) const { return SliceOf(*this, b, e); }
};

}  // namespace exo::core
