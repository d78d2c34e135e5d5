#include "exo/core/twist.h"

#include <cmath>

#include "exo/core/job.h"

namespace exo::core {

bool TwistParams::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (axis < 0 || axis > 2) return fail("axis must be x, y or z");
  if (!std::isfinite(rate)) return fail("rate must be finite");
  if (!frame.origin.allFinite() || !frame.axes.allFinite()) return fail("frame must be finite");
  return true;
}

Vec3f TwistParams::Map(const Vec3f& q, Eigen::Matrix3f* jacobian) const {
  const int b = (axis + 1) % 3, c = (axis + 2) % 3;
  const float theta = rate * q[axis];
  const float cs = std::cos(theta), sn = std::sin(theta);
  Vec3f r = q;
  r[b] = q[b] * cs - q[c] * sn;
  r[c] = q[b] * sn + q[c] * cs;
  if (jacobian) {
    jacobian->setZero();
    (*jacobian)(b, b) = cs;
    (*jacobian)(b, c) = -sn;
    (*jacobian)(c, b) = sn;
    (*jacobian)(c, c) = cs;
    (*jacobian)(b, axis) = -rate * r[c];
    (*jacobian)(c, axis) = rate * r[b];
    (*jacobian)(axis, axis) = 1.0f;
  }
  return r;
}

template struct GlobalDeformationJob<TwistParams>;

}  // namespace exo::core
