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

/// Polygon faces as flat arrays (the shape of OpenSubdiv's TopologyDescriptor): face f is
/// vertices[offsets[f], offsets[f+1]). A view; binders and normal computations take this and a
/// positions span, so an engine's own index buffers need no copy into a Mesh.
struct FaceSpans {
  std::span<const std::int32_t> offsets;   ///< #F+1, offsets[0] = 0, non-decreasing
  std::span<const std::int32_t> vertices;  ///< corners: vertex indices

  std::int32_t count() const { return offsets.empty() ? 0 : static_cast<std::int32_t>(offsets.size()) - 1; }
  std::span<const std::int32_t> face(std::int32_t f) const {
    const auto b = static_cast<std::size_t>(offsets[static_cast<std::size_t>(f)]);
    const auto e = static_cast<std::size_t>(offsets[static_cast<std::size_t>(f) + 1]);
    return vertices.subspan(b, e - b);
  }
};

/// A polygon mesh: positions, optional per-vertex normals and polygon faces of any size (>= 3) as
/// flat offset/index arrays. What a file format carries besides (OBJ texture coordinates and
/// groups, glTF materials) stays with that format's reader (exo/core/offline/obj.h).
struct Mesh {
  Points3f positions;  ///< #V by 3, float, in the mesh's own (world) frame
  Points3f normals;    ///< #V by 3 unit normals, or 0 rows when the mesh has none

  std::vector<std::int32_t> face_offsets{0};  ///< #F+1; face f is [face_offsets[f], face_offsets[f+1])
  std::vector<std::int32_t> face_vertices;    ///< corners: indices into positions

  std::int32_t vertex_count() const { return static_cast<std::int32_t>(positions.rows()); }
  std::int32_t face_count() const { return static_cast<std::int32_t>(face_offsets.size()) - 1; }
  bool has_normals() const { return normals.rows() == positions.rows() && normals.rows() > 0; }
  std::span<const std::int32_t> face(std::int32_t f) const {
    return {face_vertices.data() + face_offsets[static_cast<std::size_t>(f)],
            static_cast<std::size_t>(face_offsets[static_cast<std::size_t>(f) + 1] -
                                     face_offsets[static_cast<std::size_t>(f)])};
  }
  FaceSpans faces() const { return {face_offsets, face_vertices}; }
  /// Appends a polygon.
  void AddFace(std::span<const std::int32_t> corners);
};

/// Area-weighted vertex normals: each face adds its vector area (Newell's formula, exact for
/// planar polygons) to its vertices; the sums are normalised. Isolated or degenerate vertices get 0.
/// @param[in]  faces     polygons over [0, #V)
/// @param[in]  positions #V by 3
/// @param[out] normals   #V by 3
void VertexNormals(FaceSpans faces, std::span<const Vec3f> positions, std::span<Vec3f> normals);

/// Recomputes mesh.normals from mesh.positions (allocates them if absent).
void RecomputeNormals(Mesh& mesh);

/// Axis-aligned bounds of the positions; empty meshes give min = +inf, max = -inf.
struct Bounds3f {
  Vec3f min = Vec3f::Constant(std::numeric_limits<float>::infinity());
  Vec3f max = Vec3f::Constant(-std::numeric_limits<float>::infinity());
};
Bounds3f ComputeBounds(std::span<const Vec3f> positions);

}  // namespace exo::core
