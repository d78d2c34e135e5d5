// The fitting suite of `exo bench`: pose-space correctives fitted to targets at 10 example poses of
// the 10,000-vertex procedural tube figure (exo/rig/offline/procedural.h), then checked at poses
// between the examples.
//
// The targets are the skin of a "sculpted" rig: the fitted rig's own lattices (joint lattices at
// the elbows and knees, contact off) with a creasing muscle on each, driven through a curve by its
// joint's bend, which the fitted rig lacks. The examples bend the elbows and knees by 10° to 118°;
// the held-out poses lie half-way between.
//
// Record:
//   {"kernel": "fit", "examples": 10, "vertices", "control_points", "threads", "seconds",
//    "rms_before", "rms_after",  (over the examples)
//    "held_out_poses", "held_out_rms_uncorrected", "held_out_rms_corrected", "held_out_removed",
//    "corrective_floats", "blend_shape_floats"}
// seconds: the 10 fits (examples spread over the threads, one Ceres thread each), the median of
// up to 3 runs; ceres_seconds: the Ceres solves' own time in the last run (summed over examples); held_out_removed = 1 − corrected / uncorrected (the target: ≥ 0.5);
// corrective_floats = 3 per control point per example, blend_shape_floats = 3 per vertex per
// example (per-vertex pose-space blend shapes).
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>

#include "bench.h"
#include "exo/core/parallel.h"
#include "exo/rig/offline/fit.h"
#include "exo/rig/offline/procedural.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/rig.h"

