#include "exo/core/warp.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <cstring>
#include <limits>
#include <numbers>
#include <random>

#include "exo/core/job.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/geodesic_distances.h"
#include "exo/core/offline/obj.h"
#include "exo/core/offline/warp_bind.h"
#include "test_util.h"

namespace exo::core {
namespace {

/// A flat grid of (n+1) by (n+1) vertices in z = 0, vertex (i, j) at index i + (n+1)·j, quads.
/// Its graph distance between (i, j) and (k, l) is |i − k| + |j − l|.
Mesh QuadGrid(int n) {
  Mesh m;
  m.positions.resize((n + 1) * (n + 1), 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.positions.row(i + (n + 1) * j) << static_cast<float>(i), static_cast<float>(j), 0.0f;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const std::int32_t a = i + (n + 1) * j;
      const std::int32_t q[4] = {a, a + 1, a + n + 2, a + n + 1};
      m.AddFace(q);
    }
  return m;
}

/// An icosphere of radius 1: the icosahedron with each triangle split into 4, `levels` times,
/// new points pushed onto the sphere. Near-uniform triangles.
Mesh Icosphere(int levels) {
  const double g = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> p = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                                    {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
  std::vector<std::array<int, 3>> f = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                                       {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2}, {3, 2, 6}, {3, 6, 8},
                                       {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10}, {8, 6, 7}, {9, 8, 1}};
  for (auto& q : p) q.normalize();
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      p.push_back((p[a] + p[b]).normalized());
      return mid[key] = static_cast<int>(p.size()) - 1;
    };
    std::vector<std::array<int, 3>> next;
    for (const auto& t : f) {
      const int ab = midpoint(t[0], t[1]), bc = midpoint(t[1], t[2]), ca = midpoint(t[2], t[0]);
      next.push_back({t[0], ab, ca});
      next.push_back({t[1], bc, ab});
      next.push_back({t[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    f.swap(next);
  }
  Mesh m;
  m.positions.resize(static_cast<Eigen::Index>(p.size()), 3);
  for (std::size_t i = 0; i < p.size(); ++i) m.positions.row(static_cast<Eigen::Index>(i)) = p[i].cast<float>().transpose();
  for (const auto& t : f) m.AddFace(std::span<const std::int32_t>(std::array<std::int32_t, 3>{t[0], t[1], t[2]}));
  return m;
}

TEST(Warp, FalloffAtHandCheckedPoints) {
  EXPECT_DOUBLE_EQ(WarpFalloff(0.0, 0), 1.0);
  EXPECT_DOUBLE_EQ(WarpFalloff(0.5, 0), 0.5);     // 1 − u
  EXPECT_DOUBLE_EQ(WarpFalloff(0.5, 1), 0.75);    // 1 − u²
  EXPECT_DOUBLE_EQ(WarpFalloff(0.5, 2), 0.875);   // 1 − u³
  EXPECT_DOUBLE_EQ(WarpFalloff(0.5, -1), 0.25);   // (1 − u)²
  EXPECT_DOUBLE_EQ(WarpFalloff(0.5, -2), 0.125);  // (1 − u)³
  EXPECT_DOUBLE_EQ(WarpFalloff(1.0, 0), 0.0);
  EXPECT_DOUBLE_EQ(WarpFalloff(1.5, -1), 0.0);
  EXPECT_DOUBLE_EQ(WarpFalloff(std::numeric_limits<double>::infinity(), 1), 0.0);
}

TEST(Warp, OptionsRejectBadInput) {
  WarpBindOptions o;
  std::string why;
  o.radius = -1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("negative"), std::string::npos);
  o.radius = 1.5;
  EXPECT_FALSE(o.IsValid(&why));  // hops need an integer
  o.radius = 0;
  EXPECT_TRUE(o.IsValid(&why));  // only the seed moves
  o.metric = WarpMetric::kEuclidean;
  EXPECT_FALSE(o.IsValid(&why));
  o.radius = std::nan("");
  EXPECT_FALSE(o.IsValid(&why));
  o.radius = 1;
  o.exact = true;
  EXPECT_FALSE(o.IsValid(&why));
  o.metric = WarpMetric::kGeodesic;
  EXPECT_TRUE(o.IsValid(&why));
  o.k = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(o.IsValid(&why));
}

TEST(Warp, HopsFollowTheGraphDistance) {
  const Mesh m = QuadGrid(6);
  const auto hops = HopDistances(m, 0, 100);
  for (int j = 0; j <= 6; ++j)
    for (int i = 0; i <= 6; ++i) EXPECT_EQ(hops[i + 7 * j], i + j);
  const auto capped = HopDistances(m, 24, 2);  // (3, 3)
  for (int j = 0; j <= 6; ++j)
    for (int i = 0; i <= 6; ++i) {
      const int d = std::abs(i - 3) + std::abs(j - 3);
      EXPECT_EQ(capped[i + 7 * j], d <= 2 ? d : -1);
    }
}

TEST(Warp, HopsWarpMovesByTheAttenuatedDisplacement) {
  const Mesh m = QuadGrid(6);
  const std::int32_t seeds[] = {24};  // (3, 3)
  WarpBindOptions o;
  o.metric = WarpMetric::kHops;
  o.radius = 3;  // u = i/4
  o.k = 1;       // f = 1 − u²
  const WarpTable t = BindWarp(m, seeds, o);
  ASSERT_TRUE(t.IsValid(nullptr));
  const Vec3f d[] = {{0, 0, 2}};
  std::vector<Vec3f> out(static_cast<std::size_t>(m.vertex_count()));
  ASSERT_TRUE((WarpJob{&t, d, AsSpan(m.positions), out}.Run()));
  for (int j = 0; j <= 6; ++j)
    for (int i = 0; i <= 6; ++i) {
      const int h = std::abs(i - 3) + std::abs(j - 3);
      const float u = h / 4.0f;
      const float z = h <= 3 ? 2.0f * (1.0f - u * u) : 0.0f;
      EXPECT_NEAR(out[i + 7 * j].z(), z, 1e-6f) << i << "," << j;
      EXPECT_EQ(out[i + 7 * j].x(), static_cast<float>(i));
    }
  EXPECT_EQ(t.affected_count(), 25u);  // 1 + 4 + 8 + 12 vertices within 3 hops
}

TEST(Warp, SeedsAddUpAndZeroDisplacementIsTheIdentity) {
  const Mesh m = QuadGrid(6);
  const std::int32_t seeds[] = {0, 2};
  WarpBindOptions o;
  o.metric = WarpMetric::kEuclidean;
  o.radius = 2;
  o.k = 0;
  const WarpTable t = BindWarp(m, seeds, o);
  // Vertex 1 = (1, 0) is at distance 1 from both: f = 0.5 each.
  const Vec3f d[] = {{0, 0, 1}, {0, 0, 3}};
  std::vector<Vec3f> out(static_cast<std::size_t>(m.vertex_count()));
  ASSERT_TRUE((WarpJob{&t, d, AsSpan(m.positions), out}.Run()));
  EXPECT_NEAR(out[1].z(), 0.5f * 1 + 0.5f * 3, 1e-6f);
  EXPECT_NEAR(out[7].z(), 0.5f, 1e-6f);  // (0, 1): 1 from seed 0, √5 from seed 2 (outside)
  EXPECT_NEAR(out[8].z(), (1.0f - std::sqrt(2.0f) / 2.0f) * 4.0f, 1e-6f);  // (1, 1): √2 from both
  const Vec3f zero[] = {{0, 0, 0}, {0, 0, 0}};
  ASSERT_TRUE((WarpJob{&t, zero, AsSpan(m.positions), out}.Run()));
  for (int v = 0; v < m.vertex_count(); ++v) EXPECT_EQ(out[v], Vec3f(m.positions.row(v)));
  // Wrong sizes are rejected.
  EXPECT_FALSE((WarpJob{&t, std::span<const Vec3f>(d, 1), AsSpan(m.positions), out}.Validate()));
}

/// Mean and worst relative error of surface distances from `source` against great circles on the
/// unit sphere, over vertices between 0.3 and π − 0.3 from it (next to the source the relative
/// error means little; at the antipode every direction is a shortest path).
std::pair<double, double> GreatCircleError(const Mesh& sphere, std::span<const double> d, std::int32_t source) {
  const Eigen::Vector3d c = sphere.positions.row(source).cast<double>().normalized();
  double worst = 0, sum = 0;
  int n = 0;
  for (std::int32_t v = 0; v < sphere.vertex_count(); ++v) {
    const double great = std::acos(std::clamp(c.dot(sphere.positions.row(v).cast<double>().normalized()), -1.0, 1.0));
    if (great < 0.3 || great > std::numbers::pi - 0.3) continue;
    const double rel = std::abs(d[static_cast<std::size_t>(v)] - great) / great;
    worst = std::max(worst, rel);
    sum += rel;
    ++n;
  }
  return {sum / n, worst};
}

TEST(Warp, GeodesicDistancesOnSpheresMatchGreatCircles) {
  const Mesh uv_sphere = ReadObj(test::AssetsDir() / "sphere.obj");  // radius 1, 64 × 32 quads
  const std::int32_t north = uv_sphere.vertex_count() - 2;
  ASSERT_NEAR(uv_sphere.positions(north, 2), 1.0f, 1e-6f);
  const Mesh ico = Icosphere(4);  // 2562 vertices
  struct Case {
    const Mesh* mesh;
    std::int32_t source;
    const char* name;
  };
  const Case cases[] = {{&uv_sphere, north, "uv pole"}, {&uv_sphere, 64 * 15, "uv equator"},
                        {&ico, 0, "ico vertex 0"}, {&ico, 1000, "ico vertex 1000"}};
  for (const auto& c : cases) {
    const std::int32_t sources[] = {c.source};
    const auto heat = GeodesicDistances(*c.mesh, sources, GeodesicMethod::kHeat);
    const auto exact = GeodesicDistances(*c.mesh, sources, GeodesicMethod::kExact);
    EXPECT_EQ(heat[c.source], 0.0);
    EXPECT_EQ(exact[c.source], 0.0);
    const auto [heat_mean, heat_worst] = GreatCircleError(*c.mesh, heat, c.source);
    const auto [exact_mean, exact_worst] = GreatCircleError(*c.mesh, exact, c.source);
    std::printf("%s: heat mean %.4f worst %.4f; exact mean %.4f worst %.4f\n", c.name, heat_mean, heat_worst,
                exact_mean, exact_worst);
    // Polyhedral shortest paths run along chords, a little shorter than great circles.
    EXPECT_LT(exact_worst, 0.01) << c.name;
    // The heat method is an approximation: a few percent.
    EXPECT_LT(heat_mean, 0.03) << c.name;
    EXPECT_LT(heat_worst, 0.10) << c.name;
  }
}

TEST(Warp, ExactGeodesicsOnAPatchEqualThoseOnTheWholeMesh) {
  const Mesh sphere = ReadObj(test::AssetsDir() / "sphere.obj");
  const std::int32_t sources[] = {64 * 15 + 7, 100};
  const double r = 0.6;
  const auto whole = GeodesicDistances(sphere, sources, GeodesicMethod::kExact);
  const auto patch = GeodesicDistances(sphere, sources, GeodesicMethod::kExact, r);
  int inside = 0;
  for (std::size_t k = 0; k < whole.size(); ++k) {
    if (whole[k] < r) {
      ++inside;
      EXPECT_NEAR(patch[k], whole[k], 1e-9) << k;
    } else {
      EXPECT_GE(patch[k], r - 1e-9) << k;
    }
  }
  EXPECT_GT(inside, 100);
}

TEST(Warp, HeatGeodesicsOnAPatchStayCloseToGreatCircles) {
  // max_distance 0.5 on the unit icosphere: the heat method runs on the cap within 2·0.5 + one edge
  // (about a quarter of the sphere). Distances below 0.5 stay within a few percent of great circles
  // and of the whole-mesh heat method.
  const Mesh ico = Icosphere(4);
  const std::int32_t sources[] = {0, 1000};
  const double r = 0.5;
  const auto whole = GeodesicDistances(ico, sources, GeodesicMethod::kHeat);
  const auto patch = GeodesicDistances(ico, sources, GeodesicMethod::kHeat, r);
  const std::size_t V = static_cast<std::size_t>(ico.vertex_count());
  int inside = 0, unreached = 0;
  for (std::size_t s = 0; s < 2; ++s) {
    const Eigen::Vector3d c = ico.positions.row(sources[s]).cast<double>().normalized();
    for (std::size_t v = 0; v < V; ++v) {
      const double great = std::acos(std::clamp(c.dot(ico.positions.row(static_cast<Eigen::Index>(v)).cast<double>().normalized()), -1.0, 1.0));
      unreached += std::isinf(patch[s * V + v]);
      if (great >= r) continue;
      ++inside;
      EXPECT_NEAR(patch[s * V + v], great, 0.05 * r) << v;
      EXPECT_NEAR(patch[s * V + v], whole[s * V + v], 0.03 * r) << v;
    }
  }
  EXPECT_GT(inside, 100);
  EXPECT_GT(unreached, static_cast<int>(V));  // the patch really was smaller than the sphere
}

TEST(Warp, CachedHeatFactorisationsGiveTheDistancesOfFreshOnes) {
  // The heat method's cache: a later call on an equal mesh (other sources, another order) solves
  // with the cached factorisations and gets the distances a fresh factorisation gives; a mesh of
  // the same topology with other points (the icosphere scaled by 2) is another mesh, factorised
  // anew, its distances twice the first's; patches are cached too.
  const Mesh ico = Icosphere(4);
  Mesh big = ico;
  big.positions *= 2.0f;
  const std::size_t V = static_cast<std::size_t>(ico.vertex_count());
  const std::int32_t ab[] = {0, 1000}, ba[] = {1000, 0};
  SetGeodesicCacheLimit(0);  // uncached: every call factorises
  ClearGeodesicCache();
  const auto fresh = GeodesicDistances(ico, ab, GeodesicMethod::kHeat);
  const auto fresh_patch = GeodesicDistances(ico, ab, GeodesicMethod::kHeat, 0.5);
  EXPECT_EQ(GeodesicCacheStatistics().entries, 0u);
  EXPECT_EQ(GeodesicCacheStatistics().factorisations, 3u);  // the whole mesh once, a patch per source

  SetGeodesicCacheLimit(kDefaultGeodesicCacheVertices);
  const auto first = GeodesicDistances(ico, ab, GeodesicMethod::kHeat);
  const auto again = GeodesicDistances(ico, ba, GeodesicMethod::kHeat);
  const auto scaled = GeodesicDistances(big, ab, GeodesicMethod::kHeat);
  const auto patch1 = GeodesicDistances(ico, ab, GeodesicMethod::kHeat, 0.5);
  const auto patch2 = GeodesicDistances(ico, ba, GeodesicMethod::kHeat, 0.5);
  const GeodesicCacheStats st = GeodesicCacheStatistics();
  EXPECT_EQ(st.factorisations, 7u);  // uncached 3, then the icosphere, the big one, two patches
  EXPECT_EQ(st.hits, 3u);            // `again` and the second call's two patches
  EXPECT_EQ(st.entries, 4u);
  for (std::size_t s = 0; s < 2; ++s)
    for (std::size_t v = 0; v < V; ++v) {
      const std::size_t k = s * V + v, r = (1 - s) * V + v;  // `again` and patch2 have the sources swapped
      ASSERT_TRUE(std::isfinite(fresh[k])) << k;
      EXPECT_NEAR(first[k], fresh[k], 1e-12) << k;
      EXPECT_NEAR(again[r], fresh[k], 1e-12) << k;
      EXPECT_NEAR(scaled[k], 2.0 * fresh[k], 1e-6) << k;
      if (std::isinf(fresh_patch[k])) {
        EXPECT_TRUE(std::isinf(patch1[k]) && std::isinf(patch2[r])) << k;
      } else {
        EXPECT_NEAR(patch1[k], fresh_patch[k], 1e-12) << k;
        EXPECT_NEAR(patch2[r], fresh_patch[k], 1e-12) << k;
      }
    }
  // The same mesh with its zeros negated (−0 where +0 was: what a file may hold, and a warp by 0
  // gives back as +0) is the same mesh.
  Mesh negated_zeros = ico;
  int zeros = 0;
  for (Eigen::Index v = 0; v < negated_zeros.positions.rows(); ++v)
    for (Eigen::Index c = 0; c < 3; ++c)
      if (negated_zeros.positions(v, c) == 0.0f) {
        negated_zeros.positions(v, c) = -0.0f;
        ++zeros;
      }
  ASSERT_GT(zeros, 0);
  const auto same = GeodesicDistances(negated_zeros, ab, GeodesicMethod::kHeat);
  EXPECT_EQ(GeodesicCacheStatistics().hits, 4u);
  EXPECT_EQ(same, first);
  ClearGeodesicCache();
  EXPECT_EQ(GeodesicCacheStatistics().entries, 0u);
}

TEST(Warp, HeatPathGivesTheDistancesOfTheEigenPathForAnyThreadCount) {
  // The heat method assembles its matrices in place (no triplet list), orders and analyses
  // M + tL's pattern once and reuses the analysis for L + 1e-8·I, and with 2 or more threads runs
  // the two numeric factorisations side by side (subnormals flushed while they run): its distances
  // are those of the earlier path — CGAL's Eigen_sparse_matrix and Eigen's CholmodSupernodalLLT
  // analysing each matrix on its own, on one thread — bit for bit, with no runner, 2 and 3
  // threads. On a closed mesh, on flat grids with a border (fan-triangulated quads; the larger one
  // has factors of several MB, which CHOLMOD gets from the huge-page allocator), on the bundled
  // arm (an open tube, 4,658 vertices), and on a seed's patch.
  struct Case {
    const char* name;
    Mesh mesh;
    std::vector<std::int32_t> sources;
    double max_distance;
  };
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<Case> cases = {{"icosphere", Icosphere(4), {0, 1000}, inf},
                                   {"grid", QuadGrid(40), {0, 860}, inf},
                                   {"grid 200", QuadGrid(200), {20100}, inf},
                                   {"arm", ReadObj(test::AssetsDir() / "arm.obj"), {0, 2300}, inf},
                                   {"icosphere patch", Icosphere(4), {7}, 0.5}};
  ThreadPool two(2), three(3);
  for (const Case& c : cases) {
    ClearGeodesicCache();
    detail::SetHeatSolverPath(detail::HeatSolverPath::kEigenCholmod);
    const auto eigen = GeodesicDistances(c.mesh, c.sources, GeodesicMethod::kHeat, c.max_distance);
    detail::SetHeatSolverPath(detail::HeatSolverPath::kSharedAnalysis);
    for (TaskRunner* runner : {static_cast<TaskRunner*>(nullptr), static_cast<TaskRunner*>(&two),
                               static_cast<TaskRunner*>(&three)}) {
      const int threads = runner ? runner->thread_count() : 1;
      ClearGeodesicCache();
      const auto shared = GeodesicDistances(c.mesh, c.sources, GeodesicMethod::kHeat, c.max_distance, runner);
      EXPECT_EQ(GeodesicCacheStatistics().factorisations, c.sources.size() == 1 || std::isinf(c.max_distance) ? 1u : c.sources.size());
      ASSERT_EQ(shared.size(), eigen.size()) << c.name;
      std::size_t finite = 0;
      for (std::size_t k = 0; k < shared.size(); ++k) {
        ASSERT_EQ(std::memcmp(&shared[k], &eigen[k], sizeof(double)), 0)
            << c.name << ", " << threads << " threads, " << k << ": " << shared[k] << " / " << eigen[k];
        finite += std::isfinite(shared[k]);
      }
      EXPECT_GT(finite, shared.size() / 4) << c.name;
    }
  }
  ClearGeodesicCache();
}

TEST(Warp, GeodesicBindIsTheSameForAnyThreadCount) {
  // The warp's bind passes its runner's thread count to the heat method: the same table.
  const Mesh m = QuadGrid(60);
  const std::int32_t seeds[] = {0, 1830};
  WarpBindOptions o;
  o.metric = WarpMetric::kGeodesic;
  o.radius = 25.0;
  ClearGeodesicCache();
  const WarpTable one = BindWarp(m, seeds, o);
  ThreadPool two(2);
  ClearGeodesicCache();
  const WarpTable both = BindWarp(m, seeds, o, &two);
  EXPECT_GT(one.affected_count(), 0u);
  EXPECT_EQ(one.offsets, both.offsets);
  EXPECT_EQ(one.seeds, both.seeds);
  ASSERT_EQ(one.weights.size(), both.weights.size());
  EXPECT_EQ(std::memcmp(one.weights.data(), both.weights.data(), one.weights.size() * sizeof(float)), 0);
  ClearGeodesicCache();
}

TEST(Warp, GeodesicRejectsNonManifoldMeshes) {
  Mesh m;
  m.positions.resize(5, 3);
  m.positions << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1;
  // Three triangles on the edge (0, 1).
  for (std::int32_t c : {2, 3, 4}) {
    const std::int32_t f[3] = {0, 1, c};
    m.AddFace(f);
  }
  const std::int32_t sources[] = {0};
  EXPECT_THROW(GeodesicDistances(m, sources, GeodesicMethod::kHeat), InputError);
}

TEST(Warp, AnySplitGivesTheSameBits) {
  const Mesh m = QuadGrid(100);
  const std::int32_t seeds[] = {0, 5050, 10200};
  WarpBindOptions o;
  o.metric = WarpMetric::kEuclidean;
  o.radius = 40;
  o.k = -1.5;
  const WarpTable t = BindWarp(m, seeds, o);
  const Vec3f d[] = {{0.1f, 0.2f, 0.3f}, {-1, 0.5f, 2}, {0, 0, -3}};
  const std::size_t n = static_cast<std::size_t>(m.vertex_count());
  // Outputs start as NaN: a vertex a run does not write shows.
  const Vec3f nan = Vec3f::Constant(std::numeric_limits<float>::quiet_NaN());
  std::vector<Vec3f> a(n, nan), b(n, nan);
  ASSERT_TRUE((WarpJob{&t, d, AsSpan(m.positions), a}.Run()));
  for (std::size_t i = 0; i < n; ++i) ASSERT_FALSE(std::isnan(a[i].x())) << i;
  ThreadPool pool(4);
  ASSERT_TRUE(RunParallel(WarpJob{&t, d, AsSpan(m.positions), b}, pool, 333));
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), n * sizeof(Vec3f)));
}

}  // namespace
}  // namespace exo::core
