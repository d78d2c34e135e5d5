#include "render/picking.h"

#include <algorithm>
#include <limits>

#include "render/camera.h"

namespace exo::viewer {

int PickNearestPoint(std::span<const core::Vec3f> points, const Eigen::Matrix4f& clip_from_world, int width,
                     int height, const Eigen::Vector2f& pixel, float radius_px) {
  int best = -1;
  float best_d2 = radius_px * radius_px, best_depth = std::numeric_limits<float>::infinity();
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto s = ProjectToScreen(clip_from_world, points[i], width, height);
    if (!s || s->depth < 0.0f || s->depth > 1.0f) continue;
    const float d2 = (s->pixel - pixel).squaredNorm();
    if (d2 < best_d2 - 1e-3f || (d2 <= best_d2 + 1e-3f && s->depth < best_depth)) {
      best = static_cast<int>(i);
      best_d2 = std::min(best_d2, d2);
      best_depth = s->depth;
    }
  }
  return best;
}

std::vector<int> PointsInBox(std::span<const core::Vec3f> points, const Eigen::Matrix4f& clip_from_world,
                             int width, int height, const Eigen::Vector2f& a, const Eigen::Vector2f& b) {
  const Eigen::Vector2f lo = a.cwiseMin(b), hi = a.cwiseMax(b);
  std::vector<int> out;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto s = ProjectToScreen(clip_from_world, points[i], width, height);
    if (!s || s->depth < 0.0f || s->depth > 1.0f) continue;
    if ((s->pixel.array() >= lo.array()).all() && (s->pixel.array() <= hi.array()).all())
      out.push_back(static_cast<int>(i));
  }
  return out;
}

int PickNearestSegment(std::span<const core::Vec3f> ends, const Eigen::Matrix4f& clip_from_world, int width,
                       int height, const Eigen::Vector2f& pixel, float radius_px) {
  int best = -1;
  float best_d = radius_px;
  for (std::size_t i = 0; i + 1 < ends.size(); i += 2) {
    const auto a = ProjectToScreen(clip_from_world, ends[i], width, height);
    const auto b = ProjectToScreen(clip_from_world, ends[i + 1], width, height);
    if (!a || !b) continue;
    const Eigen::Vector2f ab = b->pixel - a->pixel;
    const float len2 = ab.squaredNorm();
    const float t = len2 > 0.0f ? std::clamp((pixel - a->pixel).dot(ab) / len2, 0.0f, 1.0f) : 0.0f;
    const float d = (a->pixel + t * ab - pixel).norm();
    if (d < best_d) {
      best_d = d;
      best = static_cast<int>(i / 2);
    }
  }
  return best;
}

int PickFrontPoint(std::span<const core::Vec3f> points, const Eigen::Matrix4f& clip_from_world, int width,
                   int height, const Eigen::Vector2f& pixel, float radius_px) {
  int best = -1;
  float best_depth = std::numeric_limits<float>::infinity();
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto s = ProjectToScreen(clip_from_world, points[i], width, height);
    if (!s || s->depth < 0.0f || s->depth > 1.0f) continue;
    if ((s->pixel - pixel).squaredNorm() <= radius_px * radius_px && s->depth < best_depth) {
      best = static_cast<int>(i);
      best_depth = s->depth;
    }
  }
  return best;
}

Eigen::Vector3f WorldDragDelta(const Eigen::Matrix4f& clip_from_world, int width, int height,
                               const Eigen::Vector3f& anchor, const Eigen::Vector2f& delta_px, int axis) {
  const auto s = ProjectToScreen(clip_from_world, anchor, width, height);
  if (!s) return Eigen::Vector3f::Zero();
  if (axis < 0 || axis > 2)
    return UnprojectFromScreen(clip_from_world, s->pixel + delta_px, s->depth, width, height) - anchor;
  // Along an axis: L metres of it (as long as 100 pixels at the anchor) project to u pixels.
  const float metres_per_100px =
      (UnprojectFromScreen(clip_from_world, s->pixel + Eigen::Vector2f(100.0f, 0.0f), s->depth, width, height) - anchor).norm();
  const Eigen::Vector3f e = Eigen::Vector3f::Unit(axis);
  const auto s1 = ProjectToScreen(clip_from_world, anchor + metres_per_100px * e, width, height);
  if (!s1) return Eigen::Vector3f::Zero();
  const Eigen::Vector2f u = s1->pixel - s->pixel;
  if (u.squaredNorm() < 1e-6f) return Eigen::Vector3f::Zero();  // the axis points at the eye
  return e * (metres_per_100px * delta_px.dot(u) / u.squaredNorm());
}

}  // namespace exo::viewer
