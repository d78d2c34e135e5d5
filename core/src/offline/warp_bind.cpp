#include "exo/core/offline/warp_bind.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "exo/core/offline/geodesic_distances.h"

namespace exo::core {

bool WarpBindOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (!std::isfinite(radius)) return fail("radius must be finite");
  if (radius < 0) return fail("radius must not be negative");
  if (!std::isfinite(k)) return fail("k must be finite");
  if (metric == WarpMetric::kHops) {
    if (radius != std::floor(radius)) return fail("radius must be an integer number of hops for the hops metric");
    if (radius > 1e9) return fail("radius is too large");
  } else if (!(radius > 0)) {
    return fail("radius must be positive for the euclidean and geodesic metrics");
  }
  if (exact && metric != WarpMetric::kGeodesic) return fail("\"exact\" applies only to the geodesic metric");
  return true;
}

std::vector<std::int32_t> HopDistances(FaceSpans faces, std::int32_t vertex_count, std::int32_t source,
                                       std::int32_t max_hops) {
  const std::int32_t nv = vertex_count;
  // Vertex adjacency from the polygon edges (CSR).
  std::vector<std::int32_t> degree(static_cast<std::size_t>(nv) + 1, 0);
  for (std::int32_t f = 0; f < faces.count(); ++f) {
    const auto face = faces.face(f);
    for (std::size_t c = 0; c < face.size(); ++c) {
      ++degree[face[c] + 1];
      ++degree[face[(c + 1) % face.size()] + 1];
    }
  }
  for (std::int32_t v = 0; v < nv; ++v) degree[v + 1] += degree[v];
  std::vector<std::int32_t> fill(degree.begin(), degree.end() - 1), adjacent(static_cast<std::size_t>(degree.back()));
  for (std::int32_t f = 0; f < faces.count(); ++f) {
    const auto face = faces.face(f);
    for (std::size_t c = 0; c < face.size(); ++c) {
      const std::int32_t a = face[c], b = face[(c + 1) % face.size()];
      adjacent[fill[a]++] = b;
      adjacent[fill[b]++] = a;
    }
  }
  std::vector<std::int32_t> hops(static_cast<std::size_t>(nv), -1);
  std::vector<std::int32_t> queue{source};
  hops[source] = 0;
  for (std::size_t head = 0; head < queue.size(); ++head) {
    const std::int32_t v = queue[head];
    if (hops[v] >= max_hops) continue;
    for (std::int32_t e = degree[v]; e < degree[v + 1]; ++e)
      if (hops[adjacent[e]] < 0) {
        hops[adjacent[e]] = hops[v] + 1;
        queue.push_back(adjacent[e]);
      }
  }
  return hops;
}

WarpTable BindWarp(std::span<const Vec3f> rest, FaceSpans faces, std::span<const std::int32_t> seed_vertices,
                   const WarpBindOptions& o, TaskRunner* runner) {
  const auto nv = static_cast<std::int32_t>(rest.size());
  const std::size_t S = seed_vertices.size();
  // weight[s·#V + j] = f(u_js); built seed by seed, then gathered per vertex.
  std::vector<float> weight(S * static_cast<std::size_t>(nv), 0.0f);
  std::vector<double> geodesic;
  if (o.metric == WarpMetric::kGeodesic)
    geodesic = GeodesicDistances(rest, faces, seed_vertices, o.exact ? GeodesicMethod::kExact : GeodesicMethod::kHeat, o.radius, runner);
  for (std::size_t s = 0; s < S; ++s) {
    float* row = weight.data() + s * static_cast<std::size_t>(nv);
    const std::int32_t seed = seed_vertices[s];
    switch (o.metric) {
      case WarpMetric::kHops: {
        const auto n = static_cast<std::int32_t>(o.radius);
        const auto hops = HopDistances(faces, nv, seed, n);
        for (std::int32_t j = 0; j < nv; ++j)
          if (hops[j] >= 0) row[j] = static_cast<float>(WarpFalloff(static_cast<double>(hops[j]) / (n + 1.0), o.k));
        break;
      }
      case WarpMetric::kEuclidean: {
        const Eigen::Vector3d ps = rest[static_cast<std::size_t>(seed)].cast<double>();
        for (std::int32_t j = 0; j < nv; ++j) {
          const double d = (rest[static_cast<std::size_t>(j)].cast<double>() - ps).norm();
          row[j] = static_cast<float>(WarpFalloff(d / o.radius, o.k));
        }
        break;
      }
      case WarpMetric::kGeodesic: {
        const double* d = geodesic.data() + s * static_cast<std::size_t>(nv);
        for (std::int32_t j = 0; j < nv; ++j) row[j] = static_cast<float>(WarpFalloff(d[j] / o.radius, o.k));
        break;
      }
    }
  }
  WarpTable t;
  t.seed_count = static_cast<std::int32_t>(S);
  t.offsets.assign(static_cast<std::size_t>(nv) + 1, 0);
  for (std::int32_t j = 0; j < nv; ++j) {
    for (std::size_t s = 0; s < S; ++s) {
      const float w = weight[s * static_cast<std::size_t>(nv) + j];
      if (w > 0.0f) {
        t.seeds.push_back(static_cast<std::int32_t>(s));
        t.weights.push_back(w);
      }
    }
    t.offsets[j + 1] = static_cast<std::int32_t>(t.seeds.size());
  }
  return t;
}

}  // namespace exo::core
