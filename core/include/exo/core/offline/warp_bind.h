// exo/core/offline/warp_bind.h — binding vertex warping (exo/core/warp.h): distances from each
// seed vertex under a metric, turned into the per-vertex weight table f(u).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "exo/core/mesh.h"
#include "exo/core/parallel.h"
#include "exo/core/warp.h"

namespace exo::core {

enum class WarpMetric {
  kHops,       ///< u = i/(n+1), i the fewest mesh edges from the seed, n = radius (an integer)
  kEuclidean,  ///< u = |p_j − p_seed| / radius
  kGeodesic,   ///< u = distance along the surface / radius (heat method, or exact paths)
};

struct WarpBindOptions {
  WarpMetric metric = WarpMetric::kHops;
  double radius = 1.0;  ///< hops: n ≥ 0, an integer; euclidean and geodesic: r > 0
  double k = 0.0;       ///< the attenuation's shape (warp.h)
  bool exact = false;   ///< geodesic only: exact shortest paths instead of the heat method

  /// False (with a reason) for a negative or non-finite radius, a fractional hop count, a zero
  /// distance radius, a non-finite k, or `exact` with another metric than geodesic.
  bool IsValid(std::string* error) const;
};

/// Fewest-edge distances from `source` over the edges of the mesh's polygons (breadth-first),
/// up to `max_hops`; vertices farther away (or unreachable) get -1.
/// @return #V hop counts
std::vector<std::int32_t> HopDistances(FaceSpans faces, std::int32_t vertex_count, std::int32_t source,
                                       std::int32_t max_hops);
inline std::vector<std::int32_t> HopDistances(const Mesh& mesh, std::int32_t source, std::int32_t max_hops) {
  return HopDistances(mesh.faces(), mesh.vertex_count(), source, max_hops);
}

/// Binds the seeds `seed_vertices` (#S indices into rest_positions, checked by the caller) at
/// their rest positions on the surface `faces`. @throws InputError when the geodesic metric meets
/// a surface CGAL rejects (the message names the face). `runner`: its thread count goes to the
/// geodesic metric (GeodesicDistances); the table is the same for any.
WarpTable BindWarp(std::span<const Vec3f> rest_positions, FaceSpans faces, std::span<const std::int32_t> seed_vertices,
                   const WarpBindOptions& options, TaskRunner* runner = nullptr);
inline WarpTable BindWarp(const Mesh& rest, std::span<const std::int32_t> seed_vertices, const WarpBindOptions& options,
                          TaskRunner* runner = nullptr) {
  return BindWarp(AsSpan(rest.positions), rest.faces(), seed_vertices, options, runner);
}

}  // namespace exo::core
