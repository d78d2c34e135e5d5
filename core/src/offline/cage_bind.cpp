// BindCage: W = B·S, mean value coordinates of each point (B, #B by #R) composed with the
// Catmull-Clark stencils (S, #R by #C), one row per point, in parallel over regions of
// CageTable::kRegionRows points; each region is stored as it is bound (exact rows, CSR rows, or
// the compressed layout's α·F + U·Vᵀ), so no #B by #C matrix is ever held.
#include <Eigen/Dense>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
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
  if (!(tolerance >= 0.0 && tolerance < 1.0)) return fail("tolerance must be in [0, 1)");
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

// One region as bound: exact rows (dense in blocks of 4, or CSR when few are nonzero), or the
// compressed layout's floats.
struct RegionOut {
  int rank = -1;
  bool csr = false;
  std::vector<float> floats;            // dense rows / compressed floats / CSR values
  std::vector<std::int32_t> columns;    // CSR
  std::vector<std::int32_t> row_nnz;    // CSR: nonzeros per row
  std::size_t nnz = 0;
  double error_l1 = 0.0;
  bool full_eigen = false;  // needed more ranks than the subspace iteration's block
  bool quantized = false;            // the int16 encoding (floats: the scales)
  std::vector<std::int16_t> q16;     // its V̂ and Û
};

// Exact rows of W (n by C, double) into the region: dense rows, or CSR when their fill is at most
// csr_fill (the table's layout is chosen from all regions once bound).
void StoreExact(const Eigen::MatrixXd& W, std::size_t n, double csr_fill, RegionOut& out) {
  const std::size_t C = static_cast<std::size_t>(W.cols());
  std::size_t nnz = 0;
  for (std::size_t l = 0; l < n; ++l)
    for (std::size_t k = 0; k < C; ++k) nnz += static_cast<float>(W(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(k))) != 0.0f;
  out.nnz = nnz;
  out.rank = -1;
  if (static_cast<double>(nnz) <= csr_fill * static_cast<double>(n * C)) {
    out.csr = true;
    for (std::size_t l = 0; l < n; ++l) {
      std::int32_t count = 0;
      for (std::size_t k = 0; k < C; ++k) {
        const float v = static_cast<float>(W(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(k)));
        if (v == 0.0f) continue;
        out.columns.push_back(static_cast<std::int32_t>(k));
        out.floats.push_back(v);
        ++count;
      }
      out.row_nnz.push_back(count);
    }
    return;
  }
  out.floats.assign(CageRegionFloats(n, -1, C), 0.0f);
  for (std::size_t l = 0; l < n; ++l)
    for (std::size_t k = 0; k < C; ++k)
      out.floats[(l / 4) * 4 * C + 4 * k + l % 4] = static_cast<float>(W(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(k)));
}

// ‖e_i‖₁ of every row of the stored (float) compressed region against W; the largest.
double CompressedError(const Eigen::MatrixXd& W, std::size_t n, const std::vector<float>& f, const Eigen::MatrixXd& F,
                       std::size_t R) {
  const std::size_t C = static_cast<std::size_t>(W.cols()), Q = R + 4, L = CageTable::kLaneRows;
  Eigen::MatrixXd basis(static_cast<Eigen::Index>(Q), static_cast<Eigen::Index>(C));  // [F; Vᵀ] as stored
  basis.topRows(4) = F;
  for (std::size_t k = 0; k < C; ++k)
    for (std::size_t q = 0; q < R; ++q) basis(static_cast<Eigen::Index>(4 + q), static_cast<Eigen::Index>(k)) = f[k * R + q];
  Eigen::MatrixXd coeff(static_cast<Eigen::Index>(n), static_cast<Eigen::Index>(Q));
  const float* c = f.data() + C * R;
  for (std::size_t l = 0; l < n; ++l)
    for (std::size_t q = 0; q < Q; ++q)
      coeff(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(q)) = c[(l / L) * L * Q + L * q + l % L];
  return (coeff * basis - W.topRows(static_cast<Eigen::Index>(n))).rowwise().lpNorm<1>().maxCoeff();
}

