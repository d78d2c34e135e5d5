// Triangle-soup self-intersections through CGAL: the one translation unit of exo_rig_offline that
// includes CGAL (built apart, with CGAL's -frounding-math, rig/CMakeLists.txt). The same scheme as
// CGAL::Polygon_mesh_processing::self_intersections, on a soup: candidate pairs from
// box_intersection_d over the triangles' bounding boxes, then the exact-predicate triangle test of
// Epick; pairs that share a vertex index are skipped (neighbours touch by construction).
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/box_intersection_d.h>
#include <CGAL/intersections.h>

#include <algorithm>
#include <vector>

#include "exo/rig/offline/quality.h"

namespace exo::rig {

std::vector<std::pair<std::uint32_t, std::uint32_t>> SelfIntersections(std::span<const core::Vec3f> positions,
                                                                       std::span<const std::uint32_t> triangles) {
  using K = CGAL::Exact_predicates_inexact_constructions_kernel;
  using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, std::uint32_t>;
  const std::size_t nf = triangles.size() / 3;
  auto point = [&](std::uint32_t v) {
    return K::Point_3(positions[v].x(), positions[v].y(), positions[v].z());
  };
  std::vector<Box> boxes;
  boxes.reserve(nf);
  for (std::size_t f = 0; f < nf; ++f) {
    const std::uint32_t* t = &triangles[3 * f];
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) continue;
    const auto bb = point(t[0]).bbox() + point(t[1]).bbox() + point(t[2]).bbox();
    boxes.emplace_back(bb, static_cast<std::uint32_t>(f));
  }
  std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
  auto test = [&](const Box& a, const Box& b) {
    const std::uint32_t* ta = &triangles[3 * static_cast<std::size_t>(a.info())];
    const std::uint32_t* tb = &triangles[3 * static_cast<std::size_t>(b.info())];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (ta[i] == tb[j]) return;  // a shared vertex or edge
    const K::Triangle_3 x(point(ta[0]), point(ta[1]), point(ta[2])), y(point(tb[0]), point(tb[1]), point(tb[2]));
    if (x.is_degenerate() || y.is_degenerate()) return;
    if (CGAL::do_intersect(x, y)) pairs.emplace_back(std::min(a.info(), b.info()), std::max(a.info(), b.info()));
  };
  CGAL::box_self_intersection_d<CGAL::Sequential_tag>(boxes.begin(), boxes.end(), test);
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  return pairs;
}

}  // namespace exo::rig
