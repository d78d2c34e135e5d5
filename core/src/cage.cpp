#include "exo/core/cage.h"

#include <cmath>

#include "cage_kernel.h"
#include "exo/core/cpu.h"
#include "exo/core/job.h"

namespace exo::core {

std::size_t CageTable::bytes() const {
  return rest_cage_points.size() * sizeof(Vec3f) + rest_points.size() * sizeof(Vec3f) +
         weights.size() * sizeof(float) + (row_offsets.size() + columns.size()) * sizeof(std::int32_t) +
         region_rank.size() * sizeof(std::int32_t) + region_offsets.size() * sizeof(std::uint64_t) +
         affine_fit.size() * sizeof(float);
}

namespace {

// Rows of region j: [first, end) and its floats of the compressed layout.
struct Region {
  std::size_t first = 0, rows = 0;
  int rank = -1;
  std::size_t offset = 0, size = 0;
};

std::size_t RoundUp(std::size_t n, std::size_t m) { return (n + m - 1) / m * m; }

// Floats of a region of `rows` rows and rank r (−1: exact dense rows).
std::size_t RegionFloats(std::size_t rows, int rank, std::size_t C) {
  if (rank < 0) return RoundUp(rows, CageTable::kRowBlock) * C;
  const std::size_t r = static_cast<std::size_t>(rank);
  return C * r + RoundUp(rows, CageTable::kLaneRows) * (r + 4);
}

Region RegionOf(const CageTable& t, std::size_t j) {
  Region g;
  g.first = j * CageTable::kRegionRows;
  g.rows = std::min(CageTable::kRegionRows, t.point_count() - g.first);
  g.rank = t.region_rank[j];
  g.offset = static_cast<std::size_t>(t.region_offsets[j]);
  g.size = static_cast<std::size_t>(t.region_offsets[j + 1] - t.region_offsets[j]);
  return g;
}

}  // namespace

std::size_t CageRegionFloats(std::size_t rows, int rank, std::size_t cage_points) {
  return RegionFloats(rows, rank, cage_points);
}

float CageTable::Weight(std::size_t i, std::size_t k) const {
  if (dense) return weights[DenseIndex(i, k)];
  if (compressed()) {
    const std::size_t C = cage_point_count();
    const Region g = RegionOf(*this, i / kRegionRows);
    const std::size_t l = i - g.first;
    const float* w = weights.data() + g.offset;
    if (g.rank < 0) return w[(l / kRowBlock) * kRowBlock * C + kRowBlock * k + l % kRowBlock];
    const std::size_t r = static_cast<std::size_t>(g.rank);
    const float* c = w + C * r + (l / kLaneRows) * kLaneRows * (r + 4) + l % kLaneRows;
    double v = 0.0;
    for (std::size_t q = 0; q < 4; ++q) v += static_cast<double>(c[kLaneRows * q]) * affine_fit[q * C + k];
    for (std::size_t q = 0; q < r; ++q) v += static_cast<double>(c[kLaneRows * (q + 4)]) * w[k * r + q];
    return static_cast<float>(v);
  }
  for (std::int32_t n = row_offsets[i]; n < row_offsets[i + 1]; ++n)
    if (static_cast<std::size_t>(columns[static_cast<std::size_t>(n)]) == k) return weights[static_cast<std::size_t>(n)];
  return 0.0f;
}

bool CageTable::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  const std::size_t B = point_count(), C = cage_point_count();
  if (compressed()) {
    if (dense || !row_offsets.empty() || !columns.empty()) return fail("compressed table with dense or CSR arrays");
    const std::size_t R = region_count();
    if (region_rank.size() != R || region_offsets.size() != R + 1 || region_offsets.front() != 0)
      return fail("compressed table: #regions ranks and #regions+1 offsets from 0 expected");
    if (affine_fit.size() != 4 * C) return fail("compressed table: affine fit must be 4·#C");
    for (std::size_t j = 0; j < R; ++j) {
      const int rank = region_rank[j];
      if (rank < -1 || rank > kMaxRank) return fail("compressed table: region rank out of range");
      const std::size_t rows = std::min(kRegionRows, B - j * kRegionRows);
      if (region_offsets[j + 1] < region_offsets[j] ||
          region_offsets[j + 1] - region_offsets[j] != RegionFloats(rows, rank, C))
        return fail("compressed table: region " + std::to_string(j) + " size disagrees with its rank");
    }
    if (region_offsets.back() != weights.size()) return fail("compressed table: offsets disagree with weights");
    for (float w : affine_fit)
      if (!std::isfinite(w)) return fail("affine fit must be finite");
  } else if (!region_rank.empty() || !affine_fit.empty()) {
    return fail("region arrays without region offsets");
  } else if (dense) {
    if (weights.size() != padded_point_count() * C) return fail("dense weights must be padded #B·#C");
    if (!row_offsets.empty() || !columns.empty()) return fail("dense table with CSR arrays");
  } else {
    if (row_offsets.size() != B + 1 || row_offsets.front() != 0) return fail("CSR row offsets must be #B+1 from 0");
    for (std::size_t i = 0; i < B; ++i)
      if (row_offsets[i + 1] < row_offsets[i]) return fail("CSR row offsets must not decrease");
    if (static_cast<std::size_t>(row_offsets.back()) != columns.size() || columns.size() != weights.size())
      return fail("CSR arrays disagree in length");
    for (std::int32_t c : columns)
      if (c < 0 || static_cast<std::size_t>(c) >= C) return fail("CSR column out of range");
  }
  for (float w : weights)
    if (!std::isfinite(w)) return fail("weights must be finite");
  for (const Vec3f& p : rest_points)
    if (!p.allFinite()) return fail("rest points must be finite");
  for (const Vec3f& p : rest_cage_points)
    if (!p.allFinite()) return fail("rest cage points must be finite");
  return true;
}

