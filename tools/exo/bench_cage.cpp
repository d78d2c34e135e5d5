// The cage suite of `exo bench`: the runtime x_i = r_i + Σ_k W_ik (P'_k − P_k) (CageJob) for
// cages of several sizes, dense and CSR layouts, and the offline bind (mean value coordinates
// composed with the Catmull-Clark stencils) on a sample of points.
//
// Binding a million points would take minutes, so the apply runs on a table whose rows are the
// rows of a bound sample (512 points inside the cage) repeated up to `vertices`: the same weights,
// the same memory traffic as a real bind of that many points. The dense and CSR tables are capped
// at 128 MB of weights (`vertices` is then smaller than asked, and the record says so); the
// compressed one runs `vertices` (1,000,000 by default, as LBS does), so its ratio to LBS compares
// the same number of points.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <random>

#include "bench.h"
#include "exo/core/cage.h"
#include "exo/core/job.h"
#include "exo/core/offline/cage_bind.h"

namespace exo::cli {
namespace {

// A closed prism cage: `around` sides, `rings` rings over z in [0, 1], radius 1, fan caps;
// around·rings + 2 points, around·(rings − 1) + 2·around faces.
core::Cage PrismCage(int around, int rings) {
  core::Cage c;
  c.name = "bench-cage";
  core::Mesh& m = c.mesh;
  m.positions.resize(around * rings + 2, 3);
  for (int j = 0; j < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const float a = 2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / static_cast<float>(around);
      m.positions.row(j * around + i) << std::cos(a), std::sin(a), static_cast<float>(j) / static_cast<float>(rings - 1);
    }
  const int bottom = around * rings, top = bottom + 1;
  m.positions.row(bottom) << 0, 0, 0;
  m.positions.row(top) << 0, 0, 1;
  for (int j = 0; j + 1 < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const int i1 = (i + 1) % around;
      const std::int32_t q[4] = {j * around + i, j * around + i1, (j + 1) * around + i1, (j + 1) * around + i};
      m.AddFace(q);
    }
  for (int i = 0; i < around; ++i) {
    const int i1 = (i + 1) % around;
    const std::int32_t b[3] = {bottom, i1, i};
    const std::int32_t t[3] = {top, (rings - 1) * around + i, (rings - 1) * around + i1};
    m.AddFace(b);
    m.AddFace(t);
  }
  return c;
}

// `n` points inside the prism's refined cage (radius < 0.6, z in [0.2, 0.8]).
std::vector<core::Vec3f> InsidePoints(std::size_t n) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.6f, 0.6f), z(0.2f, 0.8f);
  std::vector<core::Vec3f> p;
  while (p.size() < n) {
    const core::Vec3f q(u(rng), u(rng), z(rng));
    if (q.head<2>().norm() < 0.6f) p.push_back(q);
  }
  return p;
}

// The arm's cage (assets/arm_cage.obj): the prism turned by π/8, radius 0.18, z from −0.1 to
// 1.1, its two cap rims infinitely sharp (assets/arm_cage.cage.json).
core::Cage ArmCage() {
  core::Cage c = PrismCage(8, 24);
  c.name = "bench-arm-cage";
  const float turn = std::numbers::pi_v<float> / 8;
  for (Eigen::Index v = 0; v < c.mesh.positions.rows(); ++v) {
    const float x = c.mesh.positions(v, 0), y = c.mesh.positions(v, 1), z = c.mesh.positions(v, 2);
    c.mesh.positions.row(v) << 0.18f * (std::cos(turn) * x - std::sin(turn) * y),
        0.18f * (std::sin(turn) * x + std::cos(turn) * y), -0.1f + 1.2f * z;
  }
  for (int i = 0; i < 8; ++i) {
    c.creases.push_back({i, (i + 1) % 8, 10.0f});
    c.creases.push_back({184 + i, 184 + (i + 1) % 8, 10.0f});
  }
  return c;
}

// `rings` rings of `around` points on the arm's skin (radius 0.1, z in [0, 1]), ring by ring
// like a mesh's vertices.
std::vector<core::Vec3f> ArmPoints(int around, int rings) {
  std::vector<core::Vec3f> p;
  for (int j = 0; j < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const float a = 2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / static_cast<float>(around);
      p.emplace_back(0.1f * std::cos(a), 0.1f * std::sin(a), static_cast<float>(j) / static_cast<float>(rings - 1));
    }
  return p;
}

