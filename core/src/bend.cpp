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

bool BendJob::Validate() const {
  if (!params || !params->IsValid(nullptr)) return false;
  if (out_positions.size() != in_positions.size()) return false;
  if (!in_normals.empty() || !out_normals.empty())
    if (in_normals.size() != in_positions.size() || out_normals.size() != in_positions.size()) return false;
  return true;
}

BendJob BendJob::Slice(std::size_t b, std::size_t e) const {
  BendJob j = *this;
  j.in_positions = in_positions.subspan(b, e - b);
  j.out_positions = out_positions.subspan(b, e - b);
  if (!in_normals.empty()) {
    j.in_normals = in_normals.subspan(b, e - b);
    j.out_normals = out_normals.subspan(b, e - b);
  }
  return j;
}

bool BendJob::Run() const {
  if (!Validate()) return false;
  const BendParams& p = *params;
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
