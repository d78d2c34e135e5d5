#include "exo/core/ffd_refine.h"

#include <cassert>

namespace exo::core {
namespace {

using Line = std::vector<Eigen::Vector3d>;

// Applies `map` (old line of control points → new line) to every line along `axis`, giving a
// lattice with new_count control points on that axis.
template <class Map>
std::vector<Vec3f> MapLines(const FfdLattice& from, std::span<const Vec3f> cps, int axis, const FfdLattice& to,
                            Map&& map) {
  std::vector<Vec3f> out(static_cast<std::size_t>(to.ControlPointCount()));
  const int b = (axis + 1) % 3, c = (axis + 2) % 3;
  std::array<int, 3> idx{};
  for (int jb = 0; jb <= from.divisions[b]; ++jb)
    for (int jc = 0; jc <= from.divisions[c]; ++jc) {
      idx[b] = jb;
      idx[c] = jc;
      Line line;
      for (int i = 0; i <= from.divisions[axis]; ++i) {
        idx[axis] = i;
        line.push_back(cps[static_cast<std::size_t>(from.Index(idx[0], idx[1], idx[2]))].cast<double>());
      }
      const Line next = map(line);
      assert(static_cast<int>(next.size()) == to.divisions[axis] + 1);
      for (int i = 0; i <= to.divisions[axis]; ++i) {
        idx[axis] = i;
        out[static_cast<std::size_t>(to.Index(idx[0], idx[1], idx[2]))] = next[static_cast<std::size_t>(i)].cast<float>();
      }
    }
  return out;
}

}  // namespace

FfdLatticePoints ElevateBezierDegree(const FfdLattice& lattice, std::span<const Vec3f> cps, int axis) {
  FfdLatticePoints r{lattice, {}};
  r.lattice.divisions[axis] += 1;
  r.control_points = MapLines(lattice, cps, axis, r.lattice, [](const Line& P) {
    const int n = static_cast<int>(P.size()) - 1;
    Line Q(P.size() + 1);
    for (int i = 0; i <= n + 1; ++i) {
      const double a = static_cast<double>(i) / (n + 1);
      Eigen::Vector3d q = Eigen::Vector3d::Zero();
      if (i > 0) q += a * P[static_cast<std::size_t>(i - 1)];
      if (i <= n) q += (1 - a) * P[static_cast<std::size_t>(i)];
      Q[static_cast<std::size_t>(i)] = q;
    }
    return Q;
  });
  return r;
}

std::array<FfdLatticePoints, 2> SubdivideBezier(const FfdLattice& lattice, std::span<const Vec3f> cps, int axis,
                                                double tau) {
  std::array<FfdLatticePoints, 2> r{FfdLatticePoints{lattice, {}}, FfdLatticePoints{lattice, {}}};
  const Vec3f A = lattice.axes.col(axis);
  r[0].lattice.axes.col(axis) = (tau * A.cast<double>()).cast<float>();
  r[1].lattice.origin = (lattice.origin.cast<double>() + tau * A.cast<double>()).cast<float>();
  r[1].lattice.axes.col(axis) = ((1 - tau) * A.cast<double>()).cast<float>();
  // de Casteljau: the left half takes the first point of every level, the right half the last.
  auto split = [tau](const Line& P, bool left) {
    Line b = P, out(P.size());
    const std::size_t n = P.size() - 1;
    for (std::size_t level = 0; level <= n; ++level) {
      if (left) out[level] = b[0];
      else out[n - level] = b[n - level];
      for (std::size_t i = 0; i + level < n; ++i) b[i] = (1 - tau) * b[i] + tau * b[i + 1];
    }
    return out;
  };
  r[0].control_points = MapLines(lattice, cps, axis, r[0].lattice, [&](const Line& P) { return split(P, true); });
  r[1].control_points = MapLines(lattice, cps, axis, r[1].lattice, [&](const Line& P) { return split(P, false); });
  return r;
}

FfdLatticePoints InsertBSplineKnots(const FfdLattice& lattice, std::span<const Vec3f> cps, int axis) {
  const int p = lattice.Degrees()[axis], c = lattice.Cells()[axis];
  FfdLatticePoints r{lattice, {}};
  r.lattice.divisions[axis] += c;
  const std::vector<double> knots = lattice.Knots(axis);
  r.control_points = MapLines(lattice, cps, axis, r.lattice, [&](const Line& P0) {
    Line P = P0;
    std::vector<double> U = knots;
    for (int cell = 0; cell < c; ++cell) {
      // Boehm: insert x into span k (U[k] <= x < U[k+1]).
      const double x = (cell + 0.5) / c;
      int k = p;
      while (k + 1 < static_cast<int>(U.size()) && U[static_cast<std::size_t>(k + 1)] <= x) ++k;
      Line Q(P.size() + 1);
      for (int i = 0; i <= static_cast<int>(P.size()); ++i) {
        const std::size_t si = static_cast<std::size_t>(i);
        if (i <= k - p) {
          Q[si] = P[si];
        } else if (i <= k) {
          const double a = (x - U[si]) / (U[si + static_cast<std::size_t>(p)] - U[si]);
          Q[si] = a * P[si] + (1 - a) * P[si - 1];
        } else {
          Q[si] = P[si - 1];
        }
      }
      U.insert(U.begin() + k + 1, x);
      P = std::move(Q);
    }
    return P;
  });
  return r;
}

}  // namespace exo::core
