#include "render/scene_renderer.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <unordered_set>

#include "render/shader.h"

namespace exo::viewer {

namespace {

const char* kMeshVertex = R"(#version 330 core
layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec2 in_uv;
layout(location = 3) in vec4 in_color;
uniform mat4 clip_from_world;
out vec3 world_position;
out vec3 world_normal;
out vec2 uv;
out vec4 vertex_color;
void main() {
  world_position = in_position;
  world_normal = in_normal;
  uv = in_uv;
  vertex_color = in_color;
  gl_Position = clip_from_world * vec4(in_position, 1.0);
}
)";

// Lambert diffuse + Blinn specular, one light at the eye (a head light): l = v, so h = v.
// Surfaces of glTF materials are shaded in linear light and written sRGB (`linear` = 1): the
// texture is an sRGB texture (decoded by the sampler), factor and vertex colours are linear.
// alpha_mode: 0 opaque, 1 mask (discard below the cutoff), 2 blend.
const char* kMeshFragment = R"(#version 330 core
in vec3 world_position;
in vec3 world_normal;
in vec2 uv;
in vec4 vertex_color;
uniform vec3 eye;
uniform vec4 base_color;
uniform int shaded;
uniform int textured;
uniform int linear;
uniform int alpha_mode;
uniform float alpha_cutoff;
uniform mat3 uv_transform;
uniform sampler2D base_texture;
out vec4 frag_color;
vec3 ToSrgb(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
void main() {
  vec4 albedo = base_color * vertex_color;
  if (textured != 0) albedo *= texture(base_texture, (uv_transform * vec3(uv, 1.0)).xy);
  if (alpha_mode == 1 && albedo.a < alpha_cutoff) discard;
  float alpha = alpha_mode == 2 ? albedo.a : 1.0;
  vec3 color = albedo.rgb;
  if (shaded != 0) {
    vec3 v = normalize(eye - world_position);
    vec3 n = world_normal;
    if (dot(n, n) < 1e-12) n = cross(dFdx(world_position), dFdy(world_position));
    n = normalize(n);
    if (dot(n, v) < 0.0) n = -n;  // the side facing the eye (back faces of single-sided surfaces are culled)
    float diffuse = max(dot(n, v), 0.0);
    float specular = pow(max(dot(n, v), 0.0), 48.0);
    color = albedo.rgb * (0.18 + 0.82 * diffuse) + vec3(0.18 * specular);
  }
  frag_color = vec4(linear != 0 ? ToSrgb(color) : color, alpha);
}
)";

const char* kOverlayVertex = R"(#version 330 core
layout(location = 0) in vec3 in_position;
layout(location = 1) in vec4 in_color;
uniform mat4 clip_from_world;
out vec4 color;
void main() {
  color = in_color;
  gl_Position = clip_from_world * vec4(in_position, 1.0);
}
)";

const char* kOverlayFragment = R"(#version 330 core
in vec4 color;
out vec4 frag_color;
void main() { frag_color = color; }
)";

void SetMatrix(GLuint program, const char* name, const Eigen::Matrix4f& m) {
  glUniformMatrix4fv(glGetUniformLocation(program, name), 1, GL_FALSE, m.data());  // column-major
}

}  // namespace

std::vector<OverlayVertex> GroundGrid(float height, float extent, float spacing, const Eigen::Vector3f& center) {
  std::vector<OverlayVertex> out;
  const int n = std::max(1, static_cast<int>(std::ceil(extent / spacing)));
  const float cx = std::round(center.x() / spacing) * spacing, cz = std::round(center.z() / spacing) * spacing;
  const float e = static_cast<float>(n) * spacing;
  for (int i = -n; i <= n; ++i) {
    const float o = static_cast<float>(i) * spacing;
    const Eigen::Vector4f c = i == 0 ? Eigen::Vector4f(0.45f, 0.45f, 0.48f, 1.0f) : Eigen::Vector4f(0.32f, 0.33f, 0.35f, 1.0f);
    out.emplace_back(Eigen::Vector3f(cx + o, height, cz - e), c);
    out.emplace_back(Eigen::Vector3f(cx + o, height, cz + e), c);
    out.emplace_back(Eigen::Vector3f(cx - e, height, cz + o), c);
    out.emplace_back(Eigen::Vector3f(cx + e, height, cz + o), c);
  }
  return out;
}