// The `count` leading eigenvectors of the symmetric positive semi-definite M (C by C), largest
// eigenvalue first. count < C: subspace iteration — a block of `count` vectors (a fixed
// pseudo-random start, so any thread gives the same bits) multiplied by M kSubspaceProducts times,
// orthonormalised after each product (Householder QR), then the Rayleigh–Ritz vectors of the
// block (the eigenvectors of XᵀMX, k by k). Eigenvalue i's vector converges as (λ_count/λ_i)^kSubspaceProducts,
// and the weights' spectrum falls fast, so the first ranks are near the exact eigenvectors;
// they need not be exact: the caller measures the error of what it stores. count ≥ C: the full
// solver (SelfAdjointEigenSolver, O(C³) with much of it not vectorised).
constexpr int kSubspaceProducts = 2;
Eigen::MatrixXd LeadingEigenvectors(const Eigen::MatrixXd& M, std::size_t count) {
  const Eigen::Index C = M.rows();
  if (static_cast<Eigen::Index>(count) >= C) {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M);
    return eig.eigenvectors().rowwise().reverse();
  }
  const Eigen::Index k = static_cast<Eigen::Index>(count);
  Eigen::MatrixXd X(C, k);
  std::uint64_t state = 0x9e3779b97f4a7c15ull;
  for (Eigen::Index j = 0; j < k; ++j)
    for (Eigen::Index i = 0; i < C; ++i) {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      X(i, j) = static_cast<double>(static_cast<std::int64_t>(state >> 11) - (std::int64_t{1} << 52)) * 0x1p-52;
    }
  for (int t = 0; t < kSubspaceProducts; ++t) {
    const Eigen::MatrixXd Y = M * X;
    X = Eigen::HouseholderQR<Eigen::MatrixXd>(Y).householderQ() * Eigen::MatrixXd::Identity(C, k);
  }
  const Eigen::MatrixXd T = X.transpose() * M * X;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (T + T.transpose()));
  return X * eig.eigenvectors().rowwise().reverse();
}

// Vectors in the subspace iteration's first block: ranks up to it come from the block; a region
// that needs more starts again from a block twice as large, and from the full
// eigen-decomposition once the block would be half of #C or more.
constexpr std::size_t kSubspaceBlock = 48;

// The int16 encoding's candidates for a region (exo/core/cage.h), ranks up to `last`: α_i =
// [1, r_i − o] derived from the rest point (alpha_derived, n by 4), V̂ = round(V / s_v) per rank (V
// the leading eigenvectors), the effective basis Ve = (I − A·F)ᵀ·V̂ (what the runtime applies: it
// projects D − A·F·D). A column of V̂ and of Ve depends on its rank alone, so the products the least
// squares fit of every candidate rank needs, VeᵀVe and Veᵀ·Wqᵀ (Wq = W − α·F), are made once for
// `last` ranks and each candidate takes their leading rows and columns.
struct QuantizedBasis {
  Eigen::MatrixXd Vq, Ve, gram, rhs, Wq;  // C by last, C by last, last by last, last by n, n by C
  QuantizedBasis(const Eigen::MatrixXd& Wn, const Eigen::MatrixXd& alpha_derived, const Eigen::MatrixXd& A,
                 const Eigen::MatrixXd& F, const Eigen::MatrixXd& V) {
    const Eigen::Index C = V.rows(), R = V.cols();
    Vq.resize(C, R);
    for (Eigen::Index q = 0; q < R; ++q) {
      const double top = V.col(q).cwiseAbs().maxCoeff();
      const double sv = top > 0.0 ? top / 32767.0 : 1.0;
      for (Eigen::Index k = 0; k < C; ++k) Vq(k, q) = std::round(V(k, q) / sv);
    }
    Ve = Vq - F.transpose() * (A.transpose() * Vq);
    Wq = Wn - alpha_derived * F;
    gram = Ve.transpose() * Ve;
    rhs = Ve.transpose() * Wq.transpose();
  }
};

