#include "exo/core/polyline.h"

#include <cmath>

#include "exo/core/job.h"

namespace exo::core {

Eigen::Quaterniond MinimalRotation(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double d = a.dot(b);
  const Eigen::Vector3d c = a.cross(b);
  // q = (1 + a·b, a × b) normalised is the rotation by the angle between a and b about a × b.
  if (1.0 + d > 1e-12 || c.squaredNorm() > 1e-24) {
    Eigen::Quaterniond q(1.0 + d, c.x(), c.y(), c.z());
    return q.normalized();
  }
  // Opposite directions: a half turn about an axis perpendicular to a (the one from a's smallest
  // component, so the choice is deterministic).
  int k = 0;
  for (int i = 1; i < 3; ++i)
    if (std::abs(a[i]) < std::abs(a[k])) k = i;
  const Eigen::Vector3d axis = a.cross(Eigen::Vector3d::Unit(k)).normalized();
  return Eigen::Quaterniond(0.0, axis.x(), axis.y(), axis.z());
}

bool PolylineRotations(std::span<const Vec3f> rest, std::span<const Vec3f> deformed,
                       std::span<Eigen::Quaternionf> rotations) {
  if (rest.size() < 2 || deformed.size() != rest.size() || rotations.size() != rest.size() - 1) return false;
  for (std::size_t s = 0; s + 1 < rest.size(); ++s) {
    const Eigen::Vector3d a = (rest[s + 1] - rest[s]).cast<double>(), b = (deformed[s + 1] - deformed[s]).cast<double>();
    if (!(a.norm() > 0.0) || !(b.norm() > 0.0) || !a.allFinite() || !b.allFinite()) return false;
  }
  for (std::size_t s = 0; s + 1 < rest.size(); ++s) {
    const Eigen::Vector3d a = (rest[s + 1] - rest[s]).cast<double>(), b = (deformed[s + 1] - deformed[s]).cast<double>();
    rotations[s] = MinimalRotation(a.normalized(), b.normalized()).cast<float>();
  }
  return true;
}

std::size_t PolylineBinding::wedge_count() const {
  std::size_t n = 0;
  for (float w : wedge) n += w >= 0.0f;
  return n;
}

bool PolylineBinding::IsValid(std::string* error) const {
  auto fail = [&](const char* why) {
    if (error) *error = why;
    return false;
  };
  if (point_count < 2) return fail("a polyline needs at least 2 points");
  const std::size_t n = segments.size();
  if (t.size() != n || wedge.size() != n || offsets.size() != n) return fail("arrays disagree in size");
  for (std::size_t i = 0; i < n; ++i) {
    if (segments[i] < 0 || segments[i] >= point_count - 1) return fail("segment index out of range");
    if (wedge[i] >= 0.0f && (segments[i] + 2 >= point_count || wedge[i] > 1.0f))
      return fail("a wedge needs a following segment and a weight in [0, 1]");
  }
  return true;
}

bool PolylineJob::Validate(const char** reason) const {
  if (!binding) return Fail(reason, "binding: null");
  const PolylineBinding& B = *binding;
  if (B.point_count < 2) return Fail(reason, "binding: a polyline needs at least 2 points");
  const std::size_t n = B.vertex_count();
  if (B.t.size() != n || B.wedge.size() != n || B.offsets.size() != n)
    return Fail(reason, "binding: arrays disagree in size");
  if (deformed.size() != static_cast<std::size_t>(B.point_count))
    return Fail(reason, "deformed: size must be the binding's #P");
  if (rotations.size() != deformed.size() - 1) return Fail(reason, "rotations: size must be #P − 1");
  if (out_positions.size() != n) return Fail(reason, "out_positions: size must be the binding's #V");
  if (!JobRangeIsValid(begin, end, n)) return Fail(reason, "begin, end: not a range of [0, size()]");
  if (!out_positions.stride_is_valid()) return Fail(reason, "out_positions: stride below 12 bytes or not a multiple of 4");
  return true;
}

namespace {

template <class Out>
void PlaceVertices(const PolylineJob& job, std::size_t begin, std::size_t end, const Out& out) {
  const PolylineBinding& B = *job.binding;
  const std::span<const Vec3f> deformed = job.deformed;
  const std::span<const Eigen::Quaternionf> rotations = job.rotations;
  for (std::size_t i = begin; i < end; ++i) {
    const auto s = static_cast<std::size_t>(B.segments[i]);
    const float w = B.wedge[i];
    if (w < 0.0f) {
      const float t = B.t[i];
      out[i] = deformed[s] + t * (deformed[s + 1] - deformed[s]) + rotations[s] * B.offsets[i];
    } else {
      out[i] = deformed[s + 1] + rotations[s].slerp(w, rotations[s + 1]) * B.offsets[i];
    }
  }
}

}  // namespace

bool PolylineJob::Run() const {
  if (!Validate()) return false;
  const ResolvedRange r = ResolveJobRange(begin, end, size());
  if (out_positions.packed()) PlaceVertices(*this, r.begin, r.end, out_positions.as_span());
  else PlaceVertices(*this, r.begin, r.end, out_positions);
  return true;
}

}  // namespace exo::core
