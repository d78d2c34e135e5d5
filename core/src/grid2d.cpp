#include "exo/core/grid2d.h"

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

bool Grid2dJob::Validate() const {
  if (!binding || binding->nu < 2 || binding->nv < 2) return false;
  if (deformed.size() != static_cast<std::size_t>(binding->nu) * static_cast<std::size_t>(binding->nv)) return false;
  if (out_positions.size() != in_positions.size()) return false;
  if (first_vertex + in_positions.size() > binding->vertex_count()) return false;
  return true;
}

Grid2dJob Grid2dJob::Slice(std::size_t b, std::size_t e) const {
  Grid2dJob j = *this;
  j.in_positions = in_positions.subspan(b, e - b);
  j.out_positions = out_positions.subspan(b, e - b);
  j.first_vertex = first_vertex + b;
  return j;
}

bool Grid2dJob::Run() const {
  if (!Validate()) return false;
  const int a = PlaneFirstAxis(binding->plane), b = PlaneSecondAxis(binding->plane);
  const std::int32_t nu = binding->nu, cells_u = nu - 1;
  const std::int32_t* cells = binding->cells.data() + first_vertex;
  const Vec2f* uv = binding->uv.data() + first_vertex;
  for (std::size_t k = 0; k < in_positions.size(); ++k) {
    Vec3f p = in_positions[k];
    const std::int32_t c = cells[k];
    if (c >= 0) {
      const std::int32_t i = c % cells_u, j = c / cells_u;
      const std::size_t i00 = static_cast<std::size_t>(i + nu * j);
      const Vec2f q = Bilinear(deformed[i00], deformed[i00 + 1], deformed[i00 + static_cast<std::size_t>(nu)],
                               deformed[i00 + static_cast<std::size_t>(nu) + 1], uv[k].x(), uv[k].y());
      p[a] = q.x();
      p[b] = q.y();
    }
    out_positions[k] = p;
  }
  return true;
}

}  // namespace exo::core