// The int16 encoding of rank R (≤ the basis's ranks): U fitted to the first R columns of Ve by
// least squares (which absorbs most of V̂'s rounding), then Û = round(U / s) per rank, s rounded to
// float. True, with the floats (the scales), the int16 values and the largest row error ‖w' − w‖₁
// of what is stored, when that error is within `tolerance`.
bool QuantizedCandidate(const QuantizedBasis& b, std::size_t R, double tolerance, std::vector<float>& floats,
                        std::vector<std::int16_t>& q16, double& error) {
  const std::size_t n = static_cast<std::size_t>(b.Wq.rows()), C = static_cast<std::size_t>(b.Wq.cols());
  const Eigen::Index Ri = static_cast<Eigen::Index>(R);
  const std::size_t R8 = (R + 7) / 8 * 8, Q = CageTable::kQuantRows;
  const auto Ve = b.Ve.leftCols(Ri);
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(b.gram.topLeftCorner(Ri, Ri));
  if (ldlt.info() != Eigen::Success) return false;
  const Eigen::MatrixXd U = ldlt.solve(b.rhs.topRows(Ri)).transpose();  // n by R
  if (!U.allFinite()) return false;
  std::vector<float> scales(R);
  Eigen::MatrixXd Uq(static_cast<Eigen::Index>(n), Ri);
  for (Eigen::Index q = 0; q < Ri; ++q) {
    const double top = U.col(q).cwiseAbs().maxCoeff();
    const float s = static_cast<float>(top / 32767.0);
    scales[static_cast<std::size_t>(q)] = s;
    for (Eigen::Index l = 0; l < static_cast<Eigen::Index>(n); ++l)
      Uq(l, q) = s > 0.0f ? std::clamp(std::round(U(l, q) / s), -32767.0, 32767.0) : 0.0;
  }
  Eigen::MatrixXd Us = Uq;
  for (Eigen::Index q = 0; q < Ri; ++q) Us.col(q) *= static_cast<double>(scales[static_cast<std::size_t>(q)]);
  error = (Us * Ve.transpose() - b.Wq).rowwise().lpNorm<1>().maxCoeff();
  if (!(error <= tolerance)) return false;
  floats = std::move(scales);
  q16.assign(CageRegionQuantized(n, static_cast<int>(R), C, true), 0);
  for (std::size_t k = 0; k < C; ++k)
    for (std::size_t q = 0; q < R; ++q)
      q16[k * R8 + q] = static_cast<std::int16_t>(b.Vq(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(q)));
  std::int16_t* u = q16.data() + C * R8;
  for (std::size_t l = 0; l < n; ++l)
    for (std::size_t q = 0; q < R; ++q)
      u[(l / Q) * Q * R + Q * q + l % Q] = static_cast<std::int16_t>(Uq(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(q)));
  return true;
}

// Ranks beyond the float encoding's that the int16 encoding may try (its rounding may ask for a few more).
constexpr std::size_t kQuantizedExtraRanks = 12;

