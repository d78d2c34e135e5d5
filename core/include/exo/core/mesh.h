// exo/core/mesh.h — the polygon mesh every deformer reads and writes.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

namespace exo::core {

/// #V by 3 list of points, one row per vertex, xyz contiguous (row-major, float).
using Points3f = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// A row of Points3f seen as a 3-vector; spans of these are what the kernels take.
using Vec3f = Eigen::Vector3f;

/// Views the rows of a #V by 3 row-major matrix as a span of Vec3f (same memory, no copy).
inline std::span<const Vec3f> AsSpan(const Points3f& m) {
  static_assert(sizeof(Vec3f) == 3 * sizeof(float));
  return {reinterpret_cast<const Vec3f*>(m.data()), static_cast<std::size_t>(m.rows())};
}
inline std::span<Vec3f> AsSpan(Points3f& m) {
  return {reinterpret_cast<Vec3f*>(m.data()), static_cast<std::size_t>(m.rows())};
}

/// A polygon mesh: positions, optional per-vertex normals, polygon faces of any size (>= 3) as
/// flat offset/index arrays, and attributes that pass through deformation unchanged.
struct Mesh {
  Points3f positions;  ///< #V by 3, float, in the mesh's own (world) frame
  Points3f normals;    ///< #V by 3 unit normals, or 0 rows when the mesh has none

  std::vector<std::int32_t> face_offsets{0};  ///< #F+1; face f is [face_offsets[f], face_offsets[f+1])
  std::vector<std::int32_t> face_vertices;    ///< corners: indices into positions

  /// Texture coordinates (OBJ `vt`), kept and written back unchanged: #T by 2 or 3.
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> texcoords;
  /// Per corner, an index into texcoords or -1; empty when no face has texture coordinates.
  std::vector<std::int32_t> face_texcoords;

  /// An OBJ `o` or `g` line, kept with the first face that follows it.
  struct Group {
    char kind = 'g';       ///< 'o' or 'g'
    std::string name;
    std::int32_t first_face = 0;
  };
  std::vector<Group> groups;

  std::int32_t vertex_count() const { return static_cast<std::int32_t>(positions.rows()); }
  std::int32_t face_count() const { return static_cast<std::int32_t>(face_offsets.size()) - 1; }
  bool has_normals() const { return normals.rows() == positions.rows() && normals.rows() > 0; }
  std::span<const std::int32_t> face(std::int32_t f) const {
    return {face_vertices.data() + face_offsets[static_cast<std::size_t>(f)],
            static_cast<std::size_t>(face_offsets[static_cast<std::size_t>(f) + 1] -
                                     face_offsets[static_cast<std::size_t>(f)])};
  }
  /// Appends a polygon (no texture coordinates).
  void AddFace(std::span<const std::int32_t> corners);
};

/// Area-weighted vertex normals: each face adds its vector area (Newell's formula, exact for
/// planar polygons) to its vertices; the sums are normalised. Isolated or degenerate vertices get 0.
/// @param[in]  positions #V by 3
/// @param[out] normals   #V by 3
void VertexNormals(const Mesh& mesh, std::span<const Vec3f> positions, std::span<Vec3f> normals);

/// Recomputes mesh.normals from mesh.positions (allocates them if absent).
void RecomputeNormals(Mesh& mesh);

/// Axis-aligned bounds of the positions; empty meshes give min = +inf, max = -inf.
struct Bounds3f {
  Vec3f min = Vec3f::Constant(std::numeric_limits<float>::infinity());
  Vec3f max = Vec3f::Constant(-std::numeric_limits<float>::infinity());
};
Bounds3f ComputeBounds(std::span<const Vec3f> positions);

}  // namespace exo::core
