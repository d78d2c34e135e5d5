// BindCage: W = B·S, mean value coordinates of each point (B, #B by #R) composed with the
// Catmull-Clark stencils (S, #R by #C), one row per point, in parallel over the points.
#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>

#include "exo/core/offline/cage_bind.h"

namespace exo::core {

bool CageBindOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (outside == CageOutside::kFalloff && !(falloff > 0.0 && std::isfinite(falloff)))
    return fail("falloff must be a distance > 0");
  if (!(prune >= 0.0 && prune < 1.0)) return fail("prune must be in [0, 1)");
  if (!(csr_fill >= 0.0 && csr_fill <= 1.0)) return fail("csr_fill must be in [0, 1]");
  return true;
}

namespace {

// φ(t) = (1 − t)²(1 + 2t) on [0, 1], 0 beyond: φ(0) = 1, φ(1) = φ'(1) = 0 (C¹ into the zero beyond).
double Falloff(double t) {
  if (t >= 1.0) return 0.0;
  if (t <= 0.0) return 1.0;
  return (1.0 - t) * (1.0 - t) * (1.0 + 2.0 * t);
}

struct Counts {
  std::size_t inside = 0, on_surface = 0, outside = 0, outside_moved = 0, degenerate = 0;
  double prune_l1 = 0.0;
};

}  // namespace

CageTable BindCage(const RefinedCage& refined, std::span<const Vec3f> points, const CageBindOptions& options,
                   TaskRunner& runner, CageBindSummary* summary) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t B = points.size();
  const std::size_t C = static_cast<std::size_t>(refined.coarse_count);
  const std::size_t R = static_cast<std::size_t>(refined.point_count());
  const MeanValueMesh mesh = MakeMeanValueMesh(refined.points, refined.triangles);
  // The winding number is needed for keep and falloff; with `all` it only feeds the counts of
  // the summary (a complex multiply per triangle, a few percent of the bind).
  const bool need_winding = true;

  CageTable table;
  table.rest_points.assign(points.begin(), points.end());
  table.rest_cage_points.resize(C);
  for (std::size_t k = 0; k < C; ++k)
    table.rest_cage_points[k] = refined.coarse_points.row(static_cast<Eigen::Index>(k)).transpose().cast<float>();
  std::vector<float> dense(table.padded_point_count() * C, 0.0f);

  std::mutex mutex;  // guards counts and progress
  Counts total;
  std::atomic<std::size_t> done{0};
  std::size_t scratch_bytes = 0;
  const std::size_t grain = 32;
  runner.ParallelFor(B, grain, [&](std::size_t begin, std::size_t end) {
    MeanValueScratch scratch;
    std::vector<double> b(R), w(C);
    Counts counts;
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3d x = points[i].cast<double>();
      const MeanValuePoint mv = MeanValueCoordinates(mesh, x, b, scratch, need_winding);
      const std::size_t row = table.DenseIndex(i, 0);  // W_ik at dense[row + kRowBlock·k]
      if (!mv.finite) {
        ++counts.degenerate;
        continue;  // zero row: the point stays where it is
      }
      const bool inside = mv.on_surface || std::abs(mv.winding) >= 0.5;
      double scale = 1.0;
      if (mv.on_surface) ++counts.on_surface;
      else if (inside) ++counts.inside;
      else {
        ++counts.outside;
        if (options.outside == CageOutside::kKeep) continue;
        if (options.outside == CageOutside::kFalloff) {
          scale = Falloff(DistanceToTriangles(refined.points, refined.triangles, x) / options.falloff);
          if (scale == 0.0) continue;
        }
        ++counts.outside_moved;
      }
      // w = b·S (1 by #C)
      std::fill(w.begin(), w.end(), 0.0);
      for (std::size_t r = 0; r < R; ++r) {
        const double br = b[r];
        if (br == 0.0) continue;
        for (std::int32_t n = refined.stencil_offsets[r]; n < refined.stencil_offsets[r + 1]; ++n)
          w[static_cast<std::size_t>(refined.stencil_indices[static_cast<std::size_t>(n)])] +=
              br * refined.stencil_weights[static_cast<std::size_t>(n)];
      }
      if (options.prune > 0.0) {
        double wmax = 0.0;
        for (double v : w) wmax = std::max(wmax, std::abs(v));
        const double cut = options.prune * wmax;
        double kept = 0.0, kept_l1 = 0.0, dropped_l1 = 0.0;
        for (double v : w) {
          if (std::abs(v) < cut) dropped_l1 += std::abs(v);
          else {
            kept += v;
            kept_l1 += std::abs(v);
          }
        }
        if (kept != 0.0 && std::isfinite(kept)) {
          for (double& v : w) v = std::abs(v) < cut ? 0.0 : v / kept;
          // ‖w' − w‖₁ = dropped + |1/s − 1|·‖w_K‖₁
          counts.prune_l1 = std::max(counts.prune_l1, dropped_l1 + std::abs(1.0 / kept - 1.0) * kept_l1);
        }
      }
      for (std::size_t k = 0; k < C; ++k) dense[row + CageTable::kRowBlock * k] = static_cast<float>(scale * w[k]);
    }
    const std::size_t now = done.fetch_add(end - begin) + (end - begin);
    std::lock_guard lock(mutex);
    total.inside += counts.inside;
    total.on_surface += counts.on_surface;
    total.outside += counts.outside;
    total.outside_moved += counts.outside_moved;
    total.degenerate += counts.degenerate;
    total.prune_l1 = std::max(total.prune_l1, counts.prune_l1);
    scratch_bytes = std::max(scratch_bytes, scratch.bytes() + (R + C) * sizeof(double));
    if (options.progress) options.progress(now, B);
  });

  std::size_t nnz = 0;
  for (float v : dense) nnz += v != 0.0f;
  if (B * C > 0 && static_cast<double>(nnz) <= options.csr_fill * static_cast<double>(B * C)) {
    // CSR when the nonzeros are few: 8 bytes each (weight + column) against 4 per dense entry.
    table.dense = false;
    table.row_offsets.reserve(B + 1);
    table.columns.reserve(nnz);
    table.weights.reserve(nnz);
    table.row_offsets.push_back(0);
    for (std::size_t i = 0; i < B; ++i) {
      for (std::size_t k = 0; k < C; ++k)
        if (dense[table.DenseIndex(i, k)] != 0.0f) {
          table.columns.push_back(static_cast<std::int32_t>(k));
          table.weights.push_back(dense[table.DenseIndex(i, k)]);
        }
      table.row_offsets.push_back(static_cast<std::int32_t>(table.columns.size()));
    }
  } else {
    table.weights = std::move(dense);
  }
  if (summary) {
    summary->points = B;
    summary->inside = total.inside;
    summary->on_surface = total.on_surface;
    summary->outside = total.outside;
    summary->outside_moved = total.outside_moved;
    summary->degenerate = total.degenerate;
    summary->coarse_points = refined.coarse_count;
    summary->refined_points = refined.point_count();
    summary->triangles = static_cast<std::int32_t>(refined.triangles.size());
    summary->nonzeros = nnz;  // nonzero weights (a dense table also stores its zeros)
    summary->dense = table.dense;
    summary->prune_l1_max = total.prune_l1;
    summary->table_bytes = table.bytes();
    summary->scratch_bytes = scratch_bytes * static_cast<std::size_t>(runner.thread_count()) +
                             B * C * sizeof(float) * (table.dense ? 0 : 1);
    summary->mvc_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return table;
}

}  // namespace exo::core
