// The warp, grid2d and polyline suites of `exo bench`: deformers with a bind table. Each records
// the bind (offline, one thread) and the apply job (per frame, over the pool).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>

#include "bench.h"
#include "exo/core/grid2d.h"
#include "exo/core/job.h"
#include "exo/core/offline/grid2d_bind.h"
#include "exo/core/offline/polyline_bind.h"
#include "exo/core/offline/warp_bind.h"
#include "exo/core/polyline.h"
#include "exo/core/warp.h"

namespace exo::cli {
namespace {

/// A benchmark of a job that refuses to run would time nothing.
void MustRun(bool ran, const char* kernel) {
  if (!ran) throw std::runtime_error(std::string(kernel) + ": the job did not validate");
}

double SecondsOnce(const std::function<void()>& run) {
  const auto a = std::chrono::steady_clock::now();
  run();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count();
}

void Record(const BenchOptions& o, std::vector<nlohmann::json>& results, nlohmann::json r, double seconds,
            const std::string& label) {
  r["vertices"] = o.vertices;
  r["seconds"] = seconds;
  r["mverts_per_s"] = static_cast<double>(o.vertices) / seconds / 1e6;
  if (o.verbose) std::fprintf(stderr, "%-40s %8.1f M vertices/s  (%.4f s)\n", label.c_str(), r["mverts_per_s"].get<double>(), seconds);
  results.push_back(std::move(r));
}

/// A flat n by n quad grid in [0, 1]² (n² ≈ vertices).
core::Mesh QuadGrid(std::size_t vertices) {
  const int n = std::max(2, static_cast<int>(std::lround(std::sqrt(static_cast<double>(vertices)))));
  core::Mesh m;
  m.positions.resize(static_cast<Eigen::Index>(n) * n, 3);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      m.positions.row(i + n * j) << static_cast<float>(i) / (n - 1), static_cast<float>(j) / (n - 1), 0.0f;
  for (int j = 0; j + 1 < n; ++j)
    for (int i = 0; i + 1 < n; ++i) {
      const std::int32_t a = i + n * j;
      const std::int32_t q[4] = {a, a + 1, a + n + 1, a + n};
      m.AddFace(q);
    }
  return m;
}

std::vector<core::Vec3f> RandomPoints(std::size_t n, float lo, float hi) {
  std::vector<core::Vec3f> p(n);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(lo, hi);
  for (auto& v : p) v = {u(rng), u(rng), u(rng)};
  return p;
}

}  // namespace

void RunWarpBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  const core::Mesh mesh = QuadGrid(o.vertices);
  const std::size_t V = static_cast<std::size_t>(mesh.vertex_count());
  const std::int32_t seeds[] = {0, static_cast<std::int32_t>(V / 2), static_cast<std::int32_t>(V - 1),
                                static_cast<std::int32_t>(V / 4)};
  const core::Vec3f d[] = {{0, 0, 1}, {0, 0.1f, 0.5f}, {0.2f, 0, -1}, {0, 0, 0.3f}};
  const int n = static_cast<int>(std::lround(std::sqrt(static_cast<double>(V))));
  const std::pair<const char*, core::WarpBindOptions> metrics[] = {
      {"hops", {core::WarpMetric::kHops, static_cast<double>(n / 3), 1.0, false}},
      {"euclidean", {core::WarpMetric::kEuclidean, 0.5, 1.0, false}},
  };
  std::vector<core::Vec3f> out(V);
  for (const auto& [name, metric_options] : metrics) {
    core::WarpTable table;
    const auto& options = metric_options;  // a structured binding cannot be captured (C++20, clang 14)
    const double bind = SecondsOnce([&] { table = core::BindWarp(mesh, seeds, options); });
    Record(o, results, {{"kernel", "warp"}, {"stage", "bind"}, {"metric", name}, {"seeds", 4}, {"threads", 1},
                        {"table_entries", table.seeds.size()}},
           bind, std::string("warp bind ") + name);
    for (int threads : o.threads) {
      core::ThreadPool pool(threads);
      const double s = MedianSeconds(o.repeats, [&] { MustRun(core::RunParallel(core::WarpJob{&table, d, core::AsSpan(mesh.positions), out}, pool), "warp"); });
      Record(o, results, {{"kernel", "warp"}, {"stage", "apply"}, {"metric", name}, {"seeds", 4}, {"threads", threads},
                          {"table_entries", table.seeds.size()}},
             s, std::string("warp apply ") + name + " threads=" + std::to_string(threads));
    }
  }
}

void RunGrid2dBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  const int nu = 64, nv = 64;
  std::vector<Eigen::Vector2d> rest;
  std::vector<core::Vec2f> deformed;
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> jitter(-0.2, 0.2);
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      rest.emplace_back((i + jitter(rng)) / (nu - 1), (j + jitter(rng)) / (nv - 1));
      deformed.push_back(core::Vec2f(static_cast<float>(i + 2 * jitter(rng)), static_cast<float>(j + 2 * jitter(rng))) / (nu - 1));
    }
  const auto in = RandomPoints(o.vertices, -0.05f, 1.05f);
  std::vector<core::Vec3f> out(o.vertices);
  core::Grid2dBinding binding;
  const double bind = SecondsOnce([&] { binding = core::BindGrid2d(in, core::GridPlane::kXY, rest, nu, nv); });
  Record(o, results, {{"kernel", "grid2d"}, {"stage", "bind"}, {"size", {nu, nv}}, {"threads", 1},
                      {"inside", binding.inside_count()}}, bind, "grid2d bind 64x64");
  for (int threads : o.threads) {
    core::ThreadPool pool(threads);
    const double s = MedianSeconds(o.repeats, [&] { MustRun(core::RunParallel(core::Grid2dJob{&binding, deformed, in, out}, pool), "grid2d"); });
    Record(o, results, {{"kernel", "grid2d"}, {"stage", "apply"}, {"size", {nu, nv}}, {"threads", threads}}, s,
           "grid2d apply 64x64 threads=" + std::to_string(threads));
  }
}

void RunPolylineBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  std::vector<core::Vec3f> rest, deformed;
  for (int k = 0; k <= 8; ++k) {
    const float t = static_cast<float>(k) / 8;
    rest.push_back({t, 0.1f * std::sin(6 * t), 0});
    deformed.push_back({0.8f * std::sin(1.5f * t), 0.8f * (1 - std::cos(1.5f * t)), 0.1f * t});
  }
  const auto in = RandomPoints(o.vertices, -0.2f, 1.2f);
  std::vector<core::Vec3f> out(o.vertices);
  std::vector<Eigen::Quaternionf> rotations(rest.size() - 1);
  core::PolylineBinding binding;
  const double bind = SecondsOnce([&] { binding = core::BindPolyline(in, rest); });
  Record(o, results, {{"kernel", "polyline"}, {"stage", "bind"}, {"segments", 8}, {"threads", 1},
                      {"wedge_vertices", binding.wedge_count()}}, bind, "polyline bind 8 segments");
  for (int threads : o.threads) {
    core::ThreadPool pool(threads);
    // Per frame: the segment rotations, then the job.
    const double s = MedianSeconds(o.repeats, [&] {
      core::PolylineRotations(rest, deformed, rotations);
      MustRun(core::RunParallel(core::PolylineJob{&binding, deformed, rotations, out}, pool), "polyline");
    });
    Record(o, results, {{"kernel", "polyline"}, {"stage", "apply"}, {"segments", 8}, {"threads", threads}}, s,
           "polyline apply 8 segments threads=" + std::to_string(threads));
  }
}

}  // namespace exo::cli
