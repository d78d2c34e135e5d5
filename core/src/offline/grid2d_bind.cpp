#include "exo/core/offline/grid2d_bind.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <utility>

namespace exo::core {
namespace {

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

}  // namespace

std::optional<Eigen::Vector2d> InverseBilinear(const Eigen::Vector2d& p00, const Eigen::Vector2d& p10,
                                               const Eigen::Vector2d& p01, const Eigen::Vector2d& p11,
                                               const Eigen::Vector2d& p, double tolerance) {
  const Eigen::Vector2d e = p10 - p00, f = p01 - p00, g = p00 - p10 - p01 + p11, h = p - p00;
  const double k2 = Cross(g, f), k1 = Cross(e, f) + Cross(h, g), k0 = Cross(h, e);
  double roots[2];
  int n = 0;
  // |k2| relative to the cell's area scale: below it the quadratic term is rounding noise.
  const double scale = std::abs(Cross(e, f)) + std::abs(Cross(g, f)) + std::abs(Cross(e, g));
  if (std::abs(k2) <= 1e-12 * scale) {
    if (k1 == 0.0) return std::nullopt;
    roots[n++] = -k0 / k1;
  } else {
    double disc = k1 * k1 - 4.0 * k0 * k2;
    if (disc < 0.0) {
      if (disc < -1e-12 * k1 * k1) return std::nullopt;
      disc = 0.0;
    }
    const double q = -0.5 * (k1 + std::copysign(std::sqrt(disc), k1));
    roots[n++] = q / k2;
    if (q != 0.0) roots[n++] = k0 / q;
  }
  std::optional<Eigen::Vector2d> best;
  double best_excess = tolerance;
  for (int r = 0; r < n; ++r) {
    const double v = roots[r];
    const Eigen::Vector2d d = e + v * g;
    const double dd = d.squaredNorm();
    if (!(dd > 0.0)) continue;
    const double u = (h - v * f).dot(d) / dd;
    // How far outside [0, 1]² the root lies (0 inside).
    const double excess = std::max({-u, u - 1.0, -v, v - 1.0, 0.0});
    if (excess <= best_excess) {
      best_excess = excess;
      best = Eigen::Vector2d(std::clamp(u, 0.0, 1.0), std::clamp(v, 0.0, 1.0));
    }
  }
  return best;
}

bool IsValidRestGrid(std::span<const Eigen::Vector2d> rest, int nu, int nv, std::string* error) {
  auto fail = [error](std::string why) {
    if (error) *error = std::move(why);
    return false;
  };
  if (nu < 2 || nv < 2 || rest.size() != static_cast<std::size_t>(nu) * static_cast<std::size_t>(nv))
    return fail("a rest grid needs nu, nv >= 2 and nu·nv points");
  auto at = [&](int i, int j) -> const Eigen::Vector2d& { return rest[static_cast<std::size_t>(i + nu * j)]; };
  double total = 0;
  for (int j = 0; j + 1 < nv; ++j)
    for (int i = 0; i + 1 < nu; ++i) {
      const Eigen::Vector2d q[4] = {at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)};
      for (int c = 0; c < 4; ++c) total += 0.5 * Cross(q[c], q[(c + 1) % 4]);
    }
  if (!(total != 0.0)) return fail("the rest grid has no area");
  const double sign = total > 0 ? 1.0 : -1.0;
  for (int j = 0; j + 1 < nv; ++j)
    for (int i = 0; i + 1 < nu; ++i) {
      // Corners in cyclic order P00, P10, P11, P01; convex when every corner turns the same way.
      const Eigen::Vector2d q[4] = {at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)};
      int positive = 0, negative = 0;
      for (int c = 0; c < 4; ++c) {
        const double turn = sign * Cross(q[(c + 1) % 4] - q[c], q[(c + 3) % 4] - q[c]);
        positive += turn > 0;
        negative += turn < 0;
      }
      if (positive == 4) continue;
      const int i00 = i + nu * j;
      const std::string name = "cell (" + std::to_string(i) + ", " + std::to_string(j) + ") (points " +
                               std::to_string(i00) + ", " + std::to_string(i00 + 1) + ", " +
                               std::to_string(i00 + nu) + ", " + std::to_string(i00 + nu + 1) + ")";
      return fail(name + (negative == 4 ? " is flipped (its orientation is opposite to the grid's)"
                                        : " is not strictly convex"));
    }
  return true;
}

