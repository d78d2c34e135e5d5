// viewer/render/scene_renderer.h — draws the 3-D view: the shaded skin, its wireframe, the ground
// grid and overlays (skeleton bones, lattice control grids, cages) as lines and points. OpenGL 3.3 core
// only; knows nothing of windows, input or the document: it takes spans of positions.
#pragma once

#include <epoxy/gl.h>
#include <Eigen/Core>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "exo/core/mesh.h"

namespace exo::viewer {

/// The flat background colour of the 3-D view (linear = sRGB here: no colour management).
inline constexpr float kBackground[3] = {0.22f, 0.23f, 0.25f};

struct ViewParams {
  Eigen::Matrix4f clip_from_world = Eigen::Matrix4f::Identity();
  Eigen::Vector3f eye = Eigen::Vector3f::Zero();  ///< world position of the camera (the head light)
  int width = 1, height = 1;                      ///< viewport, pixels
};

struct MeshStyle {
  Eigen::Vector3f base_color{0.80f, 0.62f, 0.52f};
  bool shaded = true;      ///< Lambert + Blinn with a head light
  bool wireframe = false;  ///< polygon edges over the surface
  bool textured = false;   ///< multiply by the base colour texture (when one is set)
};

/// One end of an overlay line, or one overlay point: world position and RGBA colour.
struct OverlayVertex {
  float position[3];
  float color[4];
  OverlayVertex(const Eigen::Vector3f& p, const Eigen::Vector4f& c)
      : position{p.x(), p.y(), p.z()}, color{c.x(), c.y(), c.z(), c.w()} {}
};

/// The grid lines of a square of half-size `extent` in the plane y = `height`, every `spacing`.
std::vector<OverlayVertex> GroundGrid(float height, float extent, float spacing, const Eigen::Vector3f& center);

/// Triangles (fans of each polygon) and unique edges of a polygon mesh, for SetMeshTopology.
struct MeshTopology {
  std::vector<std::uint32_t> triangles;  ///< #T by 3 vertex indices
  std::vector<std::uint32_t> edges;      ///< #E by 2 vertex indices, each polygon edge once
};
MeshTopology TriangulateForDrawing(const core::Mesh& mesh);

class SceneRenderer {
 public:
  SceneRenderer() = default;
  ~SceneRenderer();
  SceneRenderer(const SceneRenderer&) = delete;
  SceneRenderer& operator=(const SceneRenderer&) = delete;

  /// Compiles the programs and creates the buffers; needs a current GL 3.3 core context.
  bool Init(std::string* error);

  /// Replaces the mesh: vertex count, topology and optional #V by 2 texture coordinates.
  void SetMeshTopology(int vertex_count, const MeshTopology& topology, std::span<const Eigen::Vector2f> uvs);
  /// Updates the drawn positions and normals (#V by 3 each; normals may be empty: face normals are used).
  void SetMeshPositions(std::span<const core::Vec3f> positions, std::span<const core::Vec3f> normals);
  /// Sets (or, with width 0, clears) the base colour texture; `rgba` is width by height by 4, rows top first.
  void SetBaseColorTexture(int width, int height, const std::uint8_t* rgba);
  bool has_texture() const { return texture_ != 0; }

  /// Sets the viewport, clears colour and depth to the background.
  void BeginFrame(const ViewParams& view);
  void DrawMesh(const ViewParams& view, const MeshStyle& style);
  /// Line pairs (#L by 2 vertices). Without depth test the lines draw over the skin.
  void DrawLines(const ViewParams& view, std::span<const OverlayVertex> line_ends, bool depth_test);
  void DrawPoints(const ViewParams& view, std::span<const OverlayVertex> points, float size_px, bool depth_test);
  /// Triangles (#T by 3 vertices), blended, unlit; they do not write depth (translucent surfaces).
  void DrawTriangles(const ViewParams& view, std::span<const OverlayVertex> corners, bool depth_test);

 private:
  void DrawOverlay(const ViewParams& view, std::span<const OverlayVertex> v, GLenum mode, bool depth_test);

  GLuint mesh_program_ = 0, overlay_program_ = 0;
  GLuint mesh_vao_ = 0, edge_vao_ = 0, overlay_vao_ = 0;
  GLuint position_vbo_ = 0, normal_vbo_ = 0, uv_vbo_ = 0, triangle_ebo_ = 0, edge_ebo_ = 0, overlay_vbo_ = 0;
  GLuint texture_ = 0;
  int vertex_count_ = 0;
  GLsizei triangle_index_count_ = 0, edge_index_count_ = 0;
  bool has_uvs_ = false;
};

}  // namespace exo::viewer
