#include "exo/core/taper.h"

#include <algorithm>
#include <cmath>

#include "exo/core/job.h"

namespace exo::core {

bool TaperParams::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (axis < 0 || axis > 2) return fail("axis must be x, y or z");
  if (!std::isfinite(z0) || !std::isfinite(z1) || !std::isfinite(s0) || !std::isfinite(s1))
    return fail("parameters must be finite");
  if (!(z1 != z0)) return fail("range has zero length");
  if (!frame.origin.allFinite() || !frame.axes.allFinite()) return fail("frame must be finite");
  return true;
}

Vec3f TaperParams::Map(const Vec3f& q, Eigen::Matrix3f* jacobian) const {
  const int b = (axis + 1) % 3, c = (axis + 2) % 3;
  const float t = (q[axis] - z0) / (z1 - z0);
  const float tc = std::clamp(t, 0.0f, 1.0f);
  const float s = s0 + (s1 - s0) * tc;
  Vec3f r = q;
  r[b] = s * q[b];
  r[c] = s * q[c];
  if (jacobian) {
    const float ds = (t > 0.0f && t < 1.0f) ? (s1 - s0) / (z1 - z0) : 0.0f;
    jacobian->setZero();
    (*jacobian)(axis, axis) = 1.0f;
    (*jacobian)(b, b) = s;
    (*jacobian)(c, c) = s;
    (*jacobian)(b, axis) = q[b] * ds;
    (*jacobian)(c, axis) = q[c] * ds;
  }
  return r;
}

template struct GlobalDeformationJob<TaperParams>;

}  // namespace exo::core
