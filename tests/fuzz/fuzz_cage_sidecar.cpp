// libFuzzer target: the cage sidecar `NAME.cage.json` (docs/deform-spec.md, "cage"): its creases
// and corners read against a cage (ReadCageTags, the reading the cage entry does), the cage's
// checks, and a Catmull-Clark refinement to level 2 with the tags (OpenSubdiv). The cage is the
// unit cube, 8 vertices and 6 quads.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "exo/core/offline/cage_bind.h"
#include "exo/core/offline/cage_deformer.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"
#include "exo/core/offline/spec_node.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const exo::core::Mesh cube = exo::core::ParseObj(
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
      "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n",
      "cube.obj");
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    exo::core::Cage cage;
    cage.mesh = cube;
    cage.name = "cube.obj";
    const exo::core::SpecNode side = exo::core::ParseSpecText(text, "cube.cage.json");
    side.ExpectObject();
    exo::core::ReadCageTags(side, cage);
    side.Finish();
    std::string why;
    if (!cage.IsValid(&why)) return 0;
    (void)exo::core::RefineCage(cage, 2);
  } catch (const exo::core::InputError&) {
  }
  return 0;
}
