// exo bake FILE.gltf [--animation NAME|INDEX] [--fps 30] [--skinning lbs|dqs | --rig R.rig.json
//          [--allow-changed-character]] [--mode dense|sparse|skin] [--tolerance T] [--normal-tolerance N] [--meshopt] -o OUT.glb
#include <unistd.h>

#include <cstdio>
#include <iostream>

#include "character_args.h"
#include "commands.h"
#include "number_checks.h"
#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/gltf_export.h"

namespace exo::cli {

void AddBakeCommand(CLI::App& app, int* exit_code) {
  struct Options {
    std::string file, animation, skinning = "lbs", out, rig, mode = "dense";
    double fps = 30.0, tolerance = -1.0, normal_tolerance = 0.01;
    int threads = 0;
    bool quiet = false, allow_changed = false, meshopt = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "bake", "Bake an animation into a glTF any player plays: one morph target per frame (dense, sparse), or the skin with "
      "sampled joints and sparse corrective targets where the result is not LBS (skin)");
  cmd->add_option("file", opt->file, "glTF file (.gltf or .glb)")->required();
  CLI::Option* anim = cmd->add_option("--animation", opt->animation, "animation name or index (default: the first)");
  cmd->add_option("--fps", opt->fps, "frames per second")->check(NumberIn(0.0, 10000.0, true));
  CLI::Option* skinning = cmd->add_option("--skinning", opt->skinning, "lbs or dqs")->check(CLI::IsMember({"lbs", "dqs"}));
  CLI::Option* rig_option = cmd->add_option(
      "--rig", opt->rig, "rig file (NAME.rig.json, docs/rig.md): bake the rig's result, secondary motion simulated at its own step");
  skinning->excludes(rig_option);
  cmd->add_flag("--allow-changed-character", opt->allow_changed,
                "with --rig: bind even when the character's SHA-256 differs from the rig file's");
  cmd->add_option("-o,--output", opt->out, "output (.glb binary, .gltf with an embedded buffer), written atomically")
      ->required()
      ->check(CLI::Validator(
          [](std::string& name) -> std::string {
            return rig::IsBakeOutputName(name) ? std::string() : "expected a .glb or .gltf file name, got \"" + name + "\"";
          },
          "", "GLTF_NAME"));
  cmd->add_option("--mode", opt->mode,
                  "dense: every vertex of every frame (float); sparse: only the vertices that moved more than --tolerance, "
                  "deltas quantised to int16 (KHR_mesh_quantization); skin: the skin and the joints sampled at every frame (LINEAR), "
                  "plus per frame a sparse corrective target of the vertices farther than --tolerance from LBS (DQS, --rig); "
                  "the source's morph targets stay morph targets with their sampled weights")
      ->check(CLI::IsMember({"dense", "sparse", "skin"}))
      ->capture_default_str();
  CLI::Option* tolerance = cmd->add_option(
      "--tolerance", opt->tolerance,
      "with --mode sparse: a vertex that moved at most this far (world units) stores no delta; with --mode skin: a vertex "
      "at most this far from LBS stores no corrective (default: 1e-4 of the diagonal of the first frame's bounding box)");
  tolerance->check(NumberIn(0.0, 1e30, false));
  CLI::Option* normal_tolerance = cmd->add_option(
      "--normal-tolerance", opt->normal_tolerance,
      "with --mode sparse or skin: a vertex is also kept when its unit normal turned farther than this (the chord between "
      "unit normals, about the angle in radians) from the first frame's (sparse) or from LBS's (skin); 2: by position only");
  normal_tolerance->check(NumberIn(0.0, 2.0, false))->capture_default_str();
  cmd->add_flag("--meshopt", opt->meshopt,
                "compress the buffer (not images) with EXT_meshopt_compression, lossless; players need the extension");
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(ThreadCount());
  cmd->add_flag("-q,--quiet", opt->quiet, "no progress bar");
  cmd->callback([opt, anim, tolerance, normal_tolerance, exit_code] {
    *exit_code = RunGuarded([&] {
      if (tolerance->count() > 0 && opt->mode == "dense")
        throw core::InputError("--tolerance: only with --mode sparse or skin (a dense bake keeps every vertex)");
      if (normal_tolerance->count() > 0 && opt->mode == "dense")
        throw core::InputError("--normal-tolerance: only with --mode sparse or skin (a dense bake keeps every vertex)");
      core::ThreadPool pool(opt->threads);
      const rig::LoadedRig loaded = LoadCharacterAndRig(opt->file, opt->rig, opt->allow_changed, pool);
      const rig::LoadedCharacter& character = loaded.character;
      rig::BakeOptions bake;
      if (!opt->rig.empty()) bake.rig = &loaded.rig;
      bake.animation = ResolveAnimation(character, opt->animation, anim->count() > 0);
      bake.fps = opt->fps;
      bake.skinning = ParseSkinning(opt->skinning);
      bake.mode = opt->mode == "sparse" ? rig::BakeMode::kSparse : opt->mode == "skin" ? rig::BakeMode::kSkin : rig::BakeMode::kDense;
      bake.tolerance = tolerance->count() > 0 ? opt->tolerance : -1.0;
      bake.normal_tolerance = opt->normal_tolerance;
      bake.meshopt = opt->meshopt;
      const bool tty = !opt->quiet && isatty(fileno(stderr));
      if (tty)
        bake.progress = [](int done, int total) {
          const int width = 40, filled = total > 0 ? done * width / total : width;
          std::fprintf(stderr, "\rbaking [%s%s] %d/%d frames", std::string(static_cast<std::size_t>(filled), '#').c_str(),
                       std::string(static_cast<std::size_t>(width - filled), ' ').c_str(), done, total);
          if (done == total) std::fprintf(stderr, "\n");
          std::fflush(stderr);
        };
      const rig::BakeSummary s = rig::BakeGltf(character, bake, opt->out, pool);
      std::cerr << "exo: baked " << s.frames << " frames of " << s.primitives << " primitives ("
                << s.duration_in_seconds << " s) into " << opt->out << " (" << s.bytes << " bytes";
      if (bake.mode == rig::BakeMode::kSkin)
        std::cerr << ", " << s.channels << " joint channels, " << s.targets << " corrective targets, " << s.morph_targets
                  << " morph targets kept";
      if (bake.mode != rig::BakeMode::kDense) std::cerr << ", " << s.deltas << " vertex deltas, tolerance " << s.tolerance;
      std::cerr << ")\n";
      return 0;
    });
  });
}

}  // namespace exo::cli
