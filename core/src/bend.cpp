#include "exo/core/bend.h"

#include <algorithm>
#include <cmath>

#include "exo/core/job.h"

namespace exo::core {

bool BendParams::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (!std::isfinite(zmin) || !std::isfinite(zmax) || !std::isfinite(y0) || !std::isfinite(rate))
    return fail("parameters must be finite");
  if (!(zmax > zmin)) return fail("zmax must be greater than zmin (the bent range has no length)");
  if (rate == 0.0f) return fail("rate 0 collapses [zmin, zmax] onto zmin; use a nonzero rate");
  if (!frame.origin.allFinite() || !frame.axes.allFinite()) return fail("frame must be finite");
  return true;
}

Vec3f BendParams::Map(const Vec3f& q, Eigen::Matrix3f* jacobian) const {
  const float y = q.y(), z = q.z();
  if (jacobian) jacobian->setIdentity();
  if (z < zmin) return q;
  const float theta = rate * (std::min(z, zmax) - zmin);
  const float cs = std::cos(theta), sn = std::sin(theta);
  const float R = y0 - y;
  Vec3f r = q;
  if (z <= zmax) {
    r.y() = y0 - R * cs;
    r.z() = zmin + R * sn;
    if (jacobian) {
      (*jacobian)(1, 1) = cs;
      (*jacobian)(1, 2) = rate * R * sn;
      (*jacobian)(2, 1) = -sn;
      (*jacobian)(2, 2) = rate * R * cs;
    }
  } else {
    const float dz = z - zmax;
    r.y() = y0 - R * cs + dz * sn;
    r.z() = zmin + R * sn + dz * cs;
    if (jacobian) {
      (*jacobian)(1, 1) = cs;
      (*jacobian)(1, 2) = sn;
      (*jacobian)(2, 1) = -sn;
      (*jacobian)(2, 2) = cs;
    }
  }
  return r;
}

template struct GlobalDeformationJob<BendParams>;

}  // namespace exo::core
