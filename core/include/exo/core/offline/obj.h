// exo/core/offline/obj.h — Wavefront OBJ in and out.
//
// Read: `v` (x y z; a 4th or colour values are ignored), `vn`, `vt` (1 to 3 values, kept and
// written back), `f` with `v`, `v/vt`, `v//vn`, `v/vt/vn`, negative (relative) indices, polygons of
// any size; `o`, `g`, `usemtl`, `s` lines kept at their place between faces, `mtllib` kept;
// comments and other statements skipped. Vertex order is preserved. OBJ normals are indexed per
// corner; exoskin keeps normals per vertex, so the normals a vertex's corners name are averaged.
// Write: positions and normals in the shortest decimal form that reads back to the same float
// (at most 9 significant digits), texture coordinates as read, faces `f v/vt/vn`.
#pragma once

#include <filesystem>
#include <iosfwd>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "exo/core/mesh.h"

namespace exo::core {

/// An OBJ `o`, `g`, `usemtl` or `s` line (or `mtllib`), kept with the first face that follows it.
struct ObjGroup {
  char kind = 'g';  ///< 'o', 'g', 'u' (usemtl), 's' or 'm' (mtllib)
  std::string name;
  std::int32_t first_face = 0;
};

/// A mesh as an OBJ file holds it: the polygon mesh every deformer takes (an ObjMesh is a Mesh)
/// plus what only the file format carries, kept so a deformed mesh is written back with its
/// texture coordinates and groups.
struct ObjMesh : Mesh {
  ObjMesh() = default;
  explicit ObjMesh(Mesh mesh) : Mesh(std::move(mesh)) {}

  /// Texture coordinates (`vt`), kept and written back unchanged: #T by 2 or 3.
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> texcoords;
  /// Per corner, an index into texcoords or -1; empty when no face has texture coordinates
  /// (shorter than face_vertices: the missing corners have none).
  std::vector<std::int32_t> face_texcoords;
  std::vector<ObjGroup> groups;
};

/// `mesh` (a deformation of `source`: same faces) with source's texture coordinates and groups, to
/// write it back as the file it came from.
inline ObjMesh WithObjAttributes(Mesh mesh, const ObjMesh& source) {
  ObjMesh out(std::move(mesh));
  out.texcoords = source.texcoords;
  out.face_texcoords = source.face_texcoords;
  out.groups = source.groups;
  return out;
}

/// Parses OBJ text. `name` is used in error messages (`name:LINE: message`).
/// @throws InputError on malformed input.
ObjMesh ParseObj(std::string_view text, const std::string& name);

/// Reads an OBJ file. @throws InputError naming the file and line.
ObjMesh ReadObj(const std::filesystem::path& path);

/// Writes OBJ text (a plain Mesh: positions, normals and faces).
void WriteObj(const ObjMesh& mesh, std::ostream& out);
inline void WriteObj(const Mesh& mesh, std::ostream& out) { WriteObj(ObjMesh(mesh), out); }

/// Writes an OBJ file atomically (temporary file + rename). @throws InputError.
void WriteObj(const ObjMesh& mesh, const std::filesystem::path& path);
inline void WriteObj(const Mesh& mesh, const std::filesystem::path& path) { WriteObj(ObjMesh(mesh), path); }

}  // namespace exo::core
