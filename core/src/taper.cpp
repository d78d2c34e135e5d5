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

bool TaperJob::Validate() const {
  if (!params || !params->IsValid(nullptr)) return false;
  if (out_positions.size() != in_positions.size()) return false;
  if (!in_normals.empty() || !out_normals.empty())
    if (in_normals.size() != in_positions.size() || out_normals.size() != in_positions.size()) return false;
  return true;
}

TaperJob TaperJob::Slice(std::size_t b, std::size_t e) const {
  TaperJob j = *this;
  j.in_positions = in_positions.subspan(b, e - b);
  j.out_positions = out_positions.subspan(b, e - b);
  if (!in_normals.empty()) {
    j.in_normals = in_normals.subspan(b, e - b);
    j.out_normals = out_normals.subspan(b, e - b);
  }
  return j;
}

bool TaperJob::Run() const {
  if (!Validate()) return false;
  const TaperParams& p = *params;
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
