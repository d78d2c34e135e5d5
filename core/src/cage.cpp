#include "exo/core/cage.h"

#include <cmath>

#include "exo/core/job.h"

namespace exo::core {

std::size_t CageTable::bytes() const {
  return rest_cage_points.size() * sizeof(Vec3f) + rest_points.size() * sizeof(Vec3f) +
         weights.size() * sizeof(float) + (row_offsets.size() + columns.size()) * sizeof(std::int32_t);
}

float CageTable::Weight(std::size_t i, std::size_t k) const {
  if (dense) return weights[DenseIndex(i, k)];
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
  if (dense) {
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
  if (t.dense && t.weights.size() != t.padded_point_count() * C)
    return Fail(reason, "table: dense weights must be padded #B·#C");
  if (!t.dense && (t.row_offsets.size() != B + 1 || t.columns.size() != t.weights.size()))
    return Fail(reason, "table: CSR arrays disagree in length");
  if (cage_points.size() != C) return Fail(reason, "cage_points: size must be the table's #C");
  if (out_positions.size() != B) return Fail(reason, "out_positions: size must be the table's #B");
  if (!JobRangeIsValid(begin, end, B)) return Fail(reason, "begin, end: not a range of [0, size()]");
  if (!out_positions.stride_is_valid()) return Fail(reason, "out_positions: stride below 12 bytes or not a multiple of 4");
  return true;
}

namespace {

// Rows [first, end) of the job into `out` (a packed std::span or a StridedSpan, indexed by row).
template <class Out>
void CageRows(const CageTable& t, const Vec3f* moved, std::size_t first, std::size_t end, const Out& out) {
  const std::size_t C = t.cage_point_count();
  const Vec3f* rest = t.rest_cage_points.data();
  // Every row is summed over k = 0..#C−1 in order with separate multiplies and adds, whether it
  // runs in a block of four (one vector lane per row) or alone, so any split gives the same bits.
  std::size_t row = first;
  while (row < end) {
    const Vec3f* r = t.rest_points.data() + row;
    if (t.dense && row % CageTable::kRowBlock == 0 && row + CageTable::kRowBlock <= end) {
      const float* w = t.weights.data() + t.DenseIndex(row, 0);
      float x[4] = {0, 0, 0, 0}, y[4] = {0, 0, 0, 0}, z[4] = {0, 0, 0, 0};
      for (std::size_t k = 0; k < C; ++k) {
        const float dx = moved[k].x() - rest[k].x(), dy = moved[k].y() - rest[k].y(), dz = moved[k].z() - rest[k].z();
        for (int j = 0; j < 4; ++j) {
          x[j] += w[4 * k + static_cast<std::size_t>(j)] * dx;
          y[j] += w[4 * k + static_cast<std::size_t>(j)] * dy;
          z[j] += w[4 * k + static_cast<std::size_t>(j)] * dz;
        }
      }
      for (std::size_t j = 0; j < 4; ++j) out[row + j] = Vec3f(r[j].x() + x[j], r[j].y() + y[j], r[j].z() + z[j]);
      row += CageTable::kRowBlock;
      continue;
    }
    float x = 0.0f, y = 0.0f, z = 0.0f;
    if (t.dense) {
      const float* w = t.weights.data() + t.DenseIndex(row, 0);
      for (std::size_t k = 0; k < C; ++k) {
        x += w[4 * k] * (moved[k].x() - rest[k].x());
        y += w[4 * k] * (moved[k].y() - rest[k].y());
        z += w[4 * k] * (moved[k].z() - rest[k].z());
      }
    } else {
      const std::int32_t b = t.row_offsets[row], e = t.row_offsets[row + 1];
      for (std::int32_t n = b; n < e; ++n) {
        const float w = t.weights[static_cast<std::size_t>(n)];
        const std::size_t k = static_cast<std::size_t>(t.columns[static_cast<std::size_t>(n)]);
        x += w * (moved[k].x() - rest[k].x());
        y += w * (moved[k].y() - rest[k].y());
        z += w * (moved[k].z() - rest[k].z());
      }
    }
    out[row] = Vec3f(r->x() + x, r->y() + y, r->z() + z);
    ++row;
  }
}

}  // namespace

bool CageJob::Run() const {
  if (!Validate()) return false;
  const ResolvedRange r = ResolveJobRange(begin, end, size());
  if (out_positions.packed()) CageRows(*table, cage_points.data(), r.begin, r.end, out_positions.as_span());
  else CageRows(*table, cage_points.data(), r.begin, r.end, out_positions);
  return true;
}

}  // namespace exo::core