MeshTopology TriangulateForDrawing(const core::Mesh& mesh) {
  MeshTopology t;
  std::unordered_set<std::uint64_t> seen;
  t.face_first_index.reserve(static_cast<std::size_t>(mesh.face_count()) + 1);
  for (std::int32_t f = 0; f < mesh.face_count(); ++f) {
    t.face_first_index.push_back(static_cast<std::uint32_t>(t.triangles.size()));
    const auto c = mesh.face(f);
    for (std::size_t k = 1; k + 1 < c.size(); ++k) {
      t.triangles.push_back(static_cast<std::uint32_t>(c[0]));
      t.triangles.push_back(static_cast<std::uint32_t>(c[k]));
      t.triangles.push_back(static_cast<std::uint32_t>(c[k + 1]));
    }
    for (std::size_t k = 0; k < c.size(); ++k) {
      auto a = static_cast<std::uint32_t>(c[k]), b = static_cast<std::uint32_t>(c[(k + 1) % c.size()]);
      if (a > b) std::swap(a, b);
      if (seen.insert((std::uint64_t{a} << 32) | b).second) {
        t.edges.push_back(a);
        t.edges.push_back(b);
      }
    }
  }
  t.face_first_index.push_back(static_cast<std::uint32_t>(t.triangles.size()));
  return t;
}

SceneRenderer::~SceneRenderer() {
  if (!mesh_program_) return;
  glDeleteProgram(mesh_program_);
  glDeleteProgram(overlay_program_);
  const GLuint vaos[] = {mesh_vao_, edge_vao_, overlay_vao_};
  glDeleteVertexArrays(3, vaos);
  const GLuint buffers[] = {position_vbo_, normal_vbo_, uv_vbo_, color_vbo_, triangle_ebo_, edge_ebo_, overlay_vbo_};
  glDeleteBuffers(7, buffers);
  SetTextures({});
}

bool SceneRenderer::Init(std::string* error) {
  mesh_program_ = CompileProgram(kMeshVertex, kMeshFragment, error);
  if (!mesh_program_) return false;
  overlay_program_ = CompileProgram(kOverlayVertex, kOverlayFragment, error);
  if (!overlay_program_) return false;
  glGenVertexArrays(1, &mesh_vao_);
  glGenVertexArrays(1, &edge_vao_);
  glGenVertexArrays(1, &overlay_vao_);
  GLuint* buffers[] = {&position_vbo_, &normal_vbo_, &uv_vbo_, &color_vbo_, &triangle_ebo_, &edge_ebo_, &overlay_vbo_};
  for (GLuint* b : buffers) glGenBuffers(1, b);
  for (GLuint vao : {mesh_vao_, edge_vao_}) {
    glBindVertexArray(vao);
    glBindBuffer(GL_ARRAY_BUFFER, position_vbo_);
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 3 * sizeof(float), nullptr);
    glBindBuffer(GL_ARRAY_BUFFER, normal_vbo_);
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, 3 * sizeof(float), nullptr);
    glBindBuffer(GL_ARRAY_BUFFER, uv_vbo_);
    glEnableVertexAttribArray(2);
    glVertexAttribPointer(2, 2, GL_FLOAT, GL_FALSE, 2 * sizeof(float), nullptr);
    glBindBuffer(GL_ARRAY_BUFFER, color_vbo_);
    glEnableVertexAttribArray(3);
    glVertexAttribPointer(3, 4, GL_FLOAT, GL_FALSE, 4 * sizeof(float), nullptr);
    glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, vao == mesh_vao_ ? triangle_ebo_ : edge_ebo_);
  }
  glBindVertexArray(overlay_vao_);
  glBindBuffer(GL_ARRAY_BUFFER, overlay_vbo_);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, sizeof(OverlayVertex),
                        reinterpret_cast<void*>(offsetof(OverlayVertex, position)));
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 4, GL_FLOAT, GL_FALSE, sizeof(OverlayVertex),
                        reinterpret_cast<void*>(offsetof(OverlayVertex, color)));
  glBindVertexArray(0);
  return true;
}

