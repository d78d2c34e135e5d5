// exo pose FILE.gltf [--animation NAME|INDEX] [--time SECONDS] [--skinning lbs|dqs] -o OUT.obj
#include <algorithm>
#include <iostream>

#include "commands.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"
#include "exo/rig/offline/gltf.h"

namespace exo::cli {

std::int32_t ResolveAnimation(const rig::LoadedCharacter& character, const std::string& key, bool given) {
  const rig::Scene& scene = character.scene;
  if (!given) return scene.animations.empty() ? -1 : 0;
  const std::int32_t a = scene.FindAnimation(key);
  if (a < 0) {
    std::string names;
    for (std::size_t i = 0; i < scene.animations.size(); ++i)
      names += (i ? ", " : "") + std::to_string(i) + (scene.animations[i].name.empty() ? "" : " \"" + scene.animations[i].name + "\"");
    throw core::InputError(character.file.string() + ": no animation \"" + key + "\" (animations: " +
                           (names.empty() ? "none" : names) + ")");
  }
  return a;
}

rig::SkinningMethod ParseSkinning(const std::string& s) {
  return s == "dqs" ? rig::SkinningMethod::kDualQuaternion : rig::SkinningMethod::kLinear;
}

void AddPoseCommand(CLI::App& app, int* exit_code) {
  struct Options {
    std::string file, animation, skinning = "lbs", out;
    double time = 0.0;
    int threads = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("pose", "Write every mesh of a glTF's default scene, posed at a time, as one OBJ (world space)");
  cmd->add_option("file", opt->file, "glTF file (.gltf or .glb)")->required();
  CLI::Option* anim = cmd->add_option("--animation", opt->animation,
                                      "animation name or index (default with --time: the first; with neither: the rest pose)");
  CLI::Option* time = cmd->add_option("--time", opt->time, "seconds into the animation (clamped to its keys)")->check(CLI::Number);
  cmd->add_option("--skinning", opt->skinning, "lbs or dqs")->check(CLI::IsMember({"lbs", "dqs"}));
  cmd->add_option("-o,--output", opt->out, "output mesh (.obj), written atomically")->required();
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  cmd->callback([opt, anim, time, exit_code] {
    *exit_code = RunGuarded([&] {
      const rig::LoadedCharacter character = rig::LoadGltf(opt->file);
      const rig::Scene& scene = character.scene;
      for (const auto& w : character.warnings) std::cerr << "exo: warning: " << w << "\n";
      // No --animation and no --time: the rest pose. --time alone: the first animation.
      const bool animated = anim->count() > 0 || time->count() > 0;
      const std::int32_t a = animated ? ResolveAnimation(character, opt->animation, anim->count() > 0) : -1;
      rig::ScenePose pose;
      pose.Resize(scene);
      rig::EvaluatePose(scene, a >= 0 ? &scene.animations[static_cast<std::size_t>(a)] : nullptr,
                        static_cast<float>(std::clamp(opt->time, -1e30, 1e30)), pose);
      core::ThreadPool pool(opt->threads);
      const core::Mesh mesh = rig::PosedMesh(scene, pose, ParseSkinning(opt->skinning), pool);
      core::WriteObj(mesh, std::filesystem::path(opt->out));
      return 0;
    });
  });
}

}  // namespace exo::cli
