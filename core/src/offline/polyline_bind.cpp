#include "exo/core/offline/polyline_bind.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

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

namespace {

// A bounding volume hierarchy over the segments: boxes padded so that every point A + t(B − A)
// as computed in double lies inside its segment's box; leaves of up to kLeaf segments.
struct SegmentBvh {
  static constexpr std::size_t kLeaf = 4;
  struct Node {
    Eigen::Vector3d lo, hi;
    std::uint32_t first = 0, count = 0;  // leaf: segments order[first, first + count)
    std::uint32_t left = 0, right = 0;   // inner: children (count == 0)
  };
  std::vector<Node> nodes;
  std::vector<std::uint32_t> order;

  SegmentBvh(const std::vector<Eigen::Vector3d>& A) {
    const std::size_t S = A.size() - 1;
    order.resize(S);
    for (std::size_t s = 0; s < S; ++s) order[s] = static_cast<std::uint32_t>(s);
    nodes.reserve(2 * S);
    Build(A, 0, S);
  }

  std::uint32_t Build(const std::vector<Eigen::Vector3d>& A, std::size_t b, std::size_t e) {
    Node n;
    n.lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    n.hi = -n.lo;
    for (std::size_t i = b; i < e; ++i) {
      const std::size_t s = order[i];
      n.lo = n.lo.cwiseMin(A[s]).cwiseMin(A[s + 1]);
      n.hi = n.hi.cwiseMax(A[s]).cwiseMax(A[s + 1]);
    }
    // q = A + t(B − A) rounds within a few ulps of its coordinates' magnitude: pad by far more.
    const Eigen::Vector3d pad = 1e-12 * (n.lo.cwiseAbs().cwiseMax(n.hi.cwiseAbs()).array() + 1e-300).matrix();
    n.lo -= pad;
    n.hi += pad;
    const std::uint32_t id = static_cast<std::uint32_t>(nodes.size());
    nodes.push_back(n);
    if (e - b <= kLeaf) {
      nodes[id].first = static_cast<std::uint32_t>(b);
      nodes[id].count = static_cast<std::uint32_t>(e - b);
      return id;
    }
    Eigen::Index axis = 0;
    (n.hi - n.lo).maxCoeff(&axis);
    const std::size_t m = (b + e) / 2;
    auto key = [&](std::uint32_t s) { return A[s][axis] + A[s + 1][axis]; };
    std::nth_element(order.begin() + static_cast<std::ptrdiff_t>(b), order.begin() + static_cast<std::ptrdiff_t>(m),
                     order.begin() + static_cast<std::ptrdiff_t>(e), [&](std::uint32_t x, std::uint32_t y) {
                       return key(x) < key(y) || (key(x) == key(y) && x < y);
                     });
    const std::uint32_t left = Build(A, b, m);
    const std::uint32_t right = Build(A, m, e);
    nodes[id].left = left;
    nodes[id].right = right;
    return id;
  }

  static double BoxDistance2(const Node& n, const Eigen::Vector3d& p) {
    const Eigen::Vector3d g = (n.lo - p).cwiseMax(p - n.hi).cwiseMax(0.0);
    return g.squaredNorm();
  }
};

}  // namespace

PolylineBinding BindPolyline(std::span<const Vec3f> positions, std::span<const Vec3f> rest) {
  return BindPolylineWith(positions, rest, rest.size() - 1 >= 16);
}

PolylineBinding BindPolylineReference(std::span<const Vec3f> positions, std::span<const Vec3f> rest) {
  return BindPolylineWith(positions, rest, false);
}

PolylineBinding BindPolylineWith(std::span<const Vec3f> positions, std::span<const Vec3f> rest, bool use_bvh) {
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
  std::optional<SegmentBvh> bvh;
  if (use_bvh) bvh.emplace(A);
  std::vector<std::uint32_t> stack;
  for (std::size_t i = 0; i < V; ++i) {
    const Eigen::Vector3d p = positions[i].cast<double>();
    std::size_t best = 0;
    double best_d2 = std::numeric_limits<double>::infinity(), best_t = 0;
    // The closest segment, the first (lowest s) on ties: the least (d², s).
    auto consider = [&](std::size_t s) {
      const double t = std::clamp(raw_t(p, s), 0.0, 1.0);
      const double d2 = (p - (A[s] + t * (A[s + 1] - A[s]))).squaredNorm();
      if (d2 < best_d2 || (d2 == best_d2 && s < best)) {
        best_d2 = d2;
        best = s;
        best_t = t;
      }
    };
    if (!bvh) {
      for (std::size_t s = 0; s < S; ++s) consider(s);
    } else {
      // Boxes farther than the best so far (with a margin far above the roundings of d²) hold
      // no segment as close, nor one as close (a tie): the same (d², s) as the scan of all.
      const auto& nodes = bvh->nodes;
      stack.clear();
      stack.push_back(0);
      while (!stack.empty()) {
        const SegmentBvh::Node& n = nodes[stack.back()];
        stack.pop_back();
        if (SegmentBvh::BoxDistance2(n, p) > best_d2 * (1.0 + 1e-9)) continue;
        if (n.count > 0) {
          for (std::uint32_t m = n.first; m < n.first + n.count; ++m) consider(bvh->order[m]);
          continue;
        }
        // The nearer child last, so it is visited first.
        const double dl = SegmentBvh::BoxDistance2(nodes[n.left], p), dr = SegmentBvh::BoxDistance2(nodes[n.right], p);
        if (dl <= dr) {
          stack.push_back(n.right);
          stack.push_back(n.left);
        } else {
          stack.push_back(n.left);
          stack.push_back(n.right);
        }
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
