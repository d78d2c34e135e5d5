#include "exo/core/grid2d.h"

#include "exo/core/job.h"

namespace exo::core {

std::size_t Grid2dBinding::inside_count() const {
  std::size_t n = 0;
  for (std::int32_t c : cells) n += c >= 0;
  return n;
}

bool Grid2dBinding::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (nu < 2 || nv < 2) return fail("a grid needs at least 2 by 2 points");
  if (uv.size() != cells.size()) return fail("cells and uv disagree in size");
  const std::int32_t cell_count = (nu - 1) * (nv - 1);
  for (std::int32_t c : cells)
    if (c < -1 || c >= cell_count) return fail("cell index out of range");
  return true;
}

bool Grid2dJob::Validate(const char** reason) const {
  if (!binding) return Fail(reason, "binding: null");
  const Grid2dBinding& B = *binding;
  if (B.nu < 2 || B.nv < 2) return Fail(reason, "binding: a grid needs at least 2 by 2 points");
  if (B.uv.size() != B.cells.size()) return Fail(reason, "binding: cells and uv differ in size");
  if (deformed.size() != static_cast<std::size_t>(B.nu) * static_cast<std::size_t>(B.nv))
    return Fail(reason, "deformed: size must be nu·nv");
  const std::size_t n = size();
  if (B.vertex_count() != n) return Fail(reason, "in_positions: size must be the binding's #V");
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
void PlaceInGrid(const Grid2dJob& job, std::size_t begin, std::size_t end, const In& in, const Out& out) {
  const Grid2dBinding& B = *job.binding;
  const int a = PlaneFirstAxis(B.plane), b = PlaneSecondAxis(B.plane);
  const std::int32_t nu = B.nu, cells_u = nu - 1;
  const std::int32_t* cells = B.cells.data();
  const Vec2f* uv = B.uv.data();
  const std::span<const Vec2f> deformed = job.deformed;
  for (std::size_t k = begin; k < end; ++k) {
    Vec3f p = in[k];
    const std::int32_t c = cells[k];
    if (c >= 0) {
      const std::int32_t i = c % cells_u, j = c / cells_u;
      const std::size_t i00 = static_cast<std::size_t>(i + nu * j);
      const Vec2f q = Bilinear(deformed[i00], deformed[i00 + 1], deformed[i00 + static_cast<std::size_t>(nu)],
                               deformed[i00 + static_cast<std::size_t>(nu) + 1], uv[k].x(), uv[k].y());
      p[a] = q.x();
      p[b] = q.y();
    }
    out[k] = p;
  }
}

}  // namespace

bool Grid2dJob::Run() const {
  if (!Validate()) return false;
  const ResolvedRange r = ResolveJobRange(begin, end, size());
  if (in_positions.packed() && out_positions.packed())
    PlaceInGrid(*this, r.begin, r.end, in_positions.as_span(), out_positions.as_span());
  else
    PlaceInGrid(*this, r.begin, r.end, in_positions, out_positions);
  return true;
}

}  // namespace exo::core
