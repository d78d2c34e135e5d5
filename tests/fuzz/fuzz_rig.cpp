// libFuzzer target: the rig file (docs/rig.md): ParseRigDefinition (every check that needs no
// character), then against a small tube figure (MakeTubeFigure, ~600 vertices) what LoadRigFile
// does after loading its character: CheckRigJoints and BuildRig, and one evaluation of the bound
// rig at rest. The character path and SHA-256 the file names are not used.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "exo/core/offline/error.h"
#include "exo/core/parallel.h"
#include "exo/rig/offline/procedural.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"
#include "exo/rig/rig.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const exo::rig::Scene scene = [] {
    exo::rig::TubeFigureOptions o;
    o.vertices = 600;
    return exo::rig::MakeTubeFigure(o);
  }();
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  exo::core::SerialRunner serial;
  try {
    const exo::rig::RigDefinition def = exo::rig::ParseRigDefinition(text, "fuzz.rig.json");
    exo::rig::CheckRigJoints(def, scene);
    const exo::rig::Rig rig = exo::rig::BuildRig(scene, def, {}, serial);
    std::string why;
    if (!rig.IsValid(&why)) __builtin_trap();  // BuildRig gives valid rigs only
    exo::rig::RigInstance instance;
    instance.Resize(rig);
    instance.SetRest(rig);
    (void)exo::rig::EvaluateRig(rig, instance, 1.0 / 30.0, serial);
  } catch (const exo::core::InputError&) {
  }
  return 0;
}
