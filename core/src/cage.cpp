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
         affine_fit.size() * sizeof(float) + region_quantized.size() * sizeof(std::uint8_t) +
         region_quantized_offsets.size() * sizeof(std::uint64_t) + quantized.size() * sizeof(std::int16_t);
}

Vec3f CageTable::AffineOrigin() const {
  float x = 0.0f, y = 0.0f, z = 0.0f;
  for (const Vec3f& p : rest_cage_points) {
    x += p.x();
    y += p.y();
    z += p.z();
  }
  const float n = static_cast<float>(rest_cage_points.size() ? rest_cage_points.size() : 1);
  return Vec3f(x / n, y / n, z / n);
}

namespace {

// Rows of region j: [first, end) and its floats of the compressed layout.
struct Region {
  std::size_t first = 0, rows = 0;
  int rank = -1;
  std::size_t offset = 0, size = 0;
  bool quantized = false;
  std::size_t qoffset = 0, qsize = 0;  // into CageTable::quantized
};

std::size_t RoundUp(std::size_t n, std::size_t m) { return (n + m - 1) / m * m; }

// Floats of a region of `rows` rows and rank r (−1: exact dense rows).
std::size_t RegionFloats(std::size_t rows, int rank, std::size_t C, bool quantized) {
  if (rank < 0) return RoundUp(rows, CageTable::kRowBlock) * C;
  const std::size_t r = static_cast<std::size_t>(rank);
  if (quantized) return r;
  return C * r + RoundUp(rows, CageTable::kLaneRows) * (r + 4);
}

std::size_t RegionQuantized(std::size_t rows, int rank, std::size_t C, bool quantized) {
  if (!quantized || rank < 0) return 0;
  const std::size_t r = static_cast<std::size_t>(rank);
  return C * RoundUp(r, 8) + RoundUp(rows, CageTable::kQuantRows) * r;
}

Region RegionOf(const CageTable& t, std::size_t j) {
  Region g;
  g.first = j * CageTable::kRegionRows;
  g.rows = std::min(CageTable::kRegionRows, t.point_count() - g.first);
  g.rank = t.region_rank[j];
  g.offset = static_cast<std::size_t>(t.region_offsets[j]);
  g.size = static_cast<std::size_t>(t.region_offsets[j + 1] - t.region_offsets[j]);
  g.quantized = t.region_quantized[j] != 0;
  g.qoffset = static_cast<std::size_t>(t.region_quantized_offsets[j]);
  g.qsize = static_cast<std::size_t>(t.region_quantized_offsets[j + 1] - t.region_quantized_offsets[j]);
  return g;
}

// The shape checks IsValid and CageJob::Validate share: the arrays' lengths, then each region of
// [jb, je) (IsValid: all of them; a job: those its rows fall in, O(rows / kRegionRows)); null
// when they pass.
const char* CompressedShapeError(const CageTable& t, std::size_t jb, std::size_t je, std::size_t* region = nullptr) {
  const std::size_t B = t.point_count(), C = t.cage_point_count(), R = t.region_count();
  if (t.region_rank.size() != R || t.region_offsets.size() != R + 1 || t.region_offsets.front() != 0)
    return "compressed table: #regions ranks and #regions+1 offsets from 0 expected";
  if (t.region_quantized.size() != R || t.region_quantized_offsets.size() != R + 1 ||
      t.region_quantized_offsets.front() != 0)
    return "compressed table: #regions encodings and #regions+1 int16 offsets from 0 expected";
  if (t.affine_fit.size() != 4 * C) return "compressed table: affine fit must be 4·#C";
  for (std::size_t j = jb; j < je && j < R; ++j) {
    if (region) *region = j;
    const int rank = t.region_rank[j];
    if (rank < -1 || rank > CageTable::kMaxRank) return "compressed table: region rank out of range";
    const std::uint8_t q = t.region_quantized[j];
    if (q > 1 || (q == 1 && rank < 1)) return "compressed table: region encoding must be 0, or 1 with a rank of 1 or more";
    const std::size_t rows = std::min(CageTable::kRegionRows, B - j * CageTable::kRegionRows);
    if (t.region_offsets[j + 1] < t.region_offsets[j] ||
        t.region_offsets[j + 1] - t.region_offsets[j] != RegionFloats(rows, rank, C, q == 1))
      return "compressed table: a region's size disagrees with its rank";
    if (t.region_quantized_offsets[j + 1] < t.region_quantized_offsets[j] ||
        t.region_quantized_offsets[j + 1] - t.region_quantized_offsets[j] != RegionQuantized(rows, rank, C, q == 1))
      return "compressed table: a region's int16 size disagrees with its rank";
  }
  // The regions checked are monotone: their end within the arrays keeps them inside.
  const std::size_t last = std::min(je, R);
  if (t.region_offsets.back() != t.weights.size() || t.region_offsets[last] > t.weights.size())
    return "compressed table: offsets disagree with weights";
  if (t.region_quantized_offsets.back() != t.quantized.size() || t.region_quantized_offsets[last] > t.quantized.size())
    return "compressed table: int16 offsets disagree with the int16 values";
  return nullptr;
}

}  // namespace

