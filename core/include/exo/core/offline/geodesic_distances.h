// exo/core/offline/geodesic_distances.h — distances along a mesh surface from source vertices,
// through CGAL (kept inside geodesic_distances.cpp; this header has no CGAL in it).
#pragma once

#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "exo/core/mesh.h"

namespace exo::core {

enum class GeodesicMethod {
  /// The heat method (Crane, Weischedel, Wardetzky 2013; CGAL Heat_method_3 on an intrinsic
  /// Delaunay triangulation): one factorisation, then two sparse solves per source. Approximate.
  kHeat,
  /// Exact polyhedral shortest paths (Xin & Wang 2009; CGAL Surface_mesh_shortest_path). Slow:
  /// O(#V²) per source in the worst case.
  kExact,
};

/// Distances along the surface of `faces` over `positions` (polygons are triangulated as fans) from each source
/// vertex to every vertex, one source at a time.
/// @param[in]  sources  #S vertex indices (in range; checked by the caller)
/// @param[in]  max_distance  only distances below it are needed: the exact method then works on
///                           the patch of triangles that can hold such paths (much faster on big
///                           meshes); larger distances come back as +infinity or as any value
///                           ≥ max_distance. The heat method always solves on the whole mesh.
/// @return #S by #V distances, row-major (source s, vertex j at s·#V + j); +infinity where j
///         is not on the source's connected component (and for vertices in no face).
/// @throws InputError when the mesh is no surface CGAL accepts (a non-manifold edge, a degenerate
///         triangle), naming the face.
std::vector<double> GeodesicDistances(std::span<const Vec3f> positions, FaceSpans faces,
                                      std::span<const std::int32_t> sources, GeodesicMethod method,
                                      double max_distance = std::numeric_limits<double>::infinity());
inline std::vector<double> GeodesicDistances(const Mesh& mesh, std::span<const std::int32_t> sources,
                                             GeodesicMethod method,
                                             double max_distance = std::numeric_limits<double>::infinity()) {
  return GeodesicDistances(AsSpan(mesh.positions), mesh.faces(), sources, method, max_distance);
}

}  // namespace exo::core