Grid2dBinding BindGrid2d(std::span<const Vec3f> positions, GridPlane plane, std::span<const Eigen::Vector2d> rest,
                         int nu, int nv) {
  Grid2dBinding b;
  b.plane = plane;
  b.nu = nu;
  b.nv = nv;
  b.cells.assign(positions.size(), -1);
  b.uv.assign(positions.size(), Vec2f::Zero());
  const int a0 = PlaneFirstAxis(plane), a1 = PlaneSecondAxis(plane);
  const int cu = nu - 1, cv = nv - 1, cell_count = cu * cv;
  auto corner = [&](int c, int k) -> const Eigen::Vector2d& {
    const int i = c % cu, j = c / cu;
    const int di = k & 1, dj = k >> 1;  // k: 0 = P00, 1 = P10, 2 = P01, 3 = P11
    return rest[static_cast<std::size_t>(i + di + nu * (j + dj))];
  };
  // Cell bounding boxes, and a uniform bucket grid (about one bucket per cell) over their union.
  std::vector<Eigen::AlignedBox2d> boxes(static_cast<std::size_t>(cell_count));
  Eigen::AlignedBox2d all;
  for (int c = 0; c < cell_count; ++c) {
    for (int k = 0; k < 4; ++k) boxes[c].extend(corner(c, k));
    all.extend(boxes[c]);
  }
  const Eigen::Vector2d extent = all.sizes().cwiseMax(1e-300);
  const double aspect = extent.x() / extent.y();
  // Clamped in double before the cast: a very thin grid has an enormous (or infinite) aspect.
  const int gx = static_cast<int>(std::clamp(std::ceil(std::sqrt(cell_count * aspect)), 1.0, 2048.0));
  const int gy = static_cast<int>(std::clamp(std::ceil(static_cast<double>(cell_count) / gx), 1.0, 2048.0));
  auto bucket_of = [&](double x, int n, int axis) {
    const double t = (x - all.min()[axis]) / extent[axis] * n;
    return std::clamp(static_cast<int>(std::floor(t)), 0, n - 1);
  };
  std::vector<int> bucket_offsets(static_cast<std::size_t>(gx * gy) + 1, 0), bucket_cells;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<int> fill(bucket_offsets.begin(), bucket_offsets.end() - 1);
    for (int c = 0; c < cell_count; ++c) {
      const int x0 = bucket_of(boxes[c].min().x(), gx, 0), x1 = bucket_of(boxes[c].max().x(), gx, 0);
      const int y0 = bucket_of(boxes[c].min().y(), gy, 1), y1 = bucket_of(boxes[c].max().y(), gy, 1);
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          if (pass == 0) ++bucket_offsets[static_cast<std::size_t>(x + gx * y) + 1];
          else bucket_cells[static_cast<std::size_t>(fill[static_cast<std::size_t>(x + gx * y)]++)] = c;
        }
    }
    if (pass == 0) {
      for (std::size_t k = 1; k < bucket_offsets.size(); ++k) bucket_offsets[k] += bucket_offsets[k - 1];
      bucket_cells.resize(static_cast<std::size_t>(bucket_offsets.back()));
    }
  }
  const double pad = 1e-9 * extent.maxCoeff();
  for (std::size_t k = 0; k < positions.size(); ++k) {
    const Eigen::Vector2d p(positions[k][a0], positions[k][a1]);
    if (all.exteriorDistance(p) > pad) continue;
    const int bx = bucket_of(p.x(), gx, 0), by = bucket_of(p.y(), gy, 1);
    const std::size_t bucket = static_cast<std::size_t>(bx + gx * by);
    // Cells are listed in increasing index order, so the first match is deterministic.
    for (int e = bucket_offsets[bucket]; e < bucket_offsets[bucket + 1]; ++e) {
      const int c = bucket_cells[static_cast<std::size_t>(e)];
      if (boxes[c].exteriorDistance(p) > pad) continue;
      if (auto uv = InverseBilinear(corner(c, 0), corner(c, 1), corner(c, 2), corner(c, 3), p)) {
        b.cells[k] = c;
        b.uv[k] = uv->cast<float>();
        break;
      }
    }
  }
  return b;
}

}  // namespace exo::core
