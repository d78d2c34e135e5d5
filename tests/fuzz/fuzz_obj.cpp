// libFuzzer target: the OBJ reader (exo/core/offline/obj.h). Any bytes either parse into a mesh
// that passes its own checks and writes back, or are rejected with an InputError.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string_view>

#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const exo::core::ObjMesh mesh = exo::core::ParseObj(text, "fuzz.obj");
    // Every face index the reader accepted is a vertex; write the mesh back (reads every table).
    for (std::int32_t v : mesh.face_vertices)
      if (v < 0 || v >= mesh.vertex_count()) __builtin_trap();
    std::ostringstream out;
    exo::core::WriteObj(mesh, out);
  } catch (const exo::core::InputError&) {
  }
  return 0;
}
