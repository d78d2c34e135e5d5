// exo/core/offline/grid2d_bind.h — binding 2D grid deformation (exo/core/grid2d.h): checking the
// rest grid, and locating points in it by inverse bilinear mapping.
#pragma once

#include <Eigen/Core>

#include <optional>
#include <span>
#include <string>

#include "exo/core/grid2d.h"
#include "exo/core/mesh.h"

namespace exo::core {

/// The (u, v) with Bilinear(p00, p10, p01, p11, u, v) = p, for a convex quad (corners in the order
/// of grid2d.h). Closed form: with e = P10 − P00, f = P01 − P00, g = P00 − P10 − P01 + P11 and
/// h = p − P00, p = P(u, v) is h = u·e + v·f + uv·g; crossing with e + v·g eliminates u:
///   (g × f)·v² + (e × f + h × g)·v + h × e = 0          (× the 2D cross product),
/// solved by the cancellation-free quadratic formula; when g × f vanishes (a parallelogram, or
/// opposite edges parallel) the equation is linear. Then u = (h − v f)·(e + v g)/|e + v g|².
/// @return the root with (u, v) in [−tolerance, 1 + tolerance]², clamped to [0, 1]²; nullopt when
///         p is outside the quad.
std::optional<Eigen::Vector2d> InverseBilinear(const Eigen::Vector2d& p00, const Eigen::Vector2d& p10,
                                               const Eigen::Vector2d& p01, const Eigen::Vector2d& p11,
                                               const Eigen::Vector2d& p, double tolerance = 1e-9);

/// Checks that every cell of a rest grid (nu·nv points, point (i, j) at i + nu·j) is a strictly
/// convex quad with the orientation of the whole grid (the sign of its total area).
/// @return true when it is, else false with a reason naming the first bad cell:
///         `cell (1, 2) (points 7, 8, 11, 12) is not convex` or `... is flipped`.
bool IsValidRestGrid(std::span<const Eigen::Vector2d> rest, int nu, int nv, std::string* error);

/// Binds positions to a rest grid (checked with IsValidRestGrid first): per point its cell and
/// (u, v). Cells are found through a uniform grid of buckets over the cells' bounding boxes,
/// so binding costs O(#V + #cells) for grids of similar cell sizes.
/// @param[in] positions #V by 3, world
Grid2dBinding BindGrid2d(std::span<const Vec3f> positions, GridPlane plane, std::span<const Eigen::Vector2d> rest,
                         int nu, int nv);

}  // namespace exo::core
