#include "exo/core/offline/polyline_bind.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <utility>

namespace exo::core {

bool IsValidPolyline(std::span<const Vec3f> rest, std::string* error) {
  auto fail = [error](std::string why) {
    if (error) *error = std::move(why);
    return false;
  };
  if (rest.size() < 2) return fail("a polyline needs at least 2 points, got " + std::to_string(rest.size()));
  for (std::size_t k = 0; k < rest.size(); ++k)
    if (!rest[k].allFinite()) return fail("point " + std::to_string(k) + " is not finite");
  for (std::size_t s = 0; s + 1 < rest.size(); ++s)
    if (!((rest[s + 1] - rest[s]).cast<double>().norm() > 0.0))
      return fail("segment " + std::to_string(s) + " (points " + std::to_string(s) + ", " + std::to_string(s + 1) +
                  ") has zero length");
  return true;
}

PolylineBinding BindPolyline(std::span<const Vec3f> positions, std::span<const Vec3f> rest) {
  const std::size_t P = rest.size(), S = P - 1, V = positions.size();
  PolylineBinding b;
  b.point_count = static_cast<std::int32_t>(P);
  b.segments.resize(V);
  b.t.resize(V);
  b.wedge.assign(V, -1.0f);
  b.offsets.resize(V);
  std::vector<Eigen::Vector3d> A(P), dir(S);
  std::vector<double> length2(S);
  for (std::size_t k = 0; k < P; ++k) A[k] = rest[k].cast<double>();
  for (std::size_t s = 0; s < S; ++s) {
    length2[s] = (A[s + 1] - A[s]).squaredNorm();
    dir[s] = (A[s + 1] - A[s]) / std::sqrt(length2[s]);
  }
  // Raw (unclamped) parameter of p along segment s.
  auto raw_t = [&](const Eigen::Vector3d& p, std::size_t s) { return (p - A[s]).dot(A[s + 1] - A[s]) / length2[s]; };
  for (std::size_t i = 0; i < V; ++i) {
    const Eigen::Vector3d p = positions[i].cast<double>();
    std::size_t best = 0;
    double best_d2 = std::numeric_limits<double>::infinity(), best_t = 0;
    for (std::size_t s = 0; s < S; ++s) {
      const double t = std::clamp(raw_t(p, s), 0.0, 1.0);
      const double d2 = (p - (A[s] + t * (A[s + 1] - A[s]))).squaredNorm();
      if (d2 < best_d2) {
        best_d2 = d2;
        best = s;
        best_t = t;
      }
    }
    // The outer side of a bend: the closest point is joint J = A[a+1] of segments a and a+1, and p
    // is beyond the end of a and before the start of a+1.
    std::size_t a = S;
    if (best_t == 1.0 && best + 1 < S && raw_t(p, best + 1) <= 0.0) a = best;
    if (best_t == 0.0 && best > 0 && raw_t(p, best - 1) >= 1.0) a = best - 1;
    if (a < S) {
      const Eigen::Vector3d e = p - A[a + 1];
      const double n = e.norm();
      if (n > 0.0) {
        const double ta = std::asin(std::min(1.0, std::abs(e.dot(dir[a])) / n));
        const double tb = std::asin(std::min(1.0, std::abs(e.dot(dir[a + 1])) / n));
        b.segments[i] = static_cast<std::int32_t>(a);
        b.t[i] = 1.0f;
        b.wedge[i] = static_cast<float>(ta + tb > 0.0 ? ta / (ta + tb) : 0.5);
        b.offsets[i] = e.cast<float>();
        continue;
      }
    }
    b.segments[i] = static_cast<std::int32_t>(best);
    b.t[i] = static_cast<float>(best_t);
    b.offsets[i] = (p - (A[best] + best_t * (A[best + 1] - A[best]))).cast<float>();
  }
  return b;
}

}  // namespace exo::core
