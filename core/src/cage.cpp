#include "exo/core/cage.h"

#include <cmath>

namespace exo::core {

std::size_t CageTable::bytes() const {
  return rest_cage_points.size() * sizeof(Vec3f) + rest_points.size() * sizeof(Vec3f) +
         weights.size() * sizeof(float) + (row_offsets.size() + columns.size()) * sizeof(std::int32_t);
}

bool CageTable::IsValid(std::string* error) const {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  const std::size_t B = point_count(), C = cage_point_count();
  if (dense) {
    if (weights.size() != B * C) return fail("dense weights must be #B·#C");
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

bool CageJob::Validate() const {
  if (!table) return false;
  const CageTable& t = *table;
  const std::size_t B = t.point_count(), C = t.cage_point_count();
  if (cage_points.size() != C) return false;
  if (first > B || out_positions.size() > B - first) return false;
  if (t.dense) return t.weights.size() == B * C;
  return t.row_offsets.size() == B + 1 && t.columns.size() == t.weights.size();
}

CageJob CageJob::Slice(std::size_t b, std::size_t e) const {
  CageJob j = *this;
  j.out_positions = out_positions.subspan(b, e - b);
  j.first = first + b;
  return j;
}

bool CageJob::Run() const {
  if (!Validate()) return false;
  const CageTable& t = *table;
  const std::size_t C = t.cage_point_count();
  const Vec3f* rest = t.rest_cage_points.data();
  const Vec3f* moved = cage_points.data();
  for (std::size_t i = 0; i < out_positions.size(); ++i) {
    const std::size_t row = first + i;
    // Three scalar accumulators: the compiler keeps them in registers and the order of the sum is
    // fixed, so every split of the range gives the same bits.
    float x = 0.0f, y = 0.0f, z = 0.0f;
    if (t.dense) {
      const float* w = t.weights.data() + row * C;
      for (std::size_t k = 0; k < C; ++k) {
        x += w[k] * (moved[k].x() - rest[k].x());
        y += w[k] * (moved[k].y() - rest[k].y());
        z += w[k] * (moved[k].z() - rest[k].z());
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
    const Vec3f& r = t.rest_points[row];
    out_positions[i] = Vec3f(r.x() + x, r.y() + y, r.z() + z);
  }
  return true;
}

}  // namespace exo::core