std::size_t CageRegionFloats(std::size_t rows, int rank, std::size_t cage_points, bool quantized) {
  return RegionFloats(rows, rank, cage_points, quantized);
}

std::size_t CageRegionQuantized(std::size_t rows, int rank, std::size_t cage_points, bool quantized) {
  return RegionQuantized(rows, rank, cage_points, quantized);
}

void CageTable::RowWeights(std::size_t i, std::span<double> out) const {
  const std::size_t C = cage_point_count();
  if (!compressed() || region_quantized[i / kRegionRows] == 0) {
    for (std::size_t k = 0; k < C; ++k) out[k] = Weight(i, k);
    return;
  }
  const Region g = RegionOf(*this, i / kRegionRows);
  const std::size_t l = i - g.first, r = static_cast<std::size_t>(g.rank), r8 = RoundUp(r, 8);
  const float* s = weights.data() + g.offset;
  const std::int16_t* v = quantized.data() + g.qoffset;
  const std::int16_t* u = v + C * r8 + (l / kQuantRows) * kQuantRows * r + l % kQuantRows;
  const Vec3f o = AffineOrigin();
  // α = [1, r_i − o] less Σ_q c_q V̂_qᵀA, c_q = Û_iq s_q; then w = α·F + Σ_q c_q V̂_q.
  double a[4] = {1.0, static_cast<double>(rest_points[i].x()) - o.x(), static_cast<double>(rest_points[i].y()) - o.y(),
                 static_cast<double>(rest_points[i].z()) - o.z()};
  for (std::size_t k = 0; k < C; ++k) out[k] = 0.0;
  for (std::size_t q = 0; q < r; ++q) {
    const double c = static_cast<double>(u[kQuantRows * q]) * s[q];
    double t[4] = {0, 0, 0, 0};
    for (std::size_t k = 0; k < C; ++k) {
      const double vk = v[k * r8 + q];
      t[0] += vk;
      t[1] += vk * (static_cast<double>(rest_cage_points[k].x()) - o.x());
      t[2] += vk * (static_cast<double>(rest_cage_points[k].y()) - o.y());
      t[3] += vk * (static_cast<double>(rest_cage_points[k].z()) - o.z());
      out[k] += c * vk;
    }
    for (std::size_t m = 0; m < 4; ++m) a[m] -= c * t[m];
  }
  for (std::size_t k = 0; k < C; ++k)
    for (std::size_t m = 0; m < 4; ++m) out[k] += a[m] * affine_fit[m * C + k];
}

