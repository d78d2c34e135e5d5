// exo fit CHAR.glb --rig R.rig.json --targets T.json -o FITTED.rig.json [--report FIT.json]
//         [--threads N] — fits pose-space correctives to target meshes (docs/fit.md).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>

#include "character_args.h"
#include "commands.h"
#include "number_checks.h"
#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"
#include "exo/core/offline/spec_node.h"
#include "exo/rig/offline/fit.h"
#include "exo/rig/offline/node_names.h"
#include "exo/rig/offline/pose_file.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"

namespace exo::cli {

namespace {

namespace fs = std::filesystem;

struct Example {
  std::string name;
  std::optional<core::SpecNode> node;
  fs::path pose, target;
  std::string animation;
  bool animated = false;
  double time = 0.0;
  rig::PoseFile pose_file;
  std::string morph;          // "target": {"morph": NAME, "weight": w}
  double morph_weight = 1.0;
  std::vector<Eigen::Vector3d> positions;
};

struct Targets {
  std::vector<Example> examples;
  rig::FitOptions options;
  std::map<std::string, std::vector<std::string>> features;  // layer → feature joints
  rig::RbfKernel kernel = rig::RbfKernel::kLinear;
  double radius = 1.0;
  bool include_rest = true;
};

Targets ReadTargets(const fs::path& file) {
  Targets t;
  const core::SpecNode root = core::ReadSpecFile(file);
  root.ExpectObject();
  const core::SpecNode examples = root["examples"];
  if (examples.ArraySize() == 0) examples.Fail("at least one example");
  for (std::size_t i = 0; i < examples.ArraySize(); ++i) {
    const core::SpecNode n = examples.At(i);
    n.ExpectObject();
    Example e;
    e.node = n;
    e.name = n.Has("name") ? n["name"].String() : "example_" + std::to_string(i);
    if (auto p = n.Find("pose")) {
      e.pose = p->Path();
      e.pose_file = rig::ReadPoseFile(e.pose);
    }
    if (auto a = n.Find("animation")) {
      e.animated = true;
      e.animation = a->json().is_number_integer() ? std::to_string(a->Integer()) : a->String();
    }
    if (auto tm = n.Find("time")) {
      e.animated = true;
      e.time = tm->Number();
    }
    const core::SpecNode target = n["target"];
    if (target.json().is_object()) {
      // A morph target of the character by name, resolved once the character is loaded.
      target.ExpectObject();
      e.morph = target["morph"].String();
      if (e.morph.empty()) target["morph"].Fail("expected a morph target's name");
      e.morph_weight = target.Number("weight", 1.0);
      if (!std::isfinite(e.morph_weight)) target["weight"].Fail("must be a finite number");
      target.Finish();
      e.target = "morph " + e.morph;
    } else {
      e.target = target.Path();
      const core::ObjMesh mesh = core::ReadObj(e.target);
      e.positions.resize(static_cast<std::size_t>(mesh.positions.rows()));
      for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v) {
        e.positions[static_cast<std::size_t>(v)] = mesh.positions.row(v).transpose().cast<double>();
        if (!e.positions[static_cast<std::size_t>(v)].allFinite()) target.Fail(e.target.string() + ": vertex " + std::to_string(v) + " is not finite");
      }
    }
    n.Finish();
    t.examples.push_back(std::move(e));
  }
  if (auto w = root.Find("weights")) {
    w->ExpectObject();
    t.options.smoothness = w->Number("smoothness", 0.0);
    t.options.magnitude = w->Number("magnitude", 0.0);
    t.options.huber = w->Number("huber", 0.0);
    t.options.volume = w->Number("volume", 0.0);
    t.options.fold = w->Number("fold", 0.0);
    if (t.options.smoothness < 0.0 || t.options.magnitude < 0.0 || t.options.huber < 0.0 || t.options.volume < 0.0 || t.options.fold < 0.0)
      w->Fail("weights must be ≥ 0");
    t.options.fold_epsilon = w->Number("fold_epsilon", t.options.fold_epsilon);
    if (!(t.options.fold_epsilon > 0.0 && t.options.fold_epsilon <= 0.5)) (*w)["fold_epsilon"].Fail("must be in (0, 0.5]");
    t.options.fold_samples = static_cast<int>(w->Integer("fold_samples", t.options.fold_samples));
    if (t.options.fold_samples < 1 || t.options.fold_samples > 8) (*w)["fold_samples"].Fail("must be 1 to 8");
    w->Finish();
  }
  if (auto s = root.Find("solver")) {
    s->ExpectObject();
    const std::string ls = s->Choice("linear_solver", {"sparse_normal_cholesky", "dense_qr", "dense_normal_cholesky", "cgnr"},
                                     "sparse_normal_cholesky");
    t.options.linear_solver = ls == "dense_qr"                ? rig::FitLinearSolver::kDenseQr
                              : ls == "dense_normal_cholesky" ? rig::FitLinearSolver::kDenseNormalCholesky
                              : ls == "cgnr"                  ? rig::FitLinearSolver::kConjugateGradients
                                                              : rig::FitLinearSolver::kSparseNormalCholesky;
    t.options.max_iterations = static_cast<int>(s->Integer("max_iterations", t.options.max_iterations));
    t.options.outer_iterations = static_cast<int>(s->Integer("outer_iterations", t.options.outer_iterations));
    t.options.function_tolerance = s->Number("function_tolerance", t.options.function_tolerance);
    t.options.gradient_tolerance = s->Number("gradient_tolerance", t.options.gradient_tolerance);
    t.options.parameter_tolerance = s->Number("parameter_tolerance", t.options.parameter_tolerance);
    if (t.options.max_iterations < 1 || t.options.outer_iterations < 1) s->Fail("iterations must be ≥ 1");
    s->Finish();
  }
  if (auto l = root.Find("layers"))
    for (std::size_t i = 0; i < l->ArraySize(); ++i) t.options.layers.push_back(l->At(i).String());
  if (auto f = root.Find("features")) {
    f->ExpectObject();
    for (auto it = f->json().begin(); it != f->json().end(); ++it) {
      const core::SpecNode joints = (*f)[it.key()];
      std::vector<std::string>& list = t.features[it.key()];
      for (std::size_t i = 0; i < joints.ArraySize(); ++i) list.push_back(joints.At(i).String());
      if (list.empty()) joints.Fail("at least one joint");
    }
    f->Finish();
  }
  const std::string kernel = root.Choice("kernel", {"linear", "cubic", "gaussian"}, "linear");
  t.kernel = kernel == "cubic" ? rig::RbfKernel::kCubic : kernel == "gaussian" ? rig::RbfKernel::kGaussian : rig::RbfKernel::kLinear;
  t.radius = root.Number("radius", 1.0);
  if (!(t.radius > 0.0)) root["radius"].Fail("must be > 0");
  t.include_rest = root.Bool("include_rest", true);
  root.Finish();
  return t;
}

nlohmann::json ErrorJson(const rig::FitError& e, double diagonal) {
  return {{"rms", e.rms}, {"max", e.max}, {"rms_relative", diagonal > 0 ? e.rms / diagonal : 0.0}, {"max_relative", diagonal > 0 ? e.max / diagonal : 0.0}};
}

}  // namespace

