#include "render/camera.h"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace exo::viewer {

namespace {
constexpr float kPi = 3.14159265358979f;
}

std::optional<ViewPreset> ParseViewPreset(const char* name) {
  if (!std::strcmp(name, "front")) return ViewPreset::kFront;
  if (!std::strcmp(name, "side")) return ViewPreset::kSide;
  if (!std::strcmp(name, "top")) return ViewPreset::kTop;
  if (!std::strcmp(name, "three-quarter")) return ViewPreset::kThreeQuarter;
  return std::nullopt;
}

Eigen::Vector3f OrbitCamera::Backward() const {
  return {std::cos(pitch) * std::sin(yaw), std::sin(pitch), std::cos(pitch) * std::cos(yaw)};
}
Eigen::Vector3f OrbitCamera::Right() const { return {std::cos(yaw), 0.0f, -std::sin(yaw)}; }
Eigen::Vector3f OrbitCamera::Up() const { return Backward().cross(Right()); }

Eigen::Matrix4f OrbitCamera::ViewFromWorld() const {
  // Rows of the rotation: the camera's right, up and backward axes in world coordinates.
  Eigen::Matrix3f view_from_world_rot;
  view_from_world_rot.row(0) = Right();
  view_from_world_rot.row(1) = Up();
  view_from_world_rot.row(2) = Backward();
  Eigen::Matrix4f m = Eigen::Matrix4f::Identity();
  m.topLeftCorner<3, 3>() = view_from_world_rot;
  m.topRightCorner<3, 1>() = -view_from_world_rot * Eye();
  return m;
}

Eigen::Matrix4f OrbitCamera::ClipFromView(float aspect) const {
  const float r = std::max(scene_radius, 1e-3f);
  const float n = std::max(distance - 4.0f * r, std::max(distance, r) * 1e-3f);
  const float f = distance + 8.0f * r;
  const float t = 1.0f / std::tan(0.5f * fov_y);
  Eigen::Matrix4f p = Eigen::Matrix4f::Zero();
  p(0, 0) = t / aspect;
  p(1, 1) = t;
  p(2, 2) = -(f + n) / (f - n);
  p(2, 3) = -2.0f * f * n / (f - n);
  p(3, 2) = -1.0f;
  return p;
}

void OrbitCamera::Orbit(float dx_px, float dy_px) {
  yaw -= 0.008f * dx_px;
  pitch = std::clamp(pitch + 0.008f * dy_px, -0.5f * kPi, 0.5f * kPi);
}

void OrbitCamera::Pan(float dx_px, float dy_px, float viewport_height) {
  const float metres_per_px = 2.0f * distance * std::tan(0.5f * fov_y) / std::max(viewport_height, 1.0f);
  target += metres_per_px * (-dx_px * Right() + dy_px * Up());
}

void OrbitCamera::Dolly(float steps) { distance = std::max(distance * std::pow(0.88f, steps), 1e-3f); }

void OrbitCamera::Frame(const Eigen::Vector3f& center, float radius) {
  target = center;
  scene_radius = std::max(radius, 1e-3f);
  distance = 1.1f * scene_radius / std::sin(0.5f * fov_y);
}

void OrbitCamera::SetView(ViewPreset view) {
  switch (view) {
    case ViewPreset::kFront: yaw = 0.0f; pitch = 0.0f; break;
    case ViewPreset::kSide: yaw = 0.5f * kPi; pitch = 0.0f; break;
    case ViewPreset::kTop: yaw = 0.0f; pitch = 0.5f * kPi; break;
    case ViewPreset::kThreeQuarter: yaw = 35.0f * kPi / 180.0f; pitch = 20.0f * kPi / 180.0f; break;
  }
}

std::optional<ScreenPoint> ProjectToScreen(const Eigen::Matrix4f& clip_from_world, const Eigen::Vector3f& p,
                                           int width, int height) {
  const Eigen::Vector4f c = clip_from_world * p.homogeneous();
  if (c.w() <= 1e-9f) return std::nullopt;
  const Eigen::Vector3f ndc = c.head<3>() / c.w();
  return ScreenPoint{{(ndc.x() * 0.5f + 0.5f) * static_cast<float>(width),
                      (0.5f - ndc.y() * 0.5f) * static_cast<float>(height)},
                     ndc.z() * 0.5f + 0.5f};
}

Eigen::Vector3f UnprojectFromScreen(const Eigen::Matrix4f& clip_from_world, const Eigen::Vector2f& pixel,
                                    float depth, int width, int height) {
  const Eigen::Vector4f ndc(2.0f * pixel.x() / static_cast<float>(width) - 1.0f,
                            1.0f - 2.0f * pixel.y() / static_cast<float>(height), 2.0f * depth - 1.0f, 1.0f);
  const Eigen::Vector4f w = clip_from_world.inverse() * ndc;
  return w.head<3>() / w.w();
}

}  // namespace exo::viewer
