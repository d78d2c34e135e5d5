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

#include "exo/core/mesh.h"

namespace exo::core {

/// Parses OBJ text. `name` is used in error messages (`name:LINE: message`).
/// @throws InputError on malformed input.
Mesh ParseObj(std::string_view text, const std::string& name);

/// Reads an OBJ file. @throws InputError naming the file and line.
Mesh ReadObj(const std::filesystem::path& path);

/// Writes OBJ text.
void WriteObj(const Mesh& mesh, std::ostream& out);

/// Writes an OBJ file atomically (temporary file + rename). @throws InputError.
void WriteObj(const Mesh& mesh, const std::filesystem::path& path);

}  // namespace exo::core
