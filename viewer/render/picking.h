// viewer/render/picking.h — picking points (joints, control points) in screen space.
//
// Points are projected with the view's clip_from_world; a click picks the nearest projected point
// within a radius in pixels (ties: the one nearer the eye); a box selects every point inside it.
#pragma once

#include <Eigen/Core>

#include <span>
#include <vector>

#include "exo/core/mesh.h"

namespace exo::viewer {

/// Index of the point of `points` (#P by 3, world) whose projection is nearest to `pixel` and at
/// most `radius_px` away, or -1.
int PickNearestPoint(std::span<const core::Vec3f> points, const Eigen::Matrix4f& clip_from_world, int width,
                     int height, const Eigen::Vector2f& pixel, float radius_px);

/// Indices of the points projecting inside the pixel box with corners a and b (any order).
std::vector<int> PointsInBox(std::span<const core::Vec3f> points, const Eigen::Matrix4f& clip_from_world,
                             int width, int height, const Eigen::Vector2f& a, const Eigen::Vector2f& b);

/// Index of the segment (pairs of points: #S by 2 by 3) nearest to `pixel` within `radius_px`, or -1.
int PickNearestSegment(std::span<const core::Vec3f> segment_ends, const Eigen::Matrix4f& clip_from_world,
                       int width, int height, const Eigen::Vector2f& pixel, float radius_px);

/// Index of the point nearest to the eye among those projecting within `radius_px` of `pixel`, or -1
/// (a point on the visible side of the skin, roughly: the skin is not depth-tested here).
int PickFrontPoint(std::span<const core::Vec3f> points, const Eigen::Matrix4f& clip_from_world, int width,
                   int height, const Eigen::Vector2f& pixel, float radius_px);

/// The world displacement of a drag by `delta_px` (x right, y down) of something at world point
/// `anchor`: in the view plane through the anchor (axis = -1), or along world axis 0, 1, 2 (the
/// component of the drag along the axis's projection on the screen).
Eigen::Vector3f WorldDragDelta(const Eigen::Matrix4f& clip_from_world, int width, int height,
                               const Eigen::Vector3f& anchor, const Eigen::Vector2f& delta_px, int axis);

}  // namespace exo::viewer
