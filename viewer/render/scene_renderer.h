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
  Eigen::Vector3f base_color{0.80f, 0.62f, 0.52f};  ///< display colour of a mesh without surfaces (OBJ)
  bool shaded = true;      ///< Lambert + Blinn with a head light
  bool wireframe = false;  ///< polygon edges over the surface
  bool textured = true;    ///< multiply by the surfaces' base colour textures
};

enum class SurfaceAlpha { kOpaque, kMask, kBlend };

/// A run of triangles drawn with one glTF material (glTF 2.0 §3.9): the base colour is
/// factor · COLOR_0 · texture(uv_transform · uv), in linear light (the texture is sRGB, the
/// picture is written sRGB); OPAQUE ignores alpha, MASK discards below the cutoff, BLEND blends
/// (after every opaque and masked surface, without writing depth). Single-sided surfaces cull
/// their back faces (counter-clockwise is the front).
struct Surface {
  std::uint32_t first_index = 0, index_count = 0;  ///< a range of MeshTopology::triangles (multiples of 3)
  Eigen::Vector4f base_color = Eigen::Vector4f::Ones();  ///< linear RGBA
  int texture = -1;  ///< index of a texture given to SetTextures, or -1
  Eigen::Matrix3f uv_transform = Eigen::Matrix3f::Identity();
  SurfaceAlpha alpha = SurfaceAlpha::kOpaque;
  float alpha_cutoff = 0.5f;
  bool double_sided = false;
  bool unlit = false;  ///< KHR_materials_unlit: drawn unshaded
};

/// A base colour texture to upload: sRGB RGBA rows top first, and its glTF sampler (GL enums, −1: unset).
struct TextureImage {
  int width = 0, height = 0;  ///< 0: no image (a surface using it draws untextured)
  const std::uint8_t* rgba = nullptr;
  int mag_filter = -1, min_filter = -1, wrap_s = GL_REPEAT, wrap_t = GL_REPEAT;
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
  std::vector<std::uint32_t> face_first_index;  ///< #F + 1: face f's triangles are [face_first_index[f], face_first_index[f + 1]) of `triangles`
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

  /// Replaces the mesh: vertex count, topology, optional #V texture coordinates and #V linear
  /// RGBA vertex colours (white when empty). The surfaces are cleared: the whole mesh draws in
  /// MeshStyle::base_color until SetSurfaces.
  void SetMeshTopology(int vertex_count, const MeshTopology& topology, std::span<const Eigen::Vector2f> uvs,
                       std::span<const Eigen::Vector4f> colors = {});
  /// The materials of the mesh's triangles (glTF primitives); empty: one surface of MeshStyle::base_color.
  void SetSurfaces(std::vector<Surface> surfaces) { surfaces_ = std::move(surfaces); }
  /// Replaces the textures surfaces refer to.
  void SetTextures(std::span<const TextureImage> textures);
  /// Updates the drawn positions and normals (#V by 3 each; normals may be empty: face normals are used).
  void SetMeshPositions(std::span<const core::Vec3f> positions, std::span<const core::Vec3f> normals);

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
  void DrawSurface(const Surface& s, bool textures_on, bool shaded);

  GLuint position_vbo_ = 0, normal_vbo_ = 0, uv_vbo_ = 0, color_vbo_ = 0, triangle_ebo_ = 0, edge_ebo_ = 0,
         overlay_vbo_ = 0;
  std::vector<GLuint> textures_;  ///< 0 where the image is missing
  std::vector<Surface> surfaces_;
  int vertex_count_ = 0;
  GLsizei triangle_index_count_ = 0, edge_index_count_ = 0;
  bool has_uvs_ = false;
};

}  // namespace exo::viewer