bool CageJob::Validate(const char** reason) const {
  if (!table) return Fail(reason, "table: null");
  const CageTable& t = *table;
  const std::size_t B = t.point_count(), C = t.cage_point_count();
  if (t.compressed()) {
    if (t.region_rank.size() != t.region_count() || t.region_offsets.size() != t.region_count() + 1 ||
        t.region_offsets.back() != t.weights.size() || t.affine_fit.size() != 4 * C)
      return Fail(reason, "table: compressed arrays disagree in length");
    // O(#B / kRegionRows): the kernel relies on every region's rank and size.
    for (std::size_t j = 0; j < t.region_count(); ++j) {
      const int rank = t.region_rank[j];
      const std::size_t rows = std::min(CageTable::kRegionRows, B - j * CageTable::kRegionRows);
      if (rank < -1 || rank > CageTable::kMaxRank || t.region_offsets[j + 1] < t.region_offsets[j] ||
          t.region_offsets[j + 1] - t.region_offsets[j] != RegionFloats(rows, rank, C))
        return Fail(reason, "table: a compressed region's size disagrees with its rank");
    }
  } else if (t.dense && t.weights.size() != t.padded_point_count() * C) {
    return Fail(reason, "table: dense weights must be padded #B·#C");
  } else if (!t.dense && (t.row_offsets.size() != B + 1 || t.columns.size() != t.weights.size())) {
    return Fail(reason, "table: CSR arrays disagree in length");
  }
  if (cage_points.size() != C) return Fail(reason, "cage_points: size must be the table's #C");
  if (out_positions.size() != B) return Fail(reason, "out_positions: size must be the table's #B");
  if (!JobRangeIsValid(begin, end, B)) return Fail(reason, "begin, end: not a range of [0, size()]");
  if (!out_positions.stride_is_valid()) return Fail(reason, "out_positions: stride below 12 bytes or not a multiple of 4");
  return true;
}

