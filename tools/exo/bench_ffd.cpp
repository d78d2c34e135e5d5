// The FFD suite of `exo bench`: apply (FfdJob) on vertices spread through the lattice, for Bezier
// lattices of 2³ (trilinear), 4³ (tricubic) and 6³ control points and cubic B-splines of 8³ and 16³,
// positions only and positions + normals, for each thread count.
#include <cmath>
#include <cstdio>
#include <random>

#include "bench.h"
#include "exo/core/ffd.h"
#include "exo/core/job.h"

namespace exo::cli {

void RunFfdBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  struct Config {
    core::FfdBasis basis;
    int control_points;  // per axis
  };
  const Config configs[] = {{core::FfdBasis::kBezier, 2}, {core::FfdBasis::kBezier, 4}, {core::FfdBasis::kBezier, 6},
                            {core::FfdBasis::kBSpline, 8}, {core::FfdBasis::kBSpline, 16}};
  // The vertices: a jittered grid filling the unit box in raster order, the way a dense mesh's
  // vertices are spatially coherent; normals random unit vectors.
  const std::size_t n = o.vertices;
  const int side = std::max(1, static_cast<int>(std::ceil(std::cbrt(static_cast<double>(n)))));
  std::vector<core::Vec3f> rest(n), normals(n), out(n), out_normals(n);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> jitter(0.0f, 1.0f);
  std::normal_distribution<float> g;
  for (std::size_t v = 0; v < n; ++v) {
    const std::size_t i = v / (static_cast<std::size_t>(side) * side), j = (v / side) % side, k = v % side;
    rest[v] = core::Vec3f((i + jitter(rng)) / side, (j + jitter(rng)) / side, (k + jitter(rng)) / side);
    normals[v] = core::Vec3f(g(rng), g(rng), g(rng)).normalized();
  }
  for (const Config& c : configs) {
    core::FfdLattice lattice;
    lattice.basis = c.basis;
    lattice.divisions = {c.control_points - 1, c.control_points - 1, c.control_points - 1};
    lattice.degree = {3, 3, 3};
    std::vector<core::Vec3f> cps = lattice.RestControlPoints();
    std::normal_distribution<float> d(0.0f, 0.05f);
    for (core::Vec3f& p : cps) p += core::Vec3f(d(rng), d(rng), d(rng));
    const core::FfdBinding binding = core::BindFfd(lattice, rest);
    for (bool with_normals : {false, true})
      for (int threads : o.threads) {
        core::ThreadPool pool(threads);
        core::FfdJob job{&binding, cps, out, {}, {}};
        if (with_normals) {
          job.in_normals = normals;
          job.out_normals = out_normals;
        }
        const double s = MedianSeconds(o.repeats, [&] { core::RunParallel(job, pool); });
        const char* basis = c.basis == core::FfdBasis::kBezier ? "bezier" : "bspline";
        nlohmann::json r = {{"kernel", "ffd"},
                            {"basis", basis},
                            {"control_points", {c.control_points, c.control_points, c.control_points}},
                            {"normals", with_normals},
                            {"threads", threads},
                            {"vertices", n},
                            {"mverts_per_s", static_cast<double>(n) / s / 1e6}};
        if (o.verbose) {
          char name[96];
          std::snprintf(name, sizeof name, "ffd %s %d^3%s threads=%d", basis, c.control_points,
                        with_normals ? " +normals" : "", threads);
          std::fprintf(stderr, "%-40s %8.1f M vertices/s\n", name, r["mverts_per_s"].get<double>());
        }
        results.push_back(r);
      }
  }
}

}  // namespace exo::cli
