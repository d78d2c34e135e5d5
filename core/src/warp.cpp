#include "exo/core/warp.h"

#include "exo/core/job.h"

namespace exo::core {

std::size_t WarpTable::affected_count() const {
  std::size_t n = 0;
  for (std::size_t j = 0; j + 1 < offsets.size(); ++j) n += offsets[j + 1] > offsets[j];
  return n;
}

bool WarpTable::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (seed_count < 0) return fail("negative seed count");
  if (offsets.empty() || offsets.front() != 0) return fail("offsets must start at 0");
  for (std::size_t j = 0; j + 1 < offsets.size(); ++j)
    if (offsets[j + 1] < offsets[j]) return fail("offsets must not decrease");
  if (static_cast<std::size_t>(offsets.back()) != seeds.size() || seeds.size() != weights.size())
    return fail("offsets, seeds and weights disagree in size");
  for (std::size_t e = 0; e < seeds.size(); ++e) {
    if (seeds[e] < 0 || seeds[e] >= seed_count) return fail("seed index out of range");
    if (!std::isfinite(weights[e])) return fail("weights must be finite");
  }
  return true;
}

bool WarpJob::Validate(const char** reason) const {
  if (!table) return Fail(reason, "table: null");
  const WarpTable& t = *table;
  const std::size_t n = size();
  if (t.offsets.empty()) return Fail(reason, "table: offsets must have #V + 1 entries");
  if (t.vertex_count() != n) return Fail(reason, "in_positions: size must be the table's #V");
  if (t.seeds.size() != t.weights.size()) return Fail(reason, "table: seeds and weights differ in size");
  if (displacements.size() != static_cast<std::size_t>(t.seed_count))
    return Fail(reason, "displacements: size must be the table's seed count");
  if (out_positions.size() != n) return Fail(reason, "out_positions: size differs from in_positions");
  if (!JobRangeIsValid(begin, end, n)) return Fail(reason, "begin, end: not a range of [0, size()]");
  if (!in_positions.stride_is_valid() || !out_positions.stride_is_valid())
    return Fail(reason, "in_positions, out_positions: stride below 12 bytes or not a multiple of 4");
  if (!SameOrDisjoint(out_positions, in_positions))
    return Fail(reason, "out_positions: overlaps in_positions without being it");
  return true;
}

namespace {

template <class In, class Out>
void WarpVertices(const WarpJob& job, std::size_t begin, std::size_t end, const In& in, const Out& out) {
  const std::int32_t* offsets = job.table->offsets.data();
  const std::int32_t* seeds = job.table->seeds.data();
  const float* weights = job.table->weights.data();
  const Vec3f* d = job.displacements.data();
  for (std::size_t i = begin; i < end; ++i) {
    Vec3f p = in[i];
    for (std::int32_t e = offsets[i]; e < offsets[i + 1]; ++e) p += weights[e] * d[seeds[e]];
    out[i] = p;
  }
}

}  // namespace

bool WarpJob::Run() const {
  if (!Validate()) return false;
  const ResolvedRange r = ResolveJobRange(begin, end, size());
  if (in_positions.packed() && out_positions.packed())
    WarpVertices(*this, r.begin, r.end, in_positions.as_span(), out_positions.as_span());
  else
    WarpVertices(*this, r.begin, r.end, in_positions, out_positions);
  return true;
}

}  // namespace exo::core
