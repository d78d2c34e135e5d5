#include "exo/core/warp.h"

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

bool WarpJob::Validate() const {
  if (!table) return false;
  if (out_positions.size() != in_positions.size()) return false;
  if (displacements.size() != static_cast<std::size_t>(table->seed_count)) return false;
  if (first_vertex + in_positions.size() > table->vertex_count()) return false;
  return true;
}

WarpJob WarpJob::Slice(std::size_t b, std::size_t e) const {
  WarpJob j = *this;
  j.in_positions = in_positions.subspan(b, e - b);
  j.out_positions = out_positions.subspan(b, e - b);
  j.first_vertex = first_vertex + b;
  return j;
}

bool WarpJob::Run() const {
  if (!Validate()) return false;
  const std::int32_t* offsets = table->offsets.data() + first_vertex;
  const std::int32_t* seeds = table->seeds.data();
  const float* weights = table->weights.data();
  for (std::size_t i = 0; i < in_positions.size(); ++i) {
    Vec3f p = in_positions[i];
    for (std::int32_t e = offsets[i]; e < offsets[i + 1]; ++e) p += weights[e] * displacements[seeds[e]];
    out_positions[i] = p;
  }
  return true;
}

}  // namespace exo::core
