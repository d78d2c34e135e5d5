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

}  // namespace exo::viewer