void SceneRenderer::SetMeshTopology(int vertex_count, const MeshTopology& topology,
                                    std::span<const Eigen::Vector2f> uvs, std::span<const Eigen::Vector4f> colors) {
  vertex_count_ = vertex_count;
  surfaces_.clear();
  {
    std::vector<Eigen::Vector4f> white;
    const bool given = colors.size() == static_cast<std::size_t>(vertex_count);
    if (!given) white.assign(static_cast<std::size_t>(vertex_count), Eigen::Vector4f::Ones());
    glBindBuffer(GL_ARRAY_BUFFER, color_vbo_);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertex_count) * 4 * static_cast<GLsizeiptr>(sizeof(float)),
                 given ? colors.data() : white.data(), GL_STATIC_DRAW);
  }
  const auto n = static_cast<GLsizeiptr>(vertex_count) * 3 * static_cast<GLsizeiptr>(sizeof(float));
  glBindBuffer(GL_ARRAY_BUFFER, position_vbo_);
  glBufferData(GL_ARRAY_BUFFER, n, nullptr, GL_DYNAMIC_DRAW);
  glBindBuffer(GL_ARRAY_BUFFER, normal_vbo_);
  glBufferData(GL_ARRAY_BUFFER, n, nullptr, GL_DYNAMIC_DRAW);
  has_uvs_ = uvs.size() == static_cast<std::size_t>(vertex_count) && vertex_count > 0;
  std::vector<Eigen::Vector2f> zeros;
  if (!has_uvs_) zeros.assign(static_cast<std::size_t>(vertex_count), Eigen::Vector2f::Zero());
  const Eigen::Vector2f* uv_data = has_uvs_ ? uvs.data() : zeros.data();
  glBindBuffer(GL_ARRAY_BUFFER, uv_vbo_);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertex_count) * 2 * static_cast<GLsizeiptr>(sizeof(float)),
               uv_data, GL_STATIC_DRAW);
  glBindVertexArray(mesh_vao_);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(topology.triangles.size() * sizeof(std::uint32_t)),
               topology.triangles.data(), GL_STATIC_DRAW);
  glBindVertexArray(edge_vao_);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER, static_cast<GLsizeiptr>(topology.edges.size() * sizeof(std::uint32_t)),
               topology.edges.data(), GL_STATIC_DRAW);
  glBindVertexArray(0);
  triangle_index_count_ = static_cast<GLsizei>(topology.triangles.size());
  edge_index_count_ = static_cast<GLsizei>(topology.edges.size());
}

void SceneRenderer::SetMeshPositions(std::span<const core::Vec3f> positions, std::span<const core::Vec3f> normals) {
  if (positions.size() != static_cast<std::size_t>(vertex_count_)) return;
  const auto n = static_cast<GLsizeiptr>(positions.size() * 3 * sizeof(float));
  glBindBuffer(GL_ARRAY_BUFFER, position_vbo_);
  glBufferSubData(GL_ARRAY_BUFFER, 0, n, positions.data());
  glBindBuffer(GL_ARRAY_BUFFER, normal_vbo_);
  if (normals.size() == positions.size()) {
    glBufferSubData(GL_ARRAY_BUFFER, 0, n, normals.data());
  } else {
    const std::vector<float> zeros(positions.size() * 3, 0.0f);  // the shader falls back to face normals
    glBufferSubData(GL_ARRAY_BUFFER, 0, n, zeros.data());
  }
}