namespace {

// Dense rows [first, end) (indices local to `w`: row l's weight for cage point k at
// w[(l / 4)·4·#C + 4·k + l % 4]) into out[offset + l].
// Every row is summed over k = 0..#C−1 in order with separate multiplies and adds, whether it
// runs in a block of four (one vector lane per row) or alone, so any split gives the same bits.
template <class Out>
void DenseRows(const float* w0, std::size_t C, const Vec3f* rest, const Vec3f* moved, const Vec3f* r0,
               std::size_t first, std::size_t end, std::size_t offset, const Out& out) {
  constexpr std::size_t kB = CageTable::kRowBlock;
  std::size_t l = first;
  while (l < end) {
    const float* w = w0 + (l / kB) * kB * C + l % kB;
    const Vec3f* r = r0 + l;
    if (l % kB == 0 && l + kB <= end) {
      float x[4] = {0, 0, 0, 0}, y[4] = {0, 0, 0, 0}, z[4] = {0, 0, 0, 0};
      for (std::size_t k = 0; k < C; ++k) {
        const float dx = moved[k].x() - rest[k].x(), dy = moved[k].y() - rest[k].y(), dz = moved[k].z() - rest[k].z();
        for (int j = 0; j < 4; ++j) {
          x[j] += w[4 * k + static_cast<std::size_t>(j)] * dx;
          y[j] += w[4 * k + static_cast<std::size_t>(j)] * dy;
          z[j] += w[4 * k + static_cast<std::size_t>(j)] * dz;
        }
      }
      for (std::size_t j = 0; j < 4; ++j) out[offset + l + j] = Vec3f(r[j].x() + x[j], r[j].y() + y[j], r[j].z() + z[j]);
      l += kB;
      continue;
    }
    float x = 0.0f, y = 0.0f, z = 0.0f;
    for (std::size_t k = 0; k < C; ++k) {
      x += w[4 * k] * (moved[k].x() - rest[k].x());
      y += w[4 * k] * (moved[k].y() - rest[k].y());
      z += w[4 * k] * (moved[k].z() - rest[k].z());
    }
    out[offset + l] = Vec3f(r->x() + x, r->y() + y, r->z() + z);
    ++l;
  }
}

// Bytes from one output to the next.
std::size_t OutStride(const std::span<Vec3f>&) { return sizeof(Vec3f); }
std::size_t OutStride(const StridedSpan<Vec3f>& s) { return s.stride(); }

// Compressed rows [first, end): per region, G = [F·D; Vᵀ·D] ((r + 4) by 3, on the stack), then
// x_i = r_i + c_i·G. G depends only on the region (its sums run over k in order), and each row's
// sum runs over q in order with separate multiplies and adds, in a block of kLaneRows or alone:
// any split gives the same bits.
template <class Out>
void CompressedRows(const CageTable& t, const Vec3f* moved, std::size_t first, std::size_t end, const Out& out,
                    bool avx2) {
  const std::size_t C = t.cage_point_count();
  const Vec3f* rest = t.rest_cage_points.data();
  constexpr std::size_t kL = CageTable::kLaneRows;
  float G[CageTable::kMaxRank + 4][3];
  // The affine fit M = F·D (rows 0..3 of every region's G).
  float M[4][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  for (std::size_t k = 0; k < C; ++k) {
    const float d[3] = {moved[k].x() - rest[k].x(), moved[k].y() - rest[k].y(), moved[k].z() - rest[k].z()};
    for (std::size_t q = 0; q < 4; ++q)
      for (std::size_t c = 0; c < 3; ++c) M[q][c] += t.affine_fit[q * C + k] * d[c];
  }
  for (std::size_t j = first / CageTable::kRegionRows; j * CageTable::kRegionRows < end; ++j) {
    const Region g = RegionOf(t, j);
    const std::size_t lo = std::max(first, g.first) - g.first, hi = std::min(end, g.first + g.rows) - g.first;
    const float* w = t.weights.data() + g.offset;
    const Vec3f* r0 = t.rest_points.data() + g.first;
    if (g.rank < 0) {
      DenseRows(w, C, rest, moved, r0, lo, hi, g.first, out);
      continue;
    }
    const std::size_t R = static_cast<std::size_t>(g.rank), Q = R + 4;
    if (avx2) {
      static_assert(sizeof(Vec3f) == 3 * sizeof(float));
      cage_detail::RegionArgs a;
      a.vt = w;
      a.coeff = w + C * R;
      a.moved = moved->data();
      a.rest = rest->data();
      a.affine = &M[0][0];
      a.rest_points = r0->data();
      a.out = reinterpret_cast<unsigned char*>(&out[g.first]);
      a.stride = OutStride(out);
      a.C = C;
      a.R = R;
      a.rows = g.rows;
      a.lo = lo;
      a.hi = hi;
      cage_detail::CompressedRegionAvx2(a);
      continue;
    }
    for (std::size_t q = 0; q < 4; ++q)
      for (std::size_t c = 0; c < 3; ++c) G[q][c] = M[q][c];
    for (std::size_t q = 4; q < Q; ++q) G[q][0] = G[q][1] = G[q][2] = 0.0f;
    for (std::size_t k = 0; k < C; ++k) {
      const float dx = moved[k].x() - rest[k].x(), dy = moved[k].y() - rest[k].y(), dz = moved[k].z() - rest[k].z();
      const float* v = w + k * R;
      for (std::size_t q = 0; q < R; ++q) {
        G[q + 4][0] += v[q] * dx;
        G[q + 4][1] += v[q] * dy;
        G[q + 4][2] += v[q] * dz;
      }
    }
    const float* coeff = w + C * R;
    std::size_t l = lo;
    while (l < hi) {
      const float* c = coeff + (l / kL) * kL * Q + l % kL;
      const Vec3f* r = r0 + l;
      if (l % kL == 0 && l + kL <= hi) {
        float x[kL] = {}, y[kL] = {}, z[kL] = {};
        for (std::size_t q = 0; q < Q; ++q) {
          const float gx = G[q][0], gy = G[q][1], gz = G[q][2];
          for (std::size_t i = 0; i < kL; ++i) {
            x[i] += c[kL * q + i] * gx;
            y[i] += c[kL * q + i] * gy;
            z[i] += c[kL * q + i] * gz;
          }
        }
        for (std::size_t i = 0; i < kL; ++i)
          out[g.first + l + i] = Vec3f(r[i].x() + x[i], r[i].y() + y[i], r[i].z() + z[i]);
        l += kL;
        continue;
      }
      float x = 0.0f, y = 0.0f, z = 0.0f;
      for (std::size_t q = 0; q < Q; ++q) {
        x += c[kL * q] * G[q][0];
        y += c[kL * q] * G[q][1];
        z += c[kL * q] * G[q][2];
      }
      out[g.first + l] = Vec3f(r->x() + x, r->y() + y, r->z() + z);
      ++l;
    }
  }
}

// Rows [first, end) of the job into `out` (a packed std::span or a StridedSpan, indexed by row).
template <class Out>
void CageRows(const CageTable& t, const Vec3f* moved, std::size_t first, std::size_t end, const Out& out, bool avx2) {
  const std::size_t C = t.cage_point_count();
  const Vec3f* rest = t.rest_cage_points.data();
  if (t.compressed()) return CompressedRows(t, moved, first, end, out, avx2);
  if (t.dense) return DenseRows(t.weights.data(), C, rest, moved, t.rest_points.data(), first, end, 0, out);
  for (std::size_t row = first; row < end; ++row) {
    const Vec3f* r = t.rest_points.data() + row;
    float x = 0.0f, y = 0.0f, z = 0.0f;
    const std::int32_t b = t.row_offsets[row], e = t.row_offsets[row + 1];
    for (std::int32_t n = b; n < e; ++n) {
      const float w = t.weights[static_cast<std::size_t>(n)];
      const std::size_t k = static_cast<std::size_t>(t.columns[static_cast<std::size_t>(n)]);
      x += w * (moved[k].x() - rest[k].x());
      y += w * (moved[k].y() - rest[k].y());
      z += w * (moved[k].z() - rest[k].z());
    }
    out[row] = Vec3f(r->x() + x, r->y() + y, r->z() + z);
  }
}

}  // namespace

bool CageJob::Run() const {
  if (!Validate()) return false;
  const ResolvedRange r = ResolveJobRange(begin, end, size());
  const bool avx2 = EXO_AVX2_BUILD && kernel == CageKernel::kAuto && CpuHasAvx2Fma();
  if (out_positions.packed()) CageRows(*table, cage_points.data(), r.begin, r.end, out_positions.as_span(), avx2);
  else CageRows(*table, cage_points.data(), r.begin, r.end, out_positions, avx2);
  return true;
}

}  // namespace exo::core
