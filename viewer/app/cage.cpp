#include "app/cage.h"

#include <algorithm>
#include <set>
#include <utility>

namespace exo::viewer {

CageView MakeCageView(int deformer, core::BoundCage bound) {
  CageView v;
  v.kind = ControlPointSet::Kind::kCage;
  v.deformer = deformer;
  const core::Mesh& cage = bound.rest_cage;
  v.rest_points.assign(core::AsSpan(cage.positions).begin(), core::AsSpan(cage.positions).end());
  v.control_points = std::move(bound.deformed_points);
  v.absolute = false;  // edits are always written as displacements (a "deformed" file is replaced)
  std::set<std::pair<int, int>> seen;
  for (std::int32_t f = 0; f < cage.face_count(); ++f) {
    const auto face = cage.face(f);
    for (std::size_t i = 0; i < face.size(); ++i) {
      const int a = face[i], b = face[(i + 1) % face.size()];
      if (seen.emplace(std::min(a, b), std::max(a, b)).second) v.edges.push_back({a, b});
    }
  }
  v.level = bound.level;
  v.refined_points = std::move(bound.refined_deformed);
  v.refined_triangles = std::move(bound.refined_triangles);
  return v;
}

}  // namespace exo::viewer