void SceneRenderer::SetTextures(std::span<const TextureImage> textures) {
  for (GLuint t : textures_)
    if (t) glDeleteTextures(1, &t);
  textures_.assign(textures.size(), 0);
  for (std::size_t i = 0; i < textures.size(); ++i) {
    const TextureImage& im = textures[i];
    if (im.width <= 0 || im.height <= 0 || !im.rgba) continue;
    glGenTextures(1, &textures_[i]);
    glBindTexture(GL_TEXTURE_2D, textures_[i]);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_SRGB8_ALPHA8, im.width, im.height, 0, GL_RGBA, GL_UNSIGNED_BYTE, im.rgba);
    glGenerateMipmap(GL_TEXTURE_2D);
    // glTF leaves unset filters to the viewer: trilinear.
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, im.min_filter > 0 ? im.min_filter : GL_LINEAR_MIPMAP_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, im.mag_filter > 0 ? im.mag_filter : GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, im.wrap_s);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, im.wrap_t);
  }
  glBindTexture(GL_TEXTURE_2D, 0);
}

void SceneRenderer::BeginFrame(const ViewParams& view) {
  glViewport(0, 0, view.width, view.height);
  glClearColor(kBackground[0], kBackground[1], kBackground[2], 1.0f);
  glClearDepth(1.0);
  glDepthMask(GL_TRUE);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
}

void SceneRenderer::DrawSurface(const Surface& surface, bool textures_on, bool shaded) {
  if (surface.index_count == 0) return;
  const GLuint texture = surface.texture >= 0 && static_cast<std::size_t>(surface.texture) < textures_.size()
                             ? textures_[static_cast<std::size_t>(surface.texture)] : 0;
  const bool textured = textures_on && texture && has_uvs_;
  glUniform4fv(glGetUniformLocation(mesh_program_, "base_color"), 1, surface.base_color.data());
  glUniform1i(glGetUniformLocation(mesh_program_, "shaded"), shaded && !surface.unlit ? 1 : 0);
  glUniform1i(glGetUniformLocation(mesh_program_, "textured"), textured ? 1 : 0);
  glUniformMatrix3fv(glGetUniformLocation(mesh_program_, "uv_transform"), 1, GL_FALSE, surface.uv_transform.data());
  glUniform1i(glGetUniformLocation(mesh_program_, "alpha_mode"), static_cast<int>(surface.alpha));
  glUniform1f(glGetUniformLocation(mesh_program_, "alpha_cutoff"), surface.alpha_cutoff);
  glBindTexture(GL_TEXTURE_2D, textured ? texture : 0);
  if (surface.double_sided) {
    glDisable(GL_CULL_FACE);
  } else {
    glEnable(GL_CULL_FACE);
    glCullFace(GL_BACK);
    glFrontFace(GL_CCW);
  }
  glDrawElements(GL_TRIANGLES, static_cast<GLsizei>(surface.index_count), GL_UNSIGNED_INT,
                 reinterpret_cast<const void*>(static_cast<std::uintptr_t>(surface.first_index) * sizeof(std::uint32_t)));
}

