// exo_fuzz_seeds FOLDER [CHARACTER.glb...]: the fuzz seeds only exoskin can make, written at run
// time (never committed): FOLDER/rig/*.rig.json, automatic rigs of the tube figure exo_fuzz_rig
// builds against (with and without cages, one joint only), and FOLDER/exo/*.exo, the compiled
// tube figure, the compiled elbow rig of a smaller one and the whole automatic rig of a tiny one
// (exact and compressed cages; all three within exo_fuzz_exo's -max_len) and the compiled
// automatic rig of each CHARACTER (with its animations).
#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include "exo/core/parallel.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/procedural.h"
#include "exo/rig/offline/rig_asset_write.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"

int main(int argc, char** argv) {
  if (argc < 2) return std::fprintf(stderr, "usage: exo_fuzz_seeds FOLDER [CHARACTER.glb...]\n"), 2;
  namespace fs = std::filesystem;
  using namespace exo::rig;
  const fs::path out = argv[1];
  try {
    fs::create_directories(out / "rig");
    fs::create_directories(out / "exo");
    exo::core::SerialRunner serial;
    TubeFigureOptions o;
    o.vertices = 600;  // the figure exo_fuzz_rig binds to
    const Scene figure = MakeTubeFigure(o);
    RigInitOptions all, no_cages, elbow;
    no_cages.cages = false;
    elbow.joints = {"elbow_L"};
    int n = 0;
    for (const RigInitOptions* options : {&all, &no_cages, &elbow}) {
      RigDefinition def = InitRig(figure, *options, nullptr, serial);
      def.character = "figure.glb";
      def.character_sha256 = std::string(64, '0');
      def.source = "figure.rig.json";
      WriteRigFile(out / "rig" / ("figure-" + std::to_string(n) + ".rig.json"), def);
      if (n == 0) WriteRigAsset(out / "exo" / "figure.exo", MakeRigAsset(figure, BuildRig(figure, def, {}, serial)));
      ++n;
    }
    // A compiled rig within exo_fuzz_exo's -max_len (64 KB, tests/fuzz/run; the others are
    // 106-284 KB): the elbow lattice of a figure of ~150 vertices, with its animations.
    TubeFigureOptions small_options;
    small_options.vertices = 150;
    const Scene small = MakeTubeFigure(small_options);
    RigDefinition small_def = InitRig(small, elbow, nullptr, serial);
    small_def.source = "small-figure.rig.json";
    WriteRigAsset(out / "exo" / "small-figure-elbow.exo", MakeRigAsset(small, BuildRig(small, small_def, {}, serial)));
    // A rig with a layer of every kind on a figure small enough for the same limit: joint and bone
    // lattices, the tail's polyline, a cage (exact, then compressed: the regions' low-rank
    // layout), contacts and volume on, so every kind of table the reader validates is in reach.
    TubeFigureOptions tiny_options;
    tiny_options.vertices = 100;
    const Scene tiny = MakeTubeFigure(tiny_options);
    RigInitOptions kinds;  // a joint lattice, a bone lattice, the tail's polyline and a cage
    kinds.joints = {"elbow_L", "shoulder_L", "tail_0", "pelvis"};
    RigDefinition tiny_def = InitRig(tiny, kinds, nullptr, serial);
    tiny_def.source = "tiny-figure.rig.json";
    WriteRigAsset(out / "exo" / "tiny-figure.exo", MakeRigAsset(tiny, BuildRig(tiny, tiny_def, {}, serial)));
    for (LayerDef& layer : tiny_def.layers)
      if (layer.kind == LayerDefKind::kCage) layer.cage_tolerance = 0.3;
    WriteRigAsset(out / "exo" / "tiny-figure-compressed.exo", MakeRigAsset(tiny, BuildRig(tiny, tiny_def, {}, serial)));
    for (int i = 2; i < argc; ++i) {
      const LoadedCharacter c = LoadGltf(argv[i]);
      RigDefinition def = InitRig(c.scene, {}, nullptr, serial);
      def.source = argv[i];
      WriteRigAsset(out / "exo" / (fs::path(argv[i]).stem().string() + ".exo"),
                    MakeRigAsset(c.scene, BuildRig(c.scene, def, {}, serial)));
    }
  } catch (const std::exception& e) {
    return std::fprintf(stderr, "exo_fuzz_seeds: %s\n", e.what()), 2;
  }
  return 0;
}
