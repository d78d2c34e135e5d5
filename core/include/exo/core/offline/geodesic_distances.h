// exo/core/offline/geodesic_distances.h — distances along a mesh surface from source vertices,
// through CGAL (kept inside geodesic_distances.cpp; this header has no CGAL in it).
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "exo/core/mesh.h"
#include "exo/core/parallel.h"

namespace exo::core {

enum class GeodesicMethod {
  /// The heat method (Crane, Weischedel, Wardetzky 2013; CGAL Heat_method_3 on an intrinsic
  /// Delaunay triangulation, CHOLMOD's supernodal Cholesky): two factorisations per mesh (M + tL
  /// and L, t the squared mean edge length; side by side with 2 or more threads), kept in a
  /// process-wide cache across calls, then two sparse solves per source. Approximate.
  kHeat,
  /// Exact polyhedral shortest paths (Xin & Wang 2009; CGAL Surface_mesh_shortest_path). Slow:
  /// O(#V²) per source in the worst case.
  kExact,
};

/// What the heat method's cache holds and did (since the last ClearGeodesicCache). The cache keeps
/// each mesh (the whole mesh, or a source's patch) with its intrinsic Delaunay triangulation and
/// both factorisations, keyed by the mesh itself (its points and triangles, compared in full), so
/// later calls on an equal mesh — other sources, another bind — only solve. Least recently used
/// meshes leave first once the cached meshes hold more than the limit's vertices.
struct GeodesicCacheStats {
  std::size_t hits = 0;            ///< meshes found in the cache
  std::size_t factorisations = 0;  ///< meshes factorised (not found)
  std::size_t entries = 0, vertices = 0;  ///< cached meshes now, their vertices
  std::size_t limit_vertices = 0;
};
/// 2,000,000 vertices: a bit more than one million-vertex mesh's factorisations (about 1 GB each).
inline constexpr std::size_t kDefaultGeodesicCacheVertices = 2'000'000;
GeodesicCacheStats GeodesicCacheStatistics();
/// Empties the cache and zeroes its counts.
void ClearGeodesicCache();
/// At most `vertices` vertices in cached meshes (0: nothing is cached; every call factorises, once
/// for all of its sources on the whole mesh).
void SetGeodesicCacheLimit(std::size_t vertices);

namespace detail {
/// How the heat method factorises (for tests; process-wide, applies to meshes factorised after the
/// call — clear the cache to compare): kSharedAnalysis (the default) assembles its matrices in
/// place, orders and analyses the pattern of M + tL once and reuses it for L + 1e-8·I (the same
/// pattern), runs the two numeric factorisations side by side when given 2 or more threads, with
/// CHOLMOD's OpenMP regions serial and subnormals flushed while it factorises; kEigenCholmod is the
/// earlier path, CGAL's Eigen_sparse_matrix and Eigen's CholmodSupernodalLLT analysing each matrix
/// on its own, on the calling thread. Both give the same distances, bit for bit.
enum class HeatSolverPath { kSharedAnalysis, kEigenCholmod };
void SetHeatSolverPath(HeatSolverPath path);
}  // namespace detail

/// Distances along the surface of `faces` over `positions` (polygons are triangulated as fans) from each source
/// vertex to every vertex, one source at a time.
/// @param[in]  sources  #S vertex indices (in range; checked by the caller)
/// @param[in]  max_distance  only distances below it are needed: the exact method then works on
///                           the patch of triangles that can hold such paths (much faster on big
///                           meshes); larger distances come back as +infinity or as any value
///                           ≥ max_distance. The heat method solves on a patch twice as wide (its Poisson
///                           step is global), or on the whole mesh when that patch would hold
///                           more than half of the triangles.
/// @param[in]  runner  its thread count only (nullptr: one thread): with 2 or more, the heat method
///                     runs its two numeric factorisations side by side (the same factors, and
///                     so the same distances, bit for bit, for any thread count)
/// @return #S by #V distances, row-major (source s, vertex j at s·#V + j); +infinity where j
///         is not on the source's connected component (and for vertices in no face).
/// @throws InputError when the mesh is no surface CGAL accepts (a non-manifold edge, a degenerate
///         triangle), naming the face.
std::vector<double> GeodesicDistances(std::span<const Vec3f> positions, FaceSpans faces,
                                      std::span<const std::int32_t> sources, GeodesicMethod method,
                                      double max_distance = std::numeric_limits<double>::infinity(),
                                      TaskRunner* runner = nullptr);
inline std::vector<double> GeodesicDistances(const Mesh& mesh, std::span<const std::int32_t> sources,
                                             GeodesicMethod method,
                                             double max_distance = std::numeric_limits<double>::infinity(),
                                             TaskRunner* runner = nullptr) {
  return GeodesicDistances(AsSpan(mesh.positions), mesh.faces(), sources, method, max_distance, runner);
}

}  // namespace exo::core