// The compressed region of least floats whose rows are within `tolerance` (‖e_i‖₁) of W's, or
// the exact rows when they take fewer. F = (AᵀA)⁻¹Aᵀ as stored (float values), A = [1, P − o].
void StoreCompressed(const Eigen::MatrixXd& W, std::size_t n, const Eigen::MatrixXd& A, const Eigen::MatrixXd& F,
                     const Eigen::MatrixXd& alpha_derived, double tolerance, double csr_fill, bool int16, RegionOut& out) {
  const std::size_t C = static_cast<std::size_t>(W.cols());
  const Eigen::Index N = static_cast<Eigen::Index>(n);
  const Eigen::MatrixXd Wn = W.topRows(N);
  const Eigen::MatrixXd alpha = Wn * A;               // n by 4: the rows' affine moments
  const Eigen::MatrixXd Wp = Wn - alpha * F;          // what W has beyond them (Wp·A ≈ 0)
  // Wp's right singular vectors from the eigenvectors of WpᵀWp (C by C), largest first: the
  // leading kSubspaceBlock of them, all of them if a region needs more.
  const Eigen::MatrixXd gram = Wp.transpose() * Wp;
  Eigen::MatrixXd eigenvectors = LeadingEigenvectors(gram, kSubspaceBlock);
  const std::size_t dense_floats = CageRegionFloats(n, -1, C);
  Eigen::MatrixXd E = Wp;
  std::size_t R = 0;
  const std::size_t max_rank = std::min<std::size_t>(CageTable::kMaxRank, C);
  for (;;) {
    if (R == static_cast<std::size_t>(eigenvectors.cols()) && R < C) {  // beyond the block: a larger one, from rank 0
      const std::size_t block = 2 * R < C / 2 ? 2 * R : C;
      eigenvectors = LeadingEigenvectors(gram, block);
      E = Wp;
      R = 0;
      out.full_eigen = block == C;
    }
    if (CageRegionFloats(n, static_cast<int>(R), C) >= dense_floats || R > max_rank) {
      StoreExact(W, n, csr_fill, out);
      return;
    }
    if (E.rowwise().lpNorm<1>().maxCoeff() <= tolerance) {
      // The candidate in floats, checked against W as stored.
      std::vector<float> f(CageRegionFloats(n, static_cast<int>(R), C), 0.0f);
      const Eigen::MatrixXd V = eigenvectors.leftCols(static_cast<Eigen::Index>(R));
      const Eigen::MatrixXd U = Wp * V;  // n by R
      const std::size_t Q = R + 4, L = CageTable::kLaneRows;
      for (std::size_t k = 0; k < C; ++k)
        for (std::size_t q = 0; q < R; ++q)
          f[k * R + q] = static_cast<float>(V(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(q)));
      float* c = f.data() + C * R;
      for (std::size_t l = 0; l < n; ++l)
        for (std::size_t q = 0; q < Q; ++q)
          c[(l / L) * L * Q + L * q + l % L] = static_cast<float>(
              q < 4 ? alpha(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(q))
                    : U(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(q - 4)));
      const double err = CompressedError(W, n, f, F, R);
      if (err <= tolerance) {
        out.rank = static_cast<int>(R);
        out.floats = std::move(f);
        out.error_l1 = err;
        out.nnz = out.floats.size();
        // The int16 encoding when it meets the budget at this rank or a few more (rows that
        // reproduce affine maps only: their α is derived, not stored).
        const std::size_t last = std::min({R + kQuantizedExtraRanks, max_rank, static_cast<std::size_t>(eigenvectors.cols())});
        if (!int16 || R < 1) return;
        const QuantizedBasis basis(Wn, alpha_derived, A, F, eigenvectors.leftCols(static_cast<Eigen::Index>(last)));
        for (std::size_t Rq = R; Rq <= last; ++Rq) {
          std::vector<float> scales;
          std::vector<std::int16_t> q16;
          double qerr = 0.0;
          if (!QuantizedCandidate(basis, Rq, tolerance, scales, q16, qerr)) continue;
          out.rank = static_cast<int>(Rq);
          out.quantized = true;
          out.floats = std::move(scales);
          out.q16 = std::move(q16);
          out.error_l1 = qerr;
          out.nnz = out.floats.size() + out.q16.size();
          break;
        }
        return;
      }
    }
    if (R < C) {
      const Eigen::VectorXd v = eigenvectors.col(static_cast<Eigen::Index>(R));
      E -= (Wp * v) * v.transpose();
    }
    ++R;
  }
}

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
  const bool compress = options.tolerance > 0.0 && C > 0;

  CageTable table;
  table.rest_points.assign(points.begin(), points.end());
  table.rest_cage_points.resize(C);
  for (std::size_t k = 0; k < C; ++k)
    table.rest_cage_points[k] = refined.coarse_points.row(static_cast<Eigen::Index>(k)).transpose().cast<float>();
  // The affine basis A = [1, P − o] (o the mean rest cage point) and F = (AᵀA)⁻¹Aᵀ, as stored.
  Eigen::MatrixXd A(static_cast<Eigen::Index>(C), 4), F;
  if (compress) {
    // o and P as the runtime has them (floats; CageTable::AffineOrigin), so that the int16
    // encoding's derived α = [1, r − o] is the one the runtime forms.
    const Eigen::RowVector3d o = table.AffineOrigin().cast<double>().transpose();
    for (std::size_t k = 0; k < C; ++k) {
      const Eigen::Index ki = static_cast<Eigen::Index>(k);
      A(ki, 0) = 1.0;
      A.block<1, 3>(ki, 1) = table.rest_cage_points[k].cast<double>().transpose() - o;
    }
    F = (A.transpose() * A).ldlt().solve(A.transpose());
    table.affine_fit.resize(4 * C);
    for (std::size_t q = 0; q < 4; ++q)
      for (std::size_t k = 0; k < C; ++k) {
        table.affine_fit[q * C + k] = static_cast<float>(F(static_cast<Eigen::Index>(q), static_cast<Eigen::Index>(k)));
        F(static_cast<Eigen::Index>(q), static_cast<Eigen::Index>(k)) = table.affine_fit[q * C + k];
      }
  }

  const std::size_t regions = (B + CageTable::kRegionRows - 1) / CageTable::kRegionRows;
  std::vector<RegionOut> stored(regions);
  std::mutex mutex;  // guards counts and progress
  Counts total;
  std::atomic<std::size_t> done{0};
  std::size_t scratch_bytes = 0;
  // S by columns (rows increasing in each), for the four-lane w = b·S.
  std::vector<std::int32_t> col_offsets(C + 1, 0), col_rows(refined.stencil_indices.size());
  std::vector<double> col_values(refined.stencil_indices.size());
  for (std::int32_t k : refined.stencil_indices) ++col_offsets[static_cast<std::size_t>(k) + 1];
  for (std::size_t k = 0; k < C; ++k) col_offsets[k + 1] += col_offsets[k];
  {
    std::vector<std::int32_t> fill(col_offsets.begin(), col_offsets.end() - 1);
    for (std::size_t r = 0; r < R; ++r)
      for (std::int32_t n = refined.stencil_offsets[r]; n < refined.stencil_offsets[r + 1]; ++n) {
        const std::size_t k = static_cast<std::size_t>(refined.stencil_indices[static_cast<std::size_t>(n)]);
        const std::size_t at = static_cast<std::size_t>(fill[k]++);
        col_rows[at] = static_cast<std::int32_t>(r);
        col_values[at] = refined.stencil_weights[static_cast<std::size_t>(n)];
      }
  }
  constexpr std::size_t kLanes = kMeanValueLanes;
  runner.ParallelFor(regions, 1, [&](std::size_t region_begin, std::size_t region_end) {
    MeanValueScratch scratch;
    MeanValueLanesScratch lanes_scratch;
    std::vector<double> b(R), w_storage(kLanes * C + 8);
    double* w4 = w_storage.data() + ((64 - reinterpret_cast<std::uintptr_t>(w_storage.data()) % 64) % 64) / sizeof(double);
    std::vector<double> w(C);
    Eigen::MatrixXd W(static_cast<Eigen::Index>(CageTable::kRegionRows), static_cast<Eigen::Index>(C));
    Counts counts;
    for (std::size_t j = region_begin; j < region_end; ++j) {
      const std::size_t first = j * CageTable::kRegionRows, n = std::min(CageTable::kRegionRows, B - first);
      W.setZero();
      // Eight points at a time (the last group of a region padded with its last point): the lanes'
      // coordinates, MeanValueCoordinates for the lanes on or near the surface, then w = b·S.
      for (std::size_t g = 0; g < n; g += kLanes) {
        const std::size_t lanes = std::min(kLanes, n - g);
        Eigen::Vector3d xs[kLanes];
        for (std::size_t l = 0; l < kLanes; ++l) xs[l] = points[first + g + std::min(l, lanes - 1)].cast<double>();
        MeanValuePoint mvs[kLanes];
        const unsigned computed = MeanValueCoordinatesLanes(mesh, xs, lanes_scratch, mvs);
        double* bl = lanes_scratch.weights;
        for (std::size_t l = 0; l < lanes; ++l) {
          if (computed >> l & 1u) continue;
          mvs[l] = MeanValueCoordinates(mesh, xs[l], b, scratch, need_winding);
          for (std::size_t r = 0; r < R; ++r) bl[kLanes * r + l] = b[r];
        }
        ComposeLanes(C, col_offsets.data(), col_rows.data(), col_values.data(), bl, w4);
        for (std::size_t l = 0; l < lanes; ++l) {
          const std::size_t row = g + l;
          const Eigen::Vector3d& x = xs[l];
          const MeanValuePoint& mv = mvs[l];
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
          // w = b·S (1 by #C), this lane's
          for (std::size_t k = 0; k < C; ++k) w[k] = w4[kLanes * k + l];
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
          for (std::size_t k = 0; k < C; ++k)
            W(static_cast<Eigen::Index>(row), static_cast<Eigen::Index>(k)) = scale * w[k];
        }
      }
      if (compress) {
        Eigen::MatrixXd alpha_derived(static_cast<Eigen::Index>(n), 4);
        const Eigen::Vector3d o = table.AffineOrigin().cast<double>();
        for (std::size_t l = 0; l < n; ++l) {
          alpha_derived(static_cast<Eigen::Index>(l), 0) = 1.0;
          alpha_derived.block<1, 3>(static_cast<Eigen::Index>(l), 1) = (points[first + l].cast<double>() - o).transpose();
        }
        StoreCompressed(W, n, A, F, alpha_derived, options.tolerance, options.csr_fill, options.int16, stored[j]);
      }
      else StoreExact(W, n, options.csr_fill, stored[j]);
      const std::size_t now = done.fetch_add(n) + n;
      std::lock_guard lock(mutex);
      if (options.progress) options.progress(now, B);
    }
    std::lock_guard lock(mutex);
    total.inside += counts.inside;
    total.on_surface += counts.on_surface;
    total.outside += counts.outside;
    total.outside_moved += counts.outside_moved;
    total.degenerate += counts.degenerate;
    total.prune_l1 = std::max(total.prune_l1, counts.prune_l1);
    scratch_bytes = std::max(scratch_bytes, scratch.bytes() + lanes_scratch.bytes() + (R + C) * sizeof(double) +
                                                w_storage.capacity() * sizeof(double) +
                                                CageTable::kRegionRows * C * sizeof(double) * 3 + C * C * sizeof(double) * 2);
  });

  // The table from the regions, in order.
  std::size_t nnz = 0, low_rank = 0, stored_bytes = 0, full_eigen = 0, quantized = 0;
  double err = 0.0, rank_sum = 0.0;
  bool any_compressed = false;
  for (const RegionOut& g : stored) {
    nnz += g.nnz;
    full_eigen += g.full_eigen;
    err = std::max(err, g.error_l1);
    stored_bytes += g.floats.size() * sizeof(float) + g.columns.size() * sizeof(std::int32_t) +
                    g.q16.size() * sizeof(std::int16_t);
    quantized += g.quantized;
    if (g.rank >= 0) {
      any_compressed = true;
      ++low_rank;
      rank_sum += g.rank;
    }
  }
  if (!any_compressed) table.affine_fit.clear();  // no region gained from it: the exact table
  if (any_compressed) {
    // Compressed: every region as it is, CSR regions back to dense rows (a region is CSR only
    // when its exact rows are few; it then keeps the dense rows of the compressed layout).
    table.dense = false;
    table.region_rank.reserve(regions);
    table.region_offsets.reserve(regions + 1);
    table.region_offsets.push_back(0);
    std::size_t floats = 0;
    std::size_t int16s = 0;
    for (std::size_t j = 0; j < regions; ++j) {
      const std::size_t n = std::min(CageTable::kRegionRows, B - j * CageTable::kRegionRows);
      floats += CageRegionFloats(n, stored[j].rank, C, stored[j].quantized);
      int16s += CageRegionQuantized(n, stored[j].rank, C, stored[j].quantized);
    }
    table.weights.reserve(floats);
    table.quantized.reserve(int16s);
    table.region_quantized.reserve(regions);
    table.region_quantized_offsets.reserve(regions + 1);
    table.region_quantized_offsets.push_back(0);
    for (std::size_t j = 0; j < regions; ++j) {
      RegionOut& g = stored[j];
      const std::size_t n = std::min(CageTable::kRegionRows, B - j * CageTable::kRegionRows);
      if (g.csr) {
        const std::size_t base = table.weights.size();
        table.weights.resize(base + CageRegionFloats(n, -1, C), 0.0f);
        std::size_t e = 0;
        for (std::size_t l = 0; l < n; ++l)
          for (std::int32_t m = 0; m < g.row_nnz[l]; ++m, ++e)
            table.weights[base + (l / 4) * 4 * C + 4 * static_cast<std::size_t>(g.columns[e]) + l % 4] = g.floats[e];
      } else {
        table.weights.insert(table.weights.end(), g.floats.begin(), g.floats.end());
      }
      table.region_rank.push_back(g.rank);
      table.region_offsets.push_back(table.weights.size());
      table.region_quantized.push_back(g.quantized ? 1 : 0);
      table.quantized.insert(table.quantized.end(), g.q16.begin(), g.q16.end());
      table.region_quantized_offsets.push_back(table.quantized.size());
      std::vector<std::int16_t>().swap(g.q16);
      std::vector<float>().swap(g.floats);
      std::vector<std::int32_t>().swap(g.columns);
    }
  } else if (B * C > 0 && static_cast<double>(nnz) <= options.csr_fill * static_cast<double>(B * C)) {
    // CSR when the nonzeros are few: 8 bytes each (weight + column) against 4 per dense entry.
    table.dense = false;
    table.row_offsets.reserve(B + 1);
    table.columns.reserve(nnz);
    table.weights.reserve(nnz);
    table.row_offsets.push_back(0);
    for (std::size_t j = 0; j < regions; ++j) {
      RegionOut& g = stored[j];
      const std::size_t n = std::min(CageTable::kRegionRows, B - j * CageTable::kRegionRows);
      std::size_t e = 0;
      for (std::size_t l = 0; l < n; ++l) {
        if (g.csr) {
          for (std::int32_t m = 0; m < g.row_nnz[l]; ++m, ++e) {
            table.columns.push_back(g.columns[e]);
            table.weights.push_back(g.floats[e]);
          }
        } else {
          for (std::size_t k = 0; k < C; ++k) {
            const float v = g.floats[(l / 4) * 4 * C + 4 * k + l % 4];
            if (v == 0.0f) continue;
            table.columns.push_back(static_cast<std::int32_t>(k));
            table.weights.push_back(v);
          }
        }
        table.row_offsets.push_back(static_cast<std::int32_t>(table.columns.size()));
      }
      std::vector<float>().swap(g.floats);
      std::vector<std::int32_t>().swap(g.columns);
    }
  } else {
    // Dense: the regions' blocks of 4 rows are the table's (kRegionRows is a multiple of 4).
    table.weights.assign(table.padded_point_count() * C, 0.0f);
    for (std::size_t j = 0; j < regions; ++j) {
      RegionOut& g = stored[j];
      const std::size_t first = j * CageTable::kRegionRows, n = std::min(CageTable::kRegionRows, B - first);
      float* dst = table.weights.data() + first * C;
      if (g.csr) {
        std::size_t e = 0;
        for (std::size_t l = 0; l < n; ++l)
          for (std::int32_t m = 0; m < g.row_nnz[l]; ++m, ++e)
            dst[(l / 4) * 4 * C + 4 * static_cast<std::size_t>(g.columns[e]) + l % 4] = g.floats[e];
      } else {
        std::copy(g.floats.begin(), g.floats.end(), dst);
      }
      std::vector<float>().swap(g.floats);
      std::vector<std::int32_t>().swap(g.columns);
    }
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
    summary->nonzeros = nnz;  // nonzero weights (a dense table also stores its zeros; compressed: its floats)
    summary->dense = table.dense;
    summary->prune_l1_max = total.prune_l1;
    summary->table_bytes = table.bytes();
    // Per thread: one region's rows and its factorisation; then the regions as bound until the
    // table is assembled.
    summary->scratch_bytes = scratch_bytes * static_cast<std::size_t>(runner.thread_count()) + stored_bytes;
    summary->compressed = table.compressed();
    summary->cage_size = mesh.scale;
    summary->tolerance = options.tolerance;
    summary->weight_error_l1_max = err;
    summary->regions = regions;
    summary->regions_low_rank = low_rank;
    summary->regions_full_eigen = full_eigen;
    summary->regions_quantized = quantized;
    summary->mean_rank = low_rank ? rank_sum / static_cast<double>(low_rank) : 0.0;
    summary->mvc_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  return table;
}

}  // namespace exo::core
