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

std::vector<double> GeodesicDistances(const Mesh& mesh, std::span<const std::int32_t> sources,
                                      GeodesicMethod method, double max_distance) {
  const std::int32_t nv = mesh.vertex_count();
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::vector<double> out(sources.size() * static_cast<std::size_t>(nv), kInf);

  // Only vertices used by faces enter the CGAL mesh (isolated ones would make the Laplacian
  // singular); `local` maps mesh vertices to CGAL's, -1 for unused ones.
  std::vector<std::int32_t> local(static_cast<std::size_t>(nv), -1);
  for (std::int32_t v : mesh.face_vertices) local[v] = 0;
  SurfaceMesh sm;
  std::vector<std::int32_t> global;
  for (std::int32_t v = 0; v < nv; ++v)
    if (local[v] == 0) {
      local[v] = static_cast<std::int32_t>(global.size());
      global.push_back(v);
      sm.add_vertex(Kernel::Point_3(mesh.positions(v, 0), mesh.positions(v, 1), mesh.positions(v, 2)));
    }
  // Connected components (union-find over faces): the heat method has no meaning across them.
  std::vector<std::int32_t> parent(global.size());
  std::iota(parent.begin(), parent.end(), 0);
  std::vector<std::array<std::int32_t, 3>> triangles;  // CGAL-local vertex indices
  double longest_edge = 0;
  for (std::int32_t f = 0; f < mesh.face_count(); ++f) {
    const auto face = mesh.face(f);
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

  auto distance_map = sm.add_property_map<VertexIndex, double>("v:exo_distance", kInf).first;
  auto store = [&](std::size_t s, std::int32_t source_local) {
    double* row = out.data() + s * static_cast<std::size_t>(nv);
    const std::int32_t comp = Find(parent, source_local);
    for (std::size_t l = 0; l < global.size(); ++l)
      if (Find(parent, static_cast<std::int32_t>(l)) == comp)
        row[global[l]] = distance_map[VertexIndex(static_cast<std::uint32_t>(l))];
    row[global[static_cast<std::size_t>(source_local)]] = 0.0;
  };

  if (method == GeodesicMethod::kHeat) {
    CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SurfaceMesh, CGAL::Heat_method_3::Intrinsic_Delaunay> heat(sm);
    for (std::size_t s = 0; s < sources.size(); ++s) {
      const std::int32_t l = local[sources[s]];
      if (l < 0) {
        out[s * static_cast<std::size_t>(nv) + sources[s]] = 0.0;
        continue;
      }
      heat.clear_sources();
      heat.add_source(VertexIndex(static_cast<std::uint32_t>(l)));
      heat.estimate_geodesic_distances(distance_map);
      store(s, l);
    }
  } else {
    using Traits = CGAL::Surface_mesh_shortest_path_traits<Kernel, SurfaceMesh>;
    for (std::size_t s = 0; s < sources.size(); ++s) {
      const std::int32_t l = local[sources[s]];
      if (l < 0) {
        out[s * static_cast<std::size_t>(nv) + sources[s]] = 0.0;
        continue;
      }
      // A path shorter than max_distance stays inside the ball of that radius about the source, so
      // the triangles with a corner within max_distance + the longest edge hold every such path:
      // distances below max_distance are exact on that patch. (Falls back to the whole mesh when
      // the patch is no valid Surface_mesh, e.g. two fans touching at one vertex.)
      SurfaceMesh patch;
      std::vector<std::int32_t> patch_of(global.size(), -1), local_of;
      bool use_patch = std::isfinite(max_distance);
      if (use_patch) {
        const Kernel::Point_3& ps = sm.point(VertexIndex(static_cast<std::uint32_t>(l)));
        const double reach2 = (max_distance + longest_edge) * (max_distance + longest_edge);
        auto patch_vertex = [&](std::int32_t v) {
          if (patch_of[v] < 0) {
            patch_of[v] = static_cast<std::int32_t>(local_of.size());
            local_of.push_back(v);
            patch.add_vertex(sm.point(VertexIndex(static_cast<std::uint32_t>(v))));
          }
          return VertexIndex(static_cast<std::uint32_t>(patch_of[v]));
        };
        for (const auto& t : triangles) {
          bool near = false;
          for (std::int32_t v : t) near = near || CGAL::squared_distance(ps, sm.point(VertexIndex(static_cast<std::uint32_t>(v)))) <= reach2;
          if (!near) continue;
          const VertexIndex a = patch_vertex(t[0]), b = patch_vertex(t[1]), c = patch_vertex(t[2]);
          if (patch.add_face(a, b, c) == SurfaceMesh::null_face()) {
            use_patch = false;
            break;
          }
        }
      }
      const SurfaceMesh& target = use_patch ? patch : sm;
      CGAL::Surface_mesh_shortest_path<Traits> paths(target);
      paths.add_source_point(VertexIndex(static_cast<std::uint32_t>(use_patch ? patch_of[l] : l)));
      paths.build_sequence_tree();
      const std::int32_t comp = Find(parent, l);
      for (std::size_t v = 0; v < global.size(); ++v) {
        double d = kInf;
        if (use_patch) {
          if (patch_of[v] >= 0)
            d = paths.shortest_distance_to_source_points(VertexIndex(static_cast<std::uint32_t>(patch_of[v]))).first;
        } else if (Find(parent, static_cast<std::int32_t>(v)) == comp) {
          d = paths.shortest_distance_to_source_points(VertexIndex(static_cast<std::uint32_t>(v))).first;
        }
        // The sequence tree reports unreachable vertices (another component of the patch) as negative.
        distance_map[VertexIndex(static_cast<std::uint32_t>(v))] = d >= 0.0 ? d : kInf;
      }
      store(s, l);
    }
  }
  return out;
}

}  // namespace exo::core