float CageTable::Weight(std::size_t i, std::size_t k) const {
  if (dense) return weights[DenseIndex(i, k)];
  if (compressed()) {
    const std::size_t C = cage_point_count();
    const Region g = RegionOf(*this, i / kRegionRows);
    if (g.quantized) {
      std::vector<double> row(C);
      RowWeights(i, row);
      return static_cast<float>(row[k]);
    }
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
    std::size_t region = 0;
    if (const char* why = CompressedShapeError(*this, 0, region_count(), &region)) {
      // Name the region at fault ("a region's …" → "region j …").
      const std::string text = why;
      const std::size_t at = text.find("a region's");
      if (at == std::string::npos) return fail(text);
      return fail(text.substr(0, at) + "region " + std::to_string(region) + text.substr(at + 10));
    }
    for (float w : affine_fit)
      if (!std::isfinite(w)) return fail("affine fit must be finite");
  } else if (!region_rank.empty() || !affine_fit.empty() || !region_quantized.empty() ||
             !region_quantized_offsets.empty() || !quantized.empty()) {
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
    // The regions the rows fall in (the kernel relies on their ranks and sizes): O(rows / kRegionRows).
    const ResolvedRange r = ResolveJobRange(begin, end, B);
    const std::size_t jb = r.begin / CageTable::kRegionRows, je = (r.end + CageTable::kRegionRows - 1) / CageTable::kRegionRows;
    if (const char* why = CompressedShapeError(t, jb, je)) return Fail(reason, why);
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

enum class Level { kPortable, kAvx2, kAvx512 };

// Cage points up to which CompressedRows keeps the int16 regions' residual d on the stack (beyond:
// each region computes it).
constexpr std::size_t kResidualStack = 1024;

// Dense rows [first, end) as DenseRows, the whole blocks of 4 rows among them through the AVX2 or
// AVX-512 build (cage_kernel.h: the same operations per row, the same bits) when `level` allows
// and the displacements fit on the stack.
template <class Out>
void DenseRowsAt(Level level, const float* w0, std::size_t C, const Vec3f* rest, const Vec3f* moved, const Vec3f* r0,
                 std::size_t first, std::size_t end, std::size_t offset, const Out& out) {
  constexpr std::size_t kB = CageTable::kRowBlock;
  const std::size_t lo = (first + kB - 1) / kB * kB, hi = end / kB * kB;
  if (level == Level::kPortable || C > kResidualStack || lo >= hi)
    return DenseRows(w0, C, rest, moved, r0, first, end, offset, out);
  float d[3 * kResidualStack];
  for (std::size_t k = 0; k < C; ++k) {
    d[3 * k] = moved[k].x() - rest[k].x();
    d[3 * k + 1] = moved[k].y() - rest[k].y();
    d[3 * k + 2] = moved[k].z() - rest[k].z();
  }
  DenseRows(w0, C, rest, moved, r0, first, lo, offset, out);
  cage_detail::DenseArgs a;
  a.w = w0;
  a.d = d;
  a.rest_points = reinterpret_cast<const float*>(r0);
  a.out = reinterpret_cast<unsigned char*>(&out[offset]);
  a.stride = OutStride(out);
  a.C = C;
  a.lo = lo;
  a.hi = hi;
  if (level == Level::kAvx512) cage_detail::DenseRowsAvx512(a);
  else cage_detail::DenseRowsAvx2(a);
  DenseRows(w0, C, rest, moved, r0, hi, end, offset, out);
}

// d_k = D_k − (M_0 + (P_k − o)·M_1..3), separate multiplies and adds.
void Residual(const Vec3f& moved, const Vec3f& rest, const float* M, const float* o, float* d) {
  const float px = rest.x() - o[0], py = rest.y() - o[1], pz = rest.z() - o[2];
  for (std::size_t c = 0; c < 3; ++c) {
    float fit = M[c];
    fit += px * M[3 + c];
    fit += py * M[6 + c];
    fit += pz * M[9 + c];
    d[c] = (moved[static_cast<Eigen::Index>(c)] - rest[static_cast<Eigen::Index>(c)]) - fit;
  }
}

// The part of a region's kernel arguments every compressed encoding shares.
template <class Out>
void FillRows(cage_detail::RegionRowsArgs& a, const CageTable& t, const Region& g, const Vec3f* moved, const float* M,
              std::size_t lo, std::size_t hi, const Out& out) {
  static_assert(sizeof(Vec3f) == 3 * sizeof(float));
  a.moved = reinterpret_cast<const float*>(moved);
  a.rest = reinterpret_cast<const float*>(t.rest_cage_points.data());
  a.affine = M;
  a.rest_points = reinterpret_cast<const float*>(t.rest_points.data() + g.first);
  a.out = reinterpret_cast<unsigned char*>(&out[g.first]);
  a.stride = OutStride(out);
  a.C = t.cage_point_count();
  a.R = static_cast<std::size_t>(g.rank);
  a.rows = g.rows;
  a.lo = lo;
  a.hi = hi;
}

// An int16 region's rows [lo, hi) (local): G_q = s_q·Σ_k V̂_kq d'_k with d'_k = D_k − (M_0 + (P_k − o)·M_1..3)
// (the displacements less their affine fit, summed over k in order), then
// x_l = r_l + ((M_0 + (r_l − o)·M_1..3) + Σ_q Û_lq G_q), the sum over q in order. The portable build
// with separate multiplies and adds; the AVX2 and AVX-512 builds (cage_kernel.h) with fused ones.
template <class Out>
void QuantizedRegion(const CageTable& t, const Region& g, const Vec3f* moved, const float* M, const float* o,
                     const float* residual, std::size_t lo, std::size_t hi, const Out& out, Level level) {
  const std::size_t C = t.cage_point_count(), R = static_cast<std::size_t>(g.rank), R8 = RoundUp(R, 8);
  const Vec3f* rest = t.rest_cage_points.data();
  const float* scales = t.weights.data() + g.offset;
  const std::int16_t* vq = t.quantized.data() + g.qoffset;
  const std::int16_t* uq = vq + C * R8;
  const Vec3f* r0 = t.rest_points.data() + g.first;
  if (level != Level::kPortable) {
    cage_detail::QuantRegionArgs a;
    FillRows(a, t, g, moved, M, lo, hi, out);
    a.vq = vq;
    a.uq = uq;
    a.scales = scales;
    a.origin = o;
    a.residual = residual;
    if (level == Level::kAvx512) cage_detail::QuantizedRegionAvx512(a);
    else cage_detail::QuantizedRegionAvx2(a);
    return;
  }
  float G[CageTable::kMaxRank][3];
  for (std::size_t q = 0; q < R; ++q) G[q][0] = G[q][1] = G[q][2] = 0.0f;
  for (std::size_t k = 0; k < C; ++k) {
    float dk[3];
    const float* d = residual ? residual + 3 * k : (Residual(moved[k], rest[k], M, o, dk), dk);
    const std::int16_t* v = vq + k * R8;
    for (std::size_t q = 0; q < R; ++q) {
      const float vv = static_cast<float>(v[q]);
      G[q][0] += vv * d[0];
      G[q][1] += vv * d[1];
      G[q][2] += vv * d[2];
    }
  }
  for (std::size_t q = 0; q < R; ++q)
    for (std::size_t c = 0; c < 3; ++c) G[q][c] *= scales[q];
  constexpr std::size_t kQ = CageTable::kQuantRows;
  for (std::size_t l = lo; l < hi; ++l) {
    const std::int16_t* u = uq + (l / kQ) * kQ * R + l % kQ;
    const Vec3f& r = r0[l];
    const float px = r.x() - o[0], py = r.y() - o[1], pz = r.z() - o[2];
    float x[3];
    for (std::size_t c = 0; c < 3; ++c) {
      float v = M[c];
      v += px * M[3 + c];
      v += py * M[6 + c];
      v += pz * M[9 + c];
      x[c] = v;
    }
    for (std::size_t q = 0; q < R; ++q) {
      const float uu = static_cast<float>(u[kQ * q]);
      x[0] += uu * G[q][0];
      x[1] += uu * G[q][1];
      x[2] += uu * G[q][2];
    }
    out[g.first + l] = Vec3f(r.x() + x[0], r.y() + x[1], r.z() + x[2]);
  }
}

// Compressed rows [first, end): per region, G = [F·D; Vᵀ·D] ((r + 4) by 3, on the stack), then
// x_i = r_i + c_i·G. G depends only on the region (its sums run over k in order), and each row's
// sum runs over q in order with separate multiplies and adds, in a block of kLaneRows or alone:
// any split gives the same bits.
template <class Out>
void CompressedRows(const CageTable& t, const Vec3f* moved, std::size_t first, std::size_t end, const Out& out,
                    Level level) {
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
  const Vec3f o = t.AffineOrigin();
  const float origin[3] = {o.x(), o.y(), o.z()};
  // The int16 regions' residual d, once for all of them (the same values a region would compute).
  float residual_stack[3 * kResidualStack];
  const float* residual = nullptr;
  if (C <= kResidualStack) {
    bool any = false;
    for (std::size_t j = first / CageTable::kRegionRows; j * CageTable::kRegionRows < end && !any; ++j)
      any = t.region_quantized[j] != 0;
    if (any) {
      for (std::size_t k = 0; k < C; ++k) Residual(moved[k], rest[k], &M[0][0], origin, residual_stack + 3 * k);
      residual = residual_stack;
    }
  }
  for (std::size_t j = first / CageTable::kRegionRows; j * CageTable::kRegionRows < end; ++j) {
    const Region g = RegionOf(t, j);
    const std::size_t lo = std::max(first, g.first) - g.first, hi = std::min(end, g.first + g.rows) - g.first;
    const float* w = t.weights.data() + g.offset;
    const Vec3f* r0 = t.rest_points.data() + g.first;
    if (g.rank < 0) {
      DenseRowsAt(level, w, C, rest, moved, r0, lo, hi, g.first, out);
      continue;
    }
    if (g.quantized) {
      QuantizedRegion(t, g, moved, &M[0][0], origin, residual, lo, hi, out, level);
      continue;
    }
    const std::size_t R = static_cast<std::size_t>(g.rank), Q = R + 4;
    if (level != Level::kPortable) {
      cage_detail::RegionArgs a;
      FillRows(a, t, g, moved, &M[0][0], lo, hi, out);
      a.vt = w;
      a.coeff = w + C * R;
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
void CageRows(const CageTable& t, const Vec3f* moved, std::size_t first, std::size_t end, const Out& out, Level level) {
  const std::size_t C = t.cage_point_count();
  const Vec3f* rest = t.rest_cage_points.data();
  if (t.compressed()) return CompressedRows(t, moved, first, end, out, level);
  if (t.dense) return DenseRowsAt(level, t.weights.data(), C, rest, moved, t.rest_points.data(), first, end, 0, out);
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
  Level level = Level::kPortable;
  if (EXO_AVX2_BUILD && kernel != CageKernel::kPortable && CpuHasAvx2Fma())
    level = EXO_AVX512_BUILD && kernel == CageKernel::kAuto && CpuHasAvx512() ? Level::kAvx512 : Level::kAvx2;
  if (out_positions.packed()) CageRows(*table, cage_points.data(), r.begin, r.end, out_positions.as_span(), level);
  else CageRows(*table, cage_points.data(), r.begin, r.end, out_positions, level);
  return true;
}

}  // namespace exo::core