void AddFitCommand(CLI::App& app, int* exit_code) {
  struct Options {
    std::string file, rig, targets, out, report;
    int threads = 0;
    bool allow_changed = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("fit", "Fit pose-space correctives of a rig's lattices to target meshes (docs/fit.md)");
  cmd->add_option("file", opt->file, "glTF file (.gltf or .glb)")->required();
  cmd->add_option("--rig", opt->rig, "rig file (NAME.rig.json); its own correctives are replaced")->required();
  cmd->add_option("--targets", opt->targets, "examples: poses and target OBJs (docs/fit.md)")->required();
  cmd->add_option("-o,--output", opt->out, "the fitted rig file, written atomically")->required();
  cmd->add_option("--report", opt->report, "JSON report: per example the error before and after and the solver summary");
  cmd->add_option("--threads", opt->threads, "worker threads (0: all cores)")->check(ThreadCount());
  cmd->add_flag("--allow-changed-character", opt->allow_changed, "bind even when the character's SHA-256 differs");
  cmd->callback([opt, exit_code] {
    *exit_code = RunGuarded([&] {
      const auto start = std::chrono::steady_clock::now();
      core::ThreadPool pool(opt->threads);
      // The targets first: a bad one fails before the binding.
      Targets targets = ReadTargets(opt->targets);
      targets.options.threads = std::max(1, pool.thread_count());
      rig::LoadedRig loaded = LoadCharacterAndRig(opt->file, opt->rig, opt->allow_changed, pool);
      const rig::Scene& scene = loaded.character.scene;
      // Fit against the rig without correctives: the fitted offsets are the whole correction.
      rig::RigDefinition definition = loaded.definition;
      definition.correctives.clear();
      const rig::Rig rig = loaded.definition.correctives.empty() ? std::move(loaded.rig) : rig::BuildRig(scene, definition, {}, pool);
      const std::size_t V = rig.vertex_count;
      const core::Bounds3f bounds = core::ComputeBounds(rig.rest_positions);
      const double diagonal = static_cast<double>((bounds.max - bounds.min).norm());
      const rig::NodeNames nodes(scene);

      std::vector<std::vector<std::string>> morph_names;
      if (std::any_of(targets.examples.begin(), targets.examples.end(), [](const Example& e) { return !e.morph.empty(); }))
        morph_names = rig::ReadMorphTargetNames(opt->file);
      nlohmann::json report = nlohmann::json::object();
      nlohmann::json examples = nlohmann::json::array();
      std::vector<std::vector<Eigen::Vector3d>> offsets;
      std::vector<std::vector<rig::Transform>> poses;
      bool converged = true;
      for (std::size_t i = 0; i < targets.examples.size(); ++i) {
        Example& e = targets.examples[i];
        const std::string where = opt->targets + ": examples[" + std::to_string(i) + "].target (" + e.target.string() + ")";
        rig::ScenePose pose;
        pose.Resize(scene);
        const std::int32_t a = e.animated ? ResolveAnimation(loaded.character, e.animation, !e.animation.empty()) : -1;
        rig::EvaluatePose(scene, a >= 0 ? &scene.animations[static_cast<std::size_t>(a)] : nullptr,
                          static_cast<float>(std::clamp(e.time, -1e30, 1e30)), pose);
        if (!e.pose.empty()) {
          rig::CheckPoseJoints(e.pose_file, scene);
          rig::ApplyPose(e.pose_file, scene, pose.locals);
        }
        if (!e.morph.empty())
          e.positions = rig::MorphTargetShape(scene, morph_names, pose.locals, e.morph, e.morph_weight, rig.skinning,
                                              pool, opt->targets + ": examples[" + std::to_string(i) + "].target.morph");
        if (e.positions.size() != V)
          e.node->FailAt(".target", e.target.string() + " has " + std::to_string(e.positions.size()) + " vertices, the character's skin " +
                                        std::to_string(V) + " (exo pose's order)");
        const rig::FitResult fit = rig::FitCorrectives(rig, pose.locals, e.positions, targets.options, pool, where);
        converged = converged && fit.summary.converged;
        std::cerr << "exo fit: " << e.name << ": rms " << fit.before.rms << " → " << fit.after.rms << " (" << fit.summary.iterations
                  << " iterations, " << fit.summary.termination << ")\n";
        nlohmann::json volumes = nlohmann::json::array();
        for (const rig::FitVolume& v : fit.volumes)
          volumes.push_back({{"triangles", v.triangles},
                             {"target", v.target},
                             {"before", v.before},
                             {"after", v.after},
                             {"after_relative_error", v.target != 0.0 ? v.after / v.target - 1.0 : 0.0}});
        examples.push_back({{"name", e.name},
                            {"target", e.target.string()},
                            {"before", ErrorJson(fit.before, diagonal)},
                            {"after", ErrorJson(fit.after, diagonal)},
                            {"min_det_j", {{"before", fit.min_det_before}, {"after", fit.min_det_after}}},
                            {"volumes", volumes},
                            {"ceres",
                             {{"iterations", fit.summary.iterations},
                              {"outer_iterations", fit.summary.outer_iterations},
                              {"termination", fit.summary.termination},
                              {"converged", fit.summary.converged},
                              {"initial_cost", fit.summary.initial_cost},
                              {"final_cost", fit.summary.final_cost},
                              {"seconds", fit.summary.seconds},
                              {"parameters", fit.summary.parameters},
                              {"residuals", fit.summary.residuals},
                              {"report", fit.summary.report}}}});
        offsets.push_back(fit.offsets);
        poses.push_back(pose.locals);
      }

      // One corrective set per fitted lattice layer, over its joints' rotations.
      std::vector<std::string> layers = targets.options.layers;
      if (layers.empty())
        for (const rig::RigLayer& l : rig.layers)
          if (l.kind == rig::LayerKind::kLattice || l.kind == rig::LayerKind::kCage || l.kind == rig::LayerKind::kPolyline)
            layers.push_back(l.name);
      for (const std::string& name : layers) {
        const auto it = std::find_if(rig.layers.begin(), rig.layers.end(), [&](const rig::RigLayer& l) { return l.name == name; });
        const auto def = std::find_if(definition.layers.begin(), definition.layers.end(), [&](const rig::LayerDef& l) { return l.name == name; });
        if (it == rig.layers.end() || def == definition.layers.end()) continue;
        rig::CorrectiveDef c;
        c.layer = name;
        c.kernel = targets.kernel;
        c.radius = targets.radius;
        auto f = targets.features.find(name);
        std::vector<std::int32_t> joints;
        if (f != targets.features.end()) {
          c.joints = f->second;
          for (std::size_t j = 0; j < c.joints.size(); ++j) {
            std::string why;
            const std::int32_t index = nodes.Find(c.joints[j], &why);
            if (index < 0) throw core::InputError(opt->targets + ": features." + name + "[" + std::to_string(j) + "]: " + why);
            joints.push_back(index);
          }
        } else {
          // By default the layer's joint, its parent and its children: the rotations that bend the
          // skin around it (a joint that never moves only adds constant features).
          const std::int32_t j = nodes.Find(def->joint);
          if (j >= 0) {
            const auto& parents = rig.skeleton.parents;
            if (parents[static_cast<std::size_t>(j)] >= 0) joints.push_back(parents[static_cast<std::size_t>(j)]);
            joints.push_back(j);
            for (std::size_t k = 0; k < parents.size(); ++k)
              if (parents[k] == j) joints.push_back(static_cast<std::int32_t>(k));
          }
          for (std::int32_t k : joints) c.joints.push_back(nodes.Reference(k));
        }
        if (joints.empty()) continue;
        bool has_rest = false;
        for (std::size_t e = 0; e < offsets.size(); ++e) {
          c.features.push_back(rig::PoseFeatures(rig.skeleton, poses[e], joints));
          has_rest = has_rest || std::all_of(c.features.back().begin(), c.features.back().end(), [](double x) { return std::abs(x) < 1e-9; });
          c.offsets.emplace_back(offsets[e].begin() + it->point_begin, offsets[e].begin() + it->point_end);
        }
        if (targets.include_rest && !has_rest) {
          c.features.emplace_back(3 * joints.size(), 0.0);
          c.offsets.emplace_back(it->point_end - it->point_begin, Eigen::Vector3d::Zero());
        }
        definition.correctives.push_back(std::move(c));
      }
      // The character as seen from the output's folder.
      const fs::path out = fs::absolute(opt->out);
      definition.character = fs::relative(fs::absolute(opt->file), out.parent_path());
      rig::WriteRigFile(out, definition);
      report["examples"] = examples;
      report["converged"] = converged;
      report["vertices"] = V;
      report["control_points"] = rig.point_count();
      report["bounding_box_diagonal"] = diagonal;
      report["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      report["options"] = {{"smoothness", targets.options.smoothness},
                           {"magnitude", targets.options.magnitude},
                           {"huber", targets.options.huber},
                           {"volume", targets.options.volume},
                           {"fold", targets.options.fold},
                           {"fold_epsilon", targets.options.fold_epsilon},
                           {"fold_samples", targets.options.fold_samples},
                           {"linear_solver", rig::ToString(targets.options.linear_solver)},
                           {"max_iterations", targets.options.max_iterations},
                           {"outer_iterations", targets.options.outer_iterations},
                           {"kernel", rig::ToString(targets.kernel)}};
      if (!opt->report.empty()) core::WriteFileAtomically(opt->report, report.dump(2) + "\n");
      // The before/after table (stdout).
      std::printf("%-16s %12s %12s %12s %12s %6s  %s\n", "example", "rms before", "rms after", "max before", "max after", "iters",
                  "termination");
      for (const nlohmann::json& e : examples)
        std::printf("%-16s %12.4e %12.4e %12.4e %12.4e %6d  %s\n", e["name"].get<std::string>().c_str(), e["before"]["rms"].get<double>(),
                    e["after"]["rms"].get<double>(), e["before"]["max"].get<double>(), e["after"]["max"].get<double>(),
                    e["ceres"]["iterations"].get<int>(), e["ceres"]["termination"].get<std::string>().c_str());
      std::printf("(%zu vertices, %zu control points, bounding box diagonal %.4g; wrote %s)\n", V, rig.point_count(), diagonal,
                  opt->out.c_str());
      if (!converged) std::cerr << "exo fit: warning: a solve did not converge (its best result is written)\n";
      return converged ? 0 : 3;
    });
  });
}

}  // namespace exo::cli
