// viewer/render/camera.h — the orbit (turntable) camera of the 3-D view, and screen projection.
//
// World space is glTF's: right-handed, +Y up, metres. The camera orbits `target` at `distance`,
// its direction from the target given by yaw (about +Y, 0 = on +Z, looking at the front of a glTF
// character) and pitch (elevation, ±90° = top/bottom). The right axis depends on yaw only, so the
// top view is not singular (Blender's turntable). Screen pixels have their origin at the top left.
#pragma once

#include <Eigen/Core>

#include <optional>

namespace exo::viewer {

enum class ViewPreset { kFront, kSide, kTop, kThreeQuarter };

/// Parses "front", "side", "top", "three-quarter".
std::optional<ViewPreset> ParseViewPreset(const char* name);

struct OrbitCamera {
  Eigen::Vector3f target = Eigen::Vector3f::Zero();
  float yaw = 0.0f;        ///< radians about +Y
  float pitch = 0.0f;      ///< radians, [-π/2, π/2]
  float distance = 3.0f;   ///< metres from target to eye
  float fov_y = 0.7854f;   ///< vertical field of view, radians (45°)
  float scene_radius = 1.0f;  ///< sets the near and far planes

  /// Unit vector from the target to the eye.
  Eigen::Vector3f Backward() const;
  Eigen::Vector3f Right() const;
  Eigen::Vector3f Up() const;
  Eigen::Vector3f Eye() const { return target + distance * Backward(); }

  /// 4 by 4 rigid map from world to view coordinates (camera looks along −z_view).
  Eigen::Matrix4f ViewFromWorld() const;
  /// 4 by 4 OpenGL perspective projection (clip from view) for width/height `aspect`.
  Eigen::Matrix4f ClipFromView(float aspect) const;
  Eigen::Matrix4f ClipFromWorld(float aspect) const { return ClipFromView(aspect) * ViewFromWorld(); }

  /// Mouse gestures, in pixels of a viewport `viewport_height` pixels high.
  void Orbit(float dx_px, float dy_px);
  void Pan(float dx_px, float dy_px, float viewport_height);
  /// steps > 0 moves closer (one wheel notch = one step).
  void Dolly(float steps);

  /// Places the target at `center` and the eye so that a sphere of `radius` fills the view.
  void Frame(const Eigen::Vector3f& center, float radius);
  void SetView(ViewPreset view);
};

/// A world point in pixels (x right, y down) of a width by height viewport, with its depth in
/// [0, 1] (OpenGL window depth); nullopt behind the eye.
struct ScreenPoint {
  Eigen::Vector2f pixel;
  float depth;
};
std::optional<ScreenPoint> ProjectToScreen(const Eigen::Matrix4f& clip_from_world, const Eigen::Vector3f& p,
                                           int width, int height);

/// The world point at `pixel` and window depth `depth` (the inverse of ProjectToScreen).
Eigen::Vector3f UnprojectFromScreen(const Eigen::Matrix4f& clip_from_world, const Eigen::Vector2f& pixel,
                                    float depth, int width, int height);

}  // namespace exo::viewer