// A compressed table's regions repeated to `vertices` rows (the bound sample is a whole number
// of regions; a last, shorter region keeps the prefix of its source: its first rows' floats).
core::CageTable TileRegions(const core::CageTable& t, std::size_t vertices) {
  core::CageTable out;
  out.rest_cage_points = t.rest_cage_points;
  out.dense = false;
  out.affine_fit = t.affine_fit;
  const std::size_t C = t.cage_point_count(), B = t.point_count(), regions = t.region_count();
  out.rest_points.resize(vertices);
  for (std::size_t i = 0; i < vertices; ++i) out.rest_points[i] = t.rest_points[i % B];
  out.region_offsets.push_back(0);
  out.region_quantized_offsets.push_back(0);
  for (std::size_t j = 0; j < out.region_count(); ++j) {
    const std::size_t src = j % regions;
    const std::size_t rows = std::min(core::CageTable::kRegionRows, vertices - j * core::CageTable::kRegionRows);
    const std::size_t n = core::CageRegionFloats(rows, t.region_rank[src], C, t.region_quantized[src] != 0);
    const auto from = t.weights.begin() + static_cast<std::ptrdiff_t>(t.region_offsets[src]);
    out.weights.insert(out.weights.end(), from, from + static_cast<std::ptrdiff_t>(n));
    out.region_rank.push_back(t.region_rank[src]);
    out.region_offsets.push_back(out.weights.size());
    const bool q = t.region_quantized[src] != 0;
    const std::size_t m = core::CageRegionQuantized(rows, t.region_rank[src], C, q);
    const auto qfrom = t.quantized.begin() + static_cast<std::ptrdiff_t>(t.region_quantized_offsets[src]);
    out.quantized.insert(out.quantized.end(), qfrom, qfrom + static_cast<std::ptrdiff_t>(m));
    out.region_quantized.push_back(q ? 1 : 0);
    out.region_quantized_offsets.push_back(out.quantized.size());
  }
  return out;
}

// The bound sample's rows repeated to `vertices` rows.
core::CageTable Tile(const core::CageTable& t, std::size_t vertices) {
  if (t.compressed()) return TileRegions(t, vertices);
  core::CageTable out;
  out.rest_cage_points = t.rest_cage_points;
  out.dense = t.dense;
  const std::size_t C = t.cage_point_count(), B = t.point_count();
  out.rest_points.resize(vertices);
  if (t.dense) out.weights.assign(out.padded_point_count() * C, 0.0f);
  else out.row_offsets.push_back(0);
  for (std::size_t i = 0; i < vertices; ++i) {
    const std::size_t r = i % B;
    out.rest_points[i] = t.rest_points[r];
    if (t.dense) {
      for (std::size_t k = 0; k < C; ++k) out.weights[out.DenseIndex(i, k)] = t.weights[t.DenseIndex(r, k)];
    } else {
      for (std::int32_t n = t.row_offsets[r]; n < t.row_offsets[r + 1]; ++n) {
        out.columns.push_back(t.columns[static_cast<std::size_t>(n)]);
        out.weights.push_back(t.weights[static_cast<std::size_t>(n)]);
      }
      out.row_offsets.push_back(static_cast<std::int32_t>(out.columns.size()));
    }
  }
  return out;
}

}  // namespace

void RunCageBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  // --filter cage-bind (or any <type>-bind) is the bind suite's record alone.
  if (o.filter.find("-bind") != std::string::npos) return;
  const int level = 2;
  // The compressed tables run o.vertices points, as LBS does: LBS-4 over as many vertices is timed
  // in turns with them, and their records carry their speed over it (ratio_to_lbs...).
  const std::function<void(core::TaskRunner&)> lbs = LbsYardstick(o.vertices);
  struct Config {
    const char* shape;
    int around, rings;
  };
  // 26, 98 and 194 cage points (the last is the size of assets/arm_cage.obj: 200 faces), random
  // points inside; then the arm's own cage with points on the arm's skin, ring by ring.
  for (const Config cfg : {Config{"prism", 8, 3}, Config{"prism", 8, 12}, Config{"prism", 8, 24}, Config{"arm", 8, 24}}) {
    const bool arm = std::string(cfg.shape) == "arm";
    const core::Cage cage = arm ? ArmCage() : PrismCage(cfg.around, cfg.rings);
    const core::RefinedCage refined = core::RefineCage(cage, level);
    // A whole number of compressed regions (2 of 256 rows; the arm: 16, 4,096 points).
    const std::vector<core::Vec3f> sample = arm ? ArmPoints(64, 64) : InsidePoints(512);
    const int C = refined.coarse_count;
    core::SerialRunner serial;

    // Bind: mean value coordinates + composition, points per second.
    for (int threads : arm ? std::vector<int>{} : o.threads) {
      core::ThreadPool pool(threads);
      const std::size_t n = 128 * static_cast<std::size_t>(threads);
      const std::span<const core::Vec3f> pts(sample.data(), std::min(n, sample.size()));
      core::CageBindOptions exact;
      exact.tolerance = 0.0;
      const double s = MedianSeconds(std::min(o.repeats, 3), [&] { core::BindCage(refined, pts, exact, pool); });
      nlohmann::json r = {{"kernel", "cage_bind"}, {"cage", cfg.shape}, {"cage_points", C}, {"level", level},
                          {"triangles", refined.triangles.size()}, {"threads", threads},
                          {"vertices", pts.size()}, {"mverts_per_s", static_cast<double>(pts.size()) / s / 1e6}};
      if (o.verbose)
        std::fprintf(stderr, "%-40s %8.4f M vertices/s\n",
                     ("cage_bind C=" + std::to_string(C) + " threads=" + std::to_string(threads)).c_str(),
                     r["mverts_per_s"].get<double>());
      results.push_back(r);
    }

    // Apply: dense, CSR with every weight, CSR after pruning at 1% (renormalised), and the
    // compressed layout at the default budget (CageBindOptions::tolerance, 1e-4 of the cage's size).
    struct Layout {
      const char* name;
      double csr_fill, prune, tolerance;
      bool int16 = true;
    };
    const core::CageBindOptions defaults;
    const std::vector<Layout> layouts =
        arm ? std::vector<Layout>{{"dense", 0.0, 0.0, 0.0}, {"compressed_float", 0.0, 0.0, defaults.tolerance, false},
                                  {"compressed", 0.0, 0.0, defaults.tolerance}}
            : std::vector<Layout>{{"dense", 0.0, 0.0, 0.0}, {"csr", 1.0, 0.0, 0.0}, {"csr_pruned", 1.0, 0.01, 0.0},
                                  {"compressed_float", 0.0, 0.0, defaults.tolerance, false},
                                  {"compressed", 0.0, 0.0, defaults.tolerance}};
    for (const Layout& layout : layouts) {
      core::CageBindOptions bo;
      bo.csr_fill = layout.csr_fill;
      bo.prune = layout.prune;
      bo.tolerance = layout.tolerance;
      bo.int16 = layout.int16;
      core::ThreadPool bind_pool(o.threads.back());
      core::CageBindSummary summary;
      const core::CageTable bound = core::BindCage(refined, sample, bo, bind_pool, &summary);
      // The exact layouts (dense, CSR) are capped at 32 M weights (128 MB; ~173,000 points at 194
      // cage points); the compressed layout runs the vertices asked, like the skinning suite.
      const std::size_t vertices =
          layout.tolerance > 0.0 ? o.vertices : std::min(o.vertices, (std::size_t{32} << 20) / static_cast<std::size_t>(C));
      const core::CageTable table = Tile(bound, vertices);
      std::vector<core::Vec3f> cage_points(table.rest_cage_points);
      for (auto& p : cage_points) p += core::Vec3f(0.01f, 0.02f, -0.01f) * p.z();
      std::vector<core::Vec3f> out(vertices);
      for (int threads : o.threads) {
        core::ThreadPool pool(threads);
        const auto run = [&] { core::RunParallel(core::CageJob{&table, cage_points, out, 0}, pool); };
        double s = 0.0;
        RatioSpread q;
        if (layout.tolerance > 0.0) {
          const std::vector<std::vector<double>> t = InterleavedSeconds(o.repeats, {[&] { lbs(pool); }, run});
          s = Median(t[1]);
          q = PairRatios(t[0], t[1]);
        } else {
          s = MedianSeconds(o.repeats, run);
        }
        nlohmann::json r = {{"kernel", "cage"}, {"cage", cfg.shape}, {"cage_points", C}, {"level", level},
                            {"layout", layout.name},
                            {"nonzeros_per_vertex", static_cast<double>(table.nonzeros()) / static_cast<double>(vertices)},
                            {"bytes_per_vertex", static_cast<double>(table.bytes()) / static_cast<double>(vertices)},
                            {"threads", threads}, {"vertices", vertices},
                            {"mverts_per_s", static_cast<double>(vertices) / s / 1e6}};
        if (layout.tolerance > 0.0) {
          r["ratio_to_lbs"] = q.median;
          r["ratio_to_lbs_min"] = q.min;
          r["ratio_to_lbs_max"] = q.max;
          r["ratio_to_lbs_best"] = q.of_minima;
          r["tolerance"] = layout.tolerance;
          r["weight_error_l1_max"] = summary.weight_error_l1_max;
          r["regions_low_rank"] = summary.regions_low_rank;
          r["regions_int16"] = summary.regions_quantized;
          r["regions"] = summary.regions;
          r["mean_rank"] = summary.mean_rank;
        }
        if (o.verbose) {
          char ratio[96] = "";
          if (layout.tolerance > 0.0)
            std::snprintf(ratio, sizeof ratio, "  %.3f x LBS (pairs %.3f-%.3f)", q.median, q.min, q.max);
          std::fprintf(stderr, "%-40s %8.1f M vertices/s  %6.0f bytes/vertex%s\n",
                       ("cage " + std::string(cfg.shape) + " C=" + std::to_string(C) + " " + layout.name +
                        " threads=" + std::to_string(threads)).c_str(),
                       r["mverts_per_s"].get<double>(), r["bytes_per_vertex"].get<double>(), ratio);
        }
        results.push_back(r);
      }
    }
  }
}

}  // namespace exo::cli
