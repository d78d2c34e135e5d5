// Geodesic distances through CGAL. This is the one translation unit that includes CGAL's
// Surface_mesh, Heat_method_3 and Surface_mesh_shortest_path (slow to compile: keep it alone).
#ifndef CGAL_EIGEN3_ENABLED
#define CGAL_EIGEN3_ENABLED 1
#endif
#include "exo/core/offline/geodesic_distances.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Heat_method_3/Surface_mesh_geodesic_distances_3.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_shortest_path.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <string>

#include "exo/core/offline/error.h"

namespace exo::core {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using VertexIndex = SurfaceMesh::Vertex_index;

std::int32_t Find(std::vector<std::int32_t>& parent, std::int32_t a) {
  while (parent[a] != a) a = parent[a] = parent[parent[a]];
  return a;
}

}  // namespace

std::vector<double> GeodesicDistances(std::span<const Vec3f> positions, FaceSpans faces,
                                      std::span<const std::int32_t> sources, GeodesicMethod method,
                                      double max_distance) {
  const auto nv = static_cast<std::int32_t>(positions.size());
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::vector<double> out(sources.size() * static_cast<std::size_t>(nv), kInf);

  // Only vertices used by faces enter the CGAL mesh (isolated ones would make the Laplacian
  // singular); `local` maps mesh vertices to CGAL's, -1 for unused ones.
  std::vector<std::int32_t> local(static_cast<std::size_t>(nv), -1);
  for (std::int32_t v : faces.vertices) local[v] = 0;
  SurfaceMesh sm;
  std::vector<std::int32_t> global;
  for (std::int32_t v = 0; v < nv; ++v)
    if (local[v] == 0) {
      local[v] = static_cast<std::int32_t>(global.size());
      global.push_back(v);
      {
        const Vec3f& p = positions[static_cast<std::size_t>(v)];
        sm.add_vertex(Kernel::Point_3(p.x(), p.y(), p.z()));
      }
    }
  // Connected components (union-find over faces): the heat method has no meaning across them.
  std::vector<std::int32_t> parent(global.size());
  std::iota(parent.begin(), parent.end(), 0);
  std::vector<std::array<std::int32_t, 3>> triangles;  // CGAL-local vertex indices
  double longest_edge = 0;
  for (std::int32_t f = 0; f < faces.count(); ++f) {
    const auto face = faces.face(f);
    for (std::size_t c = 1; c + 1 < face.size(); ++c) {
      const std::int32_t a = local[face[0]], b = local[face[c]], d = local[face[c + 1]];
      const Kernel::Point_3 &pa = sm.point(VertexIndex(a)), &pb = sm.point(VertexIndex(b)),
                            &pd = sm.point(VertexIndex(d));
      if (a == b || b == d || a == d || CGAL::collinear(pa, pb, pd))
        throw InputError("face " + std::to_string(f) + " (OBJ face " + std::to_string(f + 1) +
                         ") has a degenerate triangle; the geodesic metric needs non-degenerate faces");
      if (sm.add_face(VertexIndex(a), VertexIndex(b), VertexIndex(d)) == SurfaceMesh::null_face())
        throw InputError("face " + std::to_string(f) + " (OBJ face " + std::to_string(f + 1) +
                         ") makes the mesh non-manifold or inconsistently oriented; the geodesic metric "
                         "needs an oriented manifold surface");
      triangles.push_back({a, b, d});
      longest_edge = std::max({longest_edge, std::sqrt(CGAL::squared_distance(pa, pb)),
                               std::sqrt(CGAL::squared_distance(pb, pd)), std::sqrt(CGAL::squared_distance(pd, pa))});
      parent[Find(parent, a)] = Find(parent, b);
      parent[Find(parent, b)] = Find(parent, d);
    }
  }

  // One source at a time. For a finite max_distance the work can shrink to a patch about the
  // source: a path shorter than max_distance stays inside the ball of that radius, so the triangles
  // with a corner within max_distance + the longest edge hold every such path, and exact distances
  // below max_distance are the same on that patch. The heat method gets a patch twice as wide (its
  // Poisson step is global; the margin keeps the patch's boundary away from the distances asked
  // for) and the whole mesh when that patch would hold more than half the triangles.
  // Patches fall back to the whole mesh when they are no valid Surface_mesh (two fans touching at
  // one vertex).
  struct Patch {
    SurfaceMesh mesh;
    std::vector<std::int32_t> of;      // CGAL-local vertex → patch vertex, or −1
    std::vector<std::int32_t> origin;  // patch vertex → CGAL-local vertex
  };
  auto make_patch = [&](std::int32_t source_local, double reach, std::size_t max_triangles, Patch& patch) {
    patch.of.assign(global.size(), -1);
    const Kernel::Point_3 ps = sm.point(VertexIndex(static_cast<std::uint32_t>(source_local)));
    const double reach2 = reach * reach;
    std::vector<char> near(global.size());
    for (std::size_t v = 0; v < global.size(); ++v)
      near[v] = CGAL::squared_distance(ps, sm.point(VertexIndex(static_cast<std::uint32_t>(v)))) <= reach2;
    std::size_t count = 0;
    for (const auto& t : triangles) count += near[t[0]] || near[t[1]] || near[t[2]];
    if (count > max_triangles) return false;
    auto vertex = [&](std::int32_t v) {
      if (patch.of[v] < 0) {
        patch.of[v] = static_cast<std::int32_t>(patch.origin.size());
        patch.origin.push_back(v);
        patch.mesh.add_vertex(sm.point(VertexIndex(static_cast<std::uint32_t>(v))));
      }
      return VertexIndex(static_cast<std::uint32_t>(patch.of[v]));
    };
    for (const auto& t : triangles) {
      if (!(near[t[0]] || near[t[1]] || near[t[2]])) continue;
      const VertexIndex a = vertex(t[0]), b = vertex(t[1]), c = vertex(t[2]);
      if (patch.mesh.add_face(a, b, c) == SurfaceMesh::null_face()) return false;
    }
    return true;
  };

  using Heat = CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SurfaceMesh, CGAL::Heat_method_3::Intrinsic_Delaunay>;
  using Paths = CGAL::Surface_mesh_shortest_path<CGAL::Surface_mesh_shortest_path_traits<Kernel, SurfaceMesh>>;
  std::unique_ptr<Heat> whole_heat;  // built once, on first use: the factorisation is the cost
  for (std::size_t s = 0; s < sources.size(); ++s) {
    double* row = out.data() + s * static_cast<std::size_t>(nv);
    const std::int32_t l = local[sources[s]];
    row[sources[s]] = 0.0;
    if (l < 0) continue;  // a vertex in no face: only itself
    Patch patch;
    bool on_patch = false;
    if (std::isfinite(max_distance)) {
      on_patch = method == GeodesicMethod::kExact
                     ? make_patch(l, max_distance + longest_edge, triangles.size(), patch)
                     : make_patch(l, 2.0 * max_distance + longest_edge, triangles.size() / 2, patch);
    }
    SurfaceMesh& target = on_patch ? patch.mesh : sm;
    const VertexIndex source(static_cast<std::uint32_t>(on_patch ? patch.of[l] : l));
    // (Returns the existing map when there is one.)
    auto distance_map = target.add_property_map<VertexIndex, double>("v:exo_distance", kInf).first;
    if (method == GeodesicMethod::kHeat) {
      if (on_patch) {
        Heat heat(target);
        heat.add_source(source);
        heat.estimate_geodesic_distances(distance_map);
      } else {
        if (!whole_heat) whole_heat = std::make_unique<Heat>(sm);
        whole_heat->clear_sources();
        whole_heat->add_source(source);
        whole_heat->estimate_geodesic_distances(distance_map);
      }
    } else {
      Paths paths(target);
      paths.add_source_point(source);
      paths.build_sequence_tree();
      for (VertexIndex v : target.vertices()) {
        const double d = paths.shortest_distance_to_source_points(v).first;
        distance_map[v] = d >= 0.0 ? d : kInf;  // unreachable vertices come back negative
      }
    }
    // Vertices on the source's component (in the patch, when one was used) get their distance.
    const std::int32_t comp = Find(parent, l);
    if (on_patch) {
      for (std::size_t pv = 0; pv < patch.origin.size(); ++pv)
        if (Find(parent, patch.origin[pv]) == comp)
          row[global[static_cast<std::size_t>(patch.origin[pv])]] = distance_map[VertexIndex(static_cast<std::uint32_t>(pv))];
    } else {
      for (std::size_t v = 0; v < global.size(); ++v)
        if (Find(parent, static_cast<std::int32_t>(v)) == comp)
          row[global[v]] = distance_map[VertexIndex(static_cast<std::uint32_t>(v))];
    }
    row[sources[s]] = 0.0;
  }
  return out;
}

}  // namespace exo::core
