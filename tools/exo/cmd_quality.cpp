// exo quality FILE.gltf (--animation NAME|INDEX | --time SECONDS) [--json] — how LBS and DQS keep
// the character's shape at a pose: volume ratios of closed components, distance-to-bone-chain
// ratios around each joint, self-intersecting triangle pairs, the largest dihedral change
// (exo/rig/offline/quality.h, docs/quality.md).
#include <cmath>
#include <iostream>
#include <numbers>

#include <nlohmann/json.hpp>

#include "commands.h"
#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/quality.h"

namespace exo::cli {

std::int32_t ResolveAnimation(const rig::LoadedCharacter& character, const std::string& key, bool given);

namespace {

constexpr double kDegrees = 180.0 / std::numbers::pi;

nlohmann::json SummaryJson(const rig::QualitySummary& q) {
  nlohmann::json components = nlohmann::json::array();
  for (const auto& c : q.components)
    components.push_back({{"triangles", c.triangles}, {"closed", c.closed}, {"rest_volume", c.rest_volume},
                          {"posed_volume", c.posed_volume}, {"ratio", c.closed ? nlohmann::json(c.ratio) : nlohmann::json()}});
  nlohmann::json joints = nlohmann::json::array();
  for (const auto& j : q.joints)
    joints.push_back({{"joint", j.name}, {"index", j.joint}, {"vertices", j.vertices}, {"min", j.min}, {"p05", j.p05},
                      {"max", j.max}, {"min_vertex", j.min_vertex}, {"max_vertex", j.max_vertex}});
  nlohmann::json pairs = nlohmann::json::array();
  for (const auto& [a, b] : q.intersecting_triangles) pairs.push_back({a, b});
  return {{"volume", {{"closed_components", q.closed_components},
                      {"min_ratio", q.closed_components ? nlohmann::json(q.min_volume_ratio) : nlohmann::json()},
                      {"max_ratio", q.closed_components ? nlohmann::json(q.max_volume_ratio) : nlohmann::json()},
                      {"components", components}}},
          {"distance", {{"min_ratio", q.joints.empty() ? nlohmann::json() : nlohmann::json(q.min_distance_ratio)},
                        {"max_ratio", q.joints.empty() ? nlohmann::json() : nlohmann::json(q.max_distance_ratio)},
                        {"joints", joints}}},
          {"self_intersections", {{"pairs", q.intersecting_pairs}, {"first_pairs", pairs}}},
          {"dihedral", {{"interior_edges", q.interior_edges}, {"max_change_degrees", q.max_dihedral_change * kDegrees},
                        {"edge", {q.max_dihedral_edge[0], q.max_dihedral_edge[1]}}}}};
}

void PrintSummary(const std::string& title, const rig::QualitySummary& q) {
  std::cout << title << "\n";
  std::cout << "  volume: " << q.closed_components << " closed component(s) of " << q.components.size();
  if (q.closed_components) std::cout << ", ratio min " << q.min_volume_ratio << " max " << q.max_volume_ratio;
  std::cout << "\n";
  for (const auto& j : q.joints)
    std::cout << "  joint " << (j.name.empty() ? "#" + std::to_string(j.joint) : j.name) << ": " << j.vertices
              << " vertices, distance ratio min " << j.min << " p05 " << j.p05 << " max " << j.max << "\n";
  if (q.joints.empty()) std::cout << "  joints: none with a parent bone and a child bone\n";
  std::cout << "  self-intersections: " << q.intersecting_pairs << " triangle pair(s)\n";
  std::cout << "  dihedral: largest change " << q.max_dihedral_change * kDegrees << " degrees over "
            << q.interior_edges << " interior edges\n";
}

}  // namespace

void AddQualityCommand(CLI::App& app, int* exit_code) {
  struct Options {
    std::string file, animation;
    double time = 0.0;
    bool json = false;
    int threads = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("quality", "Measure how LBS and DQS keep a glTF character's shape at a pose: volume, "
                                                 "distance to the bones, self-intersections, dihedral angles");
  cmd->add_option("file", opt->file, "glTF file (.gltf or .glb)")->required();
  CLI::Option* anim = cmd->add_option("--animation", opt->animation, "animation name or index (default with --time: the first)");
  CLI::Option* time = cmd->add_option("--time", opt->time, "seconds into the animation (clamped to its keys)")->check(CLI::Number);
  cmd->add_flag("--json", opt->json, "print one JSON object on stdout");
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  cmd->callback([opt, anim, time, exit_code] {
    *exit_code = RunGuarded([&] {
      const rig::LoadedCharacter character = rig::LoadGltf(opt->file);
      const rig::Scene& scene = character.scene;
      for (const auto& w : character.warnings) std::cerr << "exo: warning: " << w << "\n";
      if (anim->count() == 0 && time->count() == 0)
        throw core::InputError(opt->file + ": no pose given (--animation NAME and/or --time SECONDS)");
      if (scene.animations.empty()) throw core::InputError(opt->file + ": no animations");
      const std::int32_t a = ResolveAnimation(character, opt->animation, anim->count() > 0);
      const rig::Animation& animation = scene.animations[static_cast<std::size_t>(a)];
      const float t = static_cast<float>(std::clamp(opt->time, -1e30, 1e30));
      rig::ScenePose pose;
      pose.Resize(scene);
      rig::EvaluatePose(scene, &animation, t, pose);
      core::ThreadPool pool(opt->threads);
      const std::pair<const char*, rig::SkinningMethod> methods[] = {{"lbs", rig::SkinningMethod::kLinear},
                                                                     {"dqs", rig::SkinningMethod::kDualQuaternion}};
      nlohmann::json out = {{"file", opt->file}, {"animation", animation.name.empty() ? nlohmann::json(a) : nlohmann::json(animation.name)},
                            {"time", t}};
      bool header = false;
      for (const auto& [name, method] : methods) {
        const rig::SceneQualityData data = rig::GatherSceneQuality(scene, pose, method, pool);
        const rig::QualitySummary q = rig::MeasureQuality(data.Input(data.posed));
        if (!header) {
          out["vertices"] = data.rest.rows();
          out["triangles"] = data.triangles.size() / 3;
          if (!opt->json)
            std::cout << opt->file << ": animation " << out["animation"].dump() << " at t = " << t << " s; "
                      << data.rest.rows() << " vertices, " << data.triangles.size() / 3 << " triangles\n";
          header = true;
        }
        if (opt->json)
          out[name] = SummaryJson(q);
        else
          PrintSummary(std::string(name == std::string("lbs") ? "LBS" : "DQS"), q);
      }
      if (opt->json) std::cout << out.dump(2) << "\n";
      return 0;
    });
  });
}

}  // namespace exo::cli