void SceneRenderer::DrawMesh(const ViewParams& view, const MeshStyle& style) {
  if (triangle_index_count_ == 0) return;
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDisable(GL_BLEND);
  glDisable(GL_CULL_FACE);
  if (style.wireframe) {
    glEnable(GL_POLYGON_OFFSET_FILL);
    glPolygonOffset(1.0f, 1.0f);
  }
  glUseProgram(mesh_program_);
  SetMatrix(mesh_program_, "clip_from_world", view.clip_from_world);
  glUniform3fv(glGetUniformLocation(mesh_program_, "eye"), 1, view.eye.data());
  glUniform1i(glGetUniformLocation(mesh_program_, "shaded"), style.shaded ? 1 : 0);
  glUniform1i(glGetUniformLocation(mesh_program_, "base_texture"), 0);
  glActiveTexture(GL_TEXTURE0);
  glBindVertexArray(mesh_vao_);
  if (surfaces_.empty()) {
    // No materials (an OBJ): one two-sided opaque surface of the style's colour, as given.
    Surface all;
    all.index_count = static_cast<std::uint32_t>(triangle_index_count_);
    all.base_color << style.base_color, 1.0f;
    all.double_sided = true;
    glUniform1i(glGetUniformLocation(mesh_program_, "linear"), 0);
    DrawSurface(all, false, style.shaded);
  } else {
    // Opaque and masked surfaces first, then the blended ones over them without writing depth.
    glUniform1i(glGetUniformLocation(mesh_program_, "linear"), 1);
    for (const Surface& s : surfaces_)
      if (s.alpha != SurfaceAlpha::kBlend) DrawSurface(s, style.textured, style.shaded);
    glEnable(GL_BLEND);
    glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
    glDepthMask(GL_FALSE);
    for (const Surface& s : surfaces_)
      if (s.alpha == SurfaceAlpha::kBlend) DrawSurface(s, style.textured, style.shaded);
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
  }
  glDisable(GL_CULL_FACE);
  glDisable(GL_POLYGON_OFFSET_FILL);
  if (style.wireframe && edge_index_count_ > 0) {
    glUniform1i(glGetUniformLocation(mesh_program_, "shaded"), 0);
    glUniform1i(glGetUniformLocation(mesh_program_, "textured"), 0);
    glUniform1i(glGetUniformLocation(mesh_program_, "linear"), 0);
    glUniform1i(glGetUniformLocation(mesh_program_, "alpha_mode"), 0);
    const Eigen::Vector4f wire(0.08f, 0.08f, 0.09f, 1.0f);
    glUniform4fv(glGetUniformLocation(mesh_program_, "base_color"), 1, wire.data());
    glBindVertexArray(edge_vao_);
    glDrawElements(GL_LINES, edge_index_count_, GL_UNSIGNED_INT, nullptr);
  }
  glBindTexture(GL_TEXTURE_2D, 0);
  glBindVertexArray(0);
}

void SceneRenderer::DrawOverlay(const ViewParams& view, std::span<const OverlayVertex> v, GLenum mode,
                                bool depth_test) {
  if (v.empty()) return;
  if (depth_test) glEnable(GL_DEPTH_TEST);
  else glDisable(GL_DEPTH_TEST);
  glEnable(GL_BLEND);
  glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
  glUseProgram(overlay_program_);
  SetMatrix(overlay_program_, "clip_from_world", view.clip_from_world);
  glBindVertexArray(overlay_vao_);
  glBindBuffer(GL_ARRAY_BUFFER, overlay_vbo_);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(v.size() * sizeof(OverlayVertex)), v.data(), GL_STREAM_DRAW);
  glDrawArrays(mode, 0, static_cast<GLsizei>(v.size()));
  glBindVertexArray(0);
  glDisable(GL_BLEND);
  glEnable(GL_DEPTH_TEST);
}

void SceneRenderer::DrawLines(const ViewParams& view, std::span<const OverlayVertex> line_ends, bool depth_test) {
  DrawOverlay(view, line_ends, GL_LINES, depth_test);
}

void SceneRenderer::DrawPoints(const ViewParams& view, std::span<const OverlayVertex> points, float size_px,
                               bool depth_test) {
  glPointSize(size_px);
  DrawOverlay(view, points, GL_POINTS, depth_test);
}

}  // namespace exo::viewer

namespace exo::viewer {

void SceneRenderer::DrawTriangles(const ViewParams& view, std::span<const OverlayVertex> corners, bool depth_test) {
  glDepthMask(GL_FALSE);
  glDisable(GL_CULL_FACE);
  DrawOverlay(view, corners, GL_TRIANGLES, depth_test);
  glDepthMask(GL_TRUE);
}

}  // namespace exo::viewer
