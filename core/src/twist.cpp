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

bool TwistJob::Validate() const {
  if (!params || !params->IsValid(nullptr)) return false;
  if (out_positions.size() != in_positions.size()) return false;
  if (!in_normals.empty() || !out_normals.empty())
    if (in_normals.size() != in_positions.size() || out_normals.size() != in_positions.size()) return false;
  return true;
}

TwistJob TwistJob::Slice(std::size_t b, std::size_t e) const {
  TwistJob j = *this;
  j.in_positions = in_positions.subspan(b, e - b);
  j.out_positions = out_positions.subspan(b, e - b);
  if (!in_normals.empty()) {
    j.in_normals = in_normals.subspan(b, e - b);
    j.out_normals = out_normals.subspan(b, e - b);
  }
  return j;
}

bool TwistJob::Run() const {
  if (!Validate()) return false;
  const TwistParams& p = *params;
  const bool normals = !in_normals.empty();
  Eigen::Matrix3f J;
  for (std::size_t i = 0; i < in_positions.size(); ++i) {
    const Vec3f q = p.frame.LocalFromWorld(in_positions[i]);
    out_positions[i] = p.frame.WorldFromLocal(p.Map(q, normals ? &J : nullptr));
    if (normals)
      out_normals[i] = SafeNormalized(p.frame.WorldDir(Cofactor(J) * p.frame.LocalDir(in_normals[i])));
  }
  return true;
}

}  // namespace exo::core