namespace exo::cli {
namespace {

constexpr int kExamples = 10;
const std::array<std::array<const char*, 3>, 4> kJoints = {{{"elbow_L", "shoulder_L", "wrist_L"},
                                                           {"elbow_R", "shoulder_R", "wrist_R"},
                                                           {"knee_L", "hip_L", "ankle_L"},
                                                           {"knee_R", "hip_R", "ankle_R"}}};

struct Figure {
  std::map<std::string, std::int32_t> index;
  std::vector<Eigen::Vector3d> world;
  std::map<std::string, double> radius;
  Eigen::Vector3d at(const std::string& j) const { return world[static_cast<std::size_t>(index.at(j))]; }
};

Figure Joints(const rig::Scene& scene) {
  Figure f;
  const rig::Skeleton& s = scene.skeleton;
  for (std::size_t j = 0; j < s.names.size(); ++j) {
    f.index[s.names[j]] = static_cast<std::int32_t>(j);
    const Eigen::Vector3d t = s.rest[j].translation.cast<double>();  // rest rotations are identity
    f.world.push_back(s.parents[j] < 0 ? t : Eigen::Vector3d(f.world[static_cast<std::size_t>(s.parents[j])] + t));
  }
  for (const rig::TubeFigureLimb& limb : rig::TubeFigureLimbs()) {
    const Eigen::Vector3d a = f.at(limb.chain.front());
    const double length = (f.at(limb.chain.back()) - a).norm();
    for (const std::string& j : limb.chain)
      f.radius[j] = limb.radius_root + (limb.radius_end - limb.radius_root) * (f.at(j) - a).norm() / length;
  }
  return f;
}

// Joint lattices at the elbows and knees (3 × 3 × 9 control points each), contact off; `crease` > 0
// adds the sculpted creasing muscle.
rig::RigDefinition FitRig(const Figure& f, double crease) {
  rig::RigDefinition def;
  def.source = "fit-bench.rig.json";
  for (const auto& [joint, parent, child] : kJoints) {
    const double r = f.radius.at(joint);
    const Eigen::Vector3d j = f.at(joint), u = (f.at(child) - j).normalized(), up = (j - f.at(parent)).normalized();
    const Eigen::Vector3d from = j - 1.5 * r * up, to = j + 1.5 * r * u, axis = (to - from).normalized();
    const Eigen::Vector3d helper = std::abs(axis.y()) < 0.9 ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d s = helper.cross(axis).normalized(), t = axis.cross(s);
    rig::LayerDef l;
    l.name = std::string(joint) + "_lattice";
    l.kind = rig::LayerDefKind::kJointLattice;
    l.joint = joint;
    l.contact = l.preserve_volume = false;
    l.lattice.origin = from - 1.1 * r * s - 1.1 * r * t;
    l.lattice.axes.col(0) = 2.2 * r * s;
    l.lattice.axes.col(1) = 2.2 * r * t;
    l.lattice.axes.col(2) = to - from;
    l.lattice.divisions = {2, 2, 8};
    l.lattice.degree = {2, 2, 3};
    if (crease > 0.0) {
      rig::MuscleDef m;
      m.name = "creasing";
      m.value = crease;
      m.driver.joint = joint;
      m.driver.curve_x = {0.0, 1.0, 2.2};
      m.driver.curve_y = {0.0, 0.35, 1.0};
      l.muscles.push_back(m);
    }
    def.layers.push_back(l);
  }
  return def;
}

Eigen::Quaternionf About(const Eigen::Vector3f& axis, float degrees) {
  return Eigen::Quaternionf(Eigen::AngleAxisf(degrees * std::numbers::pi_v<float> / 180.0f, axis.normalized()));
}

// Example e (e may be fractional: held-out poses) bends the elbows and knees by 10° + 12°·e.
std::vector<rig::Transform> Pose(const rig::Scene& scene, const Figure& f, double e) {
  std::vector<rig::Transform> locals = scene.skeleton.rest;
  const float a = static_cast<float>(10.0 + 12.0 * e);
  auto set = [&](const char* name, const Eigen::Quaternionf& q) { locals[static_cast<std::size_t>(f.index.at(name))].rotation = q; };
  set("elbow_L", About({0, 0, 1}, a));
  set("elbow_R", About({0, 0, 1}, -a));
  set("knee_L", About({1, 0, 0}, 0.8f * a));
  set("knee_R", About({1, 0, 0}, 0.8f * a));
  set("shoulder_L", About({1, 0, 0}, 0.25f * a));
  set("hip_R", About({1, 0, 0}, -0.2f * a));
  return locals;
}

std::vector<Eigen::Vector3d> Skin(const rig::Rig& rig, const std::vector<rig::Transform>& locals, core::TaskRunner& runner) {
  rig::RigInstance in;
  in.Resize(rig, false);
  in.locals = locals;
  rig::EvaluateRig(rig, in, 0.0, runner);
  std::vector<Eigen::Vector3d> out(rig.vertex_count);
  for (std::size_t v = 0; v < out.size(); ++v) out[v] = in.positions()[v].cast<double>();
  return out;
}

double Rms(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) { return rig::MeasureFitError(a, b).rms; }

}  // namespace

void RunFitBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  core::ThreadPool bind_pool(0);
  rig::TubeFigureOptions fo;
  fo.vertices = 10000;
  const rig::Scene scene = rig::MakeTubeFigure(fo);
  const Figure f = Joints(scene);
  const rig::RigDefinition def = FitRig(f, 0.0);
  const rig::Rig rig = rig::BuildRig(scene, def, {}, bind_pool);
  const rig::Rig sculpted = rig::BuildRig(scene, FitRig(f, 0.6), {}, bind_pool);
  std::vector<std::vector<rig::Transform>> poses;
  std::vector<std::vector<Eigen::Vector3d>> targets;
  for (int e = 0; e < kExamples; ++e) {
    poses.push_back(Pose(scene, f, e));
    targets.push_back(Skin(sculpted, poses.back(), bind_pool));
  }
  rig::FitOptions options;
  options.threads = 1;
  for (int threads : o.threads) {
    core::ThreadPool pool(threads);
    std::vector<rig::FitResult> fits(kExamples);
    const double seconds = MedianSeconds(std::min(o.repeats, 3), [&] {
      // Examples over the threads; each example's rig evaluation and Ceres solve on its thread.
      pool.ParallelFor(kExamples, 1, [&](std::size_t b, std::size_t e) {
        core::SerialRunner serial;
        for (std::size_t i = b; i < e; ++i) fits[i] = rig::FitCorrectives(rig, poses[i], targets[i], options, serial);
      });
    });
    double before = 0.0, after = 0.0, ceres = 0.0;
    for (const rig::FitResult& r : fits) {
      ceres += r.summary.seconds;
      before += r.before.rms * r.before.rms / kExamples;
      after += r.after.rms * r.after.rms / kExamples;
    }

    // The fitted rig: one corrective set per lattice over its joint, parent and child (what exo fit
    // makes by default), the rest pose added as an example with zero offsets.
    rig::RigDefinition fitted = def;
    for (std::size_t l = 0; l < rig.layers.size(); ++l) {
      const rig::RigLayer& layer = rig.layers[l];
      const std::int32_t j = f.index.at(kJoints[l][0]);
      std::vector<std::int32_t> joints{scene.skeleton.parents[static_cast<std::size_t>(j)], j};
      for (std::size_t k = 0; k < scene.skeleton.parents.size(); ++k)
        if (scene.skeleton.parents[k] == j) joints.push_back(static_cast<std::int32_t>(k));
      rig::CorrectiveDef c;
      c.layer = layer.name;
      for (std::int32_t k : joints) c.joints.push_back(scene.skeleton.names[static_cast<std::size_t>(k)]);
      for (int e = 0; e < kExamples; ++e) {
        c.features.push_back(rig::PoseFeatures(rig.skeleton, poses[static_cast<std::size_t>(e)], joints));
        c.offsets.emplace_back(fits[static_cast<std::size_t>(e)].offsets.begin() + layer.point_begin,
                               fits[static_cast<std::size_t>(e)].offsets.begin() + layer.point_end);
      }
      c.features.emplace_back(3 * joints.size(), 0.0);
      c.offsets.emplace_back(layer.point_end - layer.point_begin, Eigen::Vector3d::Zero());
      fitted.correctives.push_back(std::move(c));
    }
    const rig::Rig corrected = rig::BuildRig(scene, fitted, {}, bind_pool);
    double plain = 0.0, fixed = 0.0;
    for (int e = 0; e + 1 < kExamples; ++e) {
      const std::vector<rig::Transform> locals = Pose(scene, f, e + 0.5);
      const std::vector<Eigen::Vector3d> truth = Skin(sculpted, locals, bind_pool);
      const double p = Rms(Skin(rig, locals, bind_pool), truth), c = Rms(Skin(corrected, locals, bind_pool), truth);
      plain += p * p / (kExamples - 1);
      fixed += c * c / (kExamples - 1);
    }
    plain = std::sqrt(plain);
    fixed = std::sqrt(fixed);
    const nlohmann::json r = {{"kernel", "fit"},
                              {"examples", kExamples},
                              {"vertices", rig.vertex_count},
                              {"control_points", rig.point_count()},
                              {"threads", threads},
                              {"seconds", seconds},
                              {"ceres_seconds", ceres},
                              {"rms_before", std::sqrt(before)},
                              {"rms_after", std::sqrt(after)},
                              {"held_out_poses", kExamples - 1},
                              {"held_out_rms_uncorrected", plain},
                              {"held_out_rms_corrected", fixed},
                              {"held_out_removed", plain > 0.0 ? 1.0 - fixed / plain : 0.0},
                              {"corrective_floats", 3 * rig.point_count() * kExamples},
                              {"blend_shape_floats", 3 * rig.vertex_count * kExamples}};
    if (o.verbose)
      std::fprintf(stderr, "%-40s %8.3f s  (Ceres %.3f s; rms %.2e -> %.2e; held out %.2e -> %.2e, %.0f%% removed)\n",
                   ("fit examples=10 threads=" + std::to_string(threads)).c_str(), seconds, ceres, std::sqrt(before), std::sqrt(after), plain,
                   fixed, 100.0 * (plain > 0.0 ? 1.0 - fixed / plain : 0.0));
    results.push_back(r);
  }
}

}  // namespace exo::cli
