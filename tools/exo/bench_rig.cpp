// The rig suite of `exo bench`: the exo-muscular rig on the procedural tube figure
// (exo/rig/offline/procedural.h) against linear blend skinning of the same skin in the same run,
// and a crowd of instances sharing one rig.
//
// Records:
//   {"kernel": "rig-lbs4", "normals": ..., "threads", "vertices", "mverts_per_s"}  the baseline:
//       SkinningJob (LBS, 4 influence slots) over the figure's skin;
//   {"kernel": "rig", "normals", "layers", "control_points", "threads", "vertices", "mverts_per_s",
//    "ratio_to_lbs4", "ratio_to_lbs4_positions"}  a whole frame (pose → control points → layers →
//       blend → contact and volume → normals when "normals"), ratio_to_lbs4 against LBS with the
//       same outputs (positions, or positions and normals), ratio_to_lbs4_positions against LBS
//       positions only;
//   {"kernel": "crowd", "instances": 100, "vertices_per_instance": 10000, "threads",
//    "ms_per_frame"}  one frame of every instance (with secondary motion), instances spread over
//       the threads.
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>

#include "bench.h"
#include "exo/core/cpu.h"
#include "exo/core/job.h"
#include "exo/rig/offline/procedural.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/rig.h"
#include "exo/rig/skinning.h"

namespace exo::cli {
namespace {

struct FigureJoints {
  std::map<std::string, std::int32_t> index;
  std::vector<Eigen::Vector3d> world;
};

FigureJoints Joints(const rig::Scene& scene) {
  FigureJoints f;
  const rig::Skeleton& s = scene.skeleton;
  for (std::size_t j = 0; j < s.names.size(); ++j) {
    f.index[s.names[j]] = static_cast<std::int32_t>(j);
    const Eigen::Vector3d t = s.rest[j].translation.cast<double>();  // rest rotations are identity
    f.world.push_back(s.parents[j] < 0 ? t : Eigen::Vector3d(f.world[static_cast<std::size_t>(s.parents[j])] + t));
  }
  return f;
}

// A lattice box along the bone direction u from `from` to `to`, half-width w; S ⟂ u, T = U × S.
rig::LatticeBox Box(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double w, std::array<int, 3> divisions) {
  const Eigen::Vector3d u = (to - from).normalized();
  const Eigen::Vector3d helper = std::abs(u.y()) < 0.9 ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d s = helper.cross(u).normalized(), t = u.cross(s);
  rig::LatticeBox b;
  b.origin = from - w * s - w * t;
  b.axes.col(0) = 2 * w * s;
  b.axes.col(1) = 2 * w * t;
  b.axes.col(2) = to - from;
  b.divisions = divisions;
  b.degree = {2, 2, 3};
  return b;
}

// The figure's rig: joint lattices at the elbows, knees and neck, bone lattices (with a bicep
// driven by the elbow or knee bend) on the upper arms and thighs, a polyline along the tail.
rig::RigDefinition FigureRig(const rig::Scene& scene) {
  const FigureJoints f = Joints(scene);
  std::map<std::string, double> radius;
  for (const rig::TubeFigureLimb& limb : rig::TubeFigureLimbs()) {
    const Eigen::Vector3d a = f.world[static_cast<std::size_t>(f.index.at(limb.chain.front()))];
    const double length = (f.world[static_cast<std::size_t>(f.index.at(limb.chain.back()))] - a).norm();
    for (const std::string& j : limb.chain) {
      const double x = (f.world[static_cast<std::size_t>(f.index.at(j))] - a).norm() / length;
      radius[j] = limb.radius_root + (limb.radius_end - limb.radius_root) * x;
    }
  }
  auto at = [&](const std::string& j) { return f.world[static_cast<std::size_t>(f.index.at(j))]; };
  rig::RigDefinition def;
  def.source = "figure.rig.json";
  for (const auto& [joint, parent, child] : std::vector<std::array<std::string, 3>>{
           {"elbow_L", "shoulder_L", "wrist_L"}, {"elbow_R", "shoulder_R", "wrist_R"}, {"knee_L", "hip_L", "ankle_L"},
           {"knee_R", "hip_R", "ankle_R"}, {"neck", "chest", "head"}}) {
    const double r = radius.at(joint);
    const Eigen::Vector3d j = at(joint), u = (at(child) - j).normalized(), up = (j - at(parent)).normalized();
    rig::LayerDef l;
    l.name = joint + "_lattice";
    l.kind = rig::LayerDefKind::kJointLattice;
    l.joint = joint;
    l.lattice = Box(j - 1.5 * r * up, j + 1.5 * r * u, 1.1 * r, {2, 2, 12});
    rig::MuscleDef crease;
    crease.name = "creasing";
    crease.value = 0.1;
    crease.driver.joint = joint;
    l.muscles.push_back(crease);
    def.layers.push_back(l);
  }
  for (const auto& [joint, end, driver] : std::vector<std::array<std::string, 3>>{
           {"shoulder_L", "elbow_L", "elbow_L"}, {"shoulder_R", "elbow_R", "elbow_R"}, {"hip_L", "knee_L", "knee_L"},
           {"hip_R", "knee_R", "knee_R"}}) {
    const double r = std::max(radius.at(joint), radius.at(end));
    const Eigen::Vector3d a = at(joint), b = at(end), u = (b - a).normalized();
    rig::LayerDef l;
    l.name = joint + "_bone";
    l.kind = rig::LayerDefKind::kBoneLattice;
    l.joint = joint;
    l.end_joint = end;
    l.lattice = Box(a + 0.5 * r * u, b - 0.5 * r * u, 1.2 * r, {2, 2, 6});
    rig::MuscleDef bicep;
    bicep.name = "bicep";
    bicep.value = 0.2;
    bicep.driver.joint = driver;
    l.muscles.push_back(bicep);
    def.layers.push_back(l);
  }
  rig::LayerDef tail;
  tail.name = "tail";
  tail.kind = rig::LayerDefKind::kPolyline;
  tail.chain = {"tail_0", "tail_1", "tail_2", "tail_3", "tail_4", "tail_end"};
  tail.secondary.frequency = 3.0;
  tail.secondary.damping_ratio = 0.3;
  def.layers.push_back(tail);
  return def;
}

Eigen::Quaternionf About(const Eigen::Vector3f& axis, float degrees) {
  return Eigen::Quaternionf(Eigen::AngleAxisf(degrees * std::numbers::pi_v<float> / 180.0f, axis.normalized()));
}

// A walk-like pose at phase `t` (seconds): elbows, knees, neck, hips and the tail bent.
void Pose(const rig::Scene& scene, const FigureJoints& f, float t, std::vector<rig::Transform>& locals) {
  locals = scene.skeleton.rest;
  const float s = std::sin(2.0f * std::numbers::pi_v<float> * t);
  auto set = [&](const char* name, const Eigen::Quaternionf& q) { locals[static_cast<std::size_t>(f.index.at(name))].rotation = q; };
  set("elbow_L", About({0, 0, 1}, 60 + 20 * s));
  set("elbow_R", About({0, 0, 1}, -60 + 20 * s));
  set("knee_L", About({1, 0, 0}, 40 + 30 * s));
  set("knee_R", About({1, 0, 0}, 40 - 30 * s));
  set("hip_L", About({1, 0, 0}, -25 * s));
  set("hip_R", About({1, 0, 0}, 25 * s));
  set("neck", About({1, 0, 0}, 15 * s));
  for (const char* name : {"tail_0", "tail_1", "tail_2", "tail_3", "tail_4"}) set(name, About({0, 1, 0}, 12 * s));
}

}  // namespace

void RunRigBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  core::ThreadPool bind_pool(0);
  // --- The figure at o.vertices: the rig against LBS-4 of its own skin.
  if (o.filter.find("crowd") == std::string::npos) {
    rig::TubeFigureOptions fo;
    fo.vertices = o.vertices;
    const rig::Scene scene = rig::MakeTubeFigure(fo);
    const FigureJoints f = Joints(scene);
    const rig::RigDefinition def = FigureRig(scene);
    rig::RigBuildSummary summary;
    const rig::Rig rig = rig::BuildRig(scene, def, {}, bind_pool, &summary);
    const rig::Primitive& prim = scene.meshes[0].primitives[0];
    const std::size_t n = static_cast<std::size_t>(prim.vertex_count());
    if (o.verbose)
      std::fprintf(stderr, "rig: tube figure, %zu vertices, %zu layers, %zu control points, bound in %.2f s\n", n,
                   rig.layers.size(), rig.point_count(), summary.seconds);

    rig::RigInstance instance, positions_only;  // the same frame with normals and without
    instance.Resize(rig);
    positions_only.Resize(rig, /*with_normals=*/false);
    Pose(scene, f, 0.1f, instance.locals);
    positions_only.locals = instance.locals;
    // The LBS baseline's matrices: the same pose, through the scene.
    rig::ScenePose pose;
    pose.Resize(scene);
    pose.locals = instance.locals;
    rig::UpdatePose(scene, pose);
    std::vector<core::Vec3f> out_p(n), out_n(n);
    double lbs[2] = {0, 0};
    for (int threads : o.threads) {
      core::ThreadPool pool(threads);
      for (bool normals : {false, true}) {
        rig::SkinningJob job;
        job.method = rig::SkinningMethod::kLinear;
        job.world_from_bind = pose.skin_matrices;
        job.influences = 4;
        job.joints = prim.joints;
        job.weights = prim.weights;
        job.in_positions = core::AsSpan(prim.positions);
        job.out_positions = out_p;
        if (normals) {
          job.in_normals = core::AsSpan(prim.normals);
          job.out_normals = out_n;
        }
        const double s = MedianSeconds(o.repeats, [&] { core::RunParallel(job, pool); });
        lbs[normals] = static_cast<double>(n) / s / 1e6;
        nlohmann::json r = {{"kernel", "rig-lbs4"}, {"normals", normals}, {"threads", threads},
                            {"vertices", n}, {"mverts_per_s", lbs[normals]}, {"simd", core::CpuKernelName()}};
        if (o.verbose)
          std::fprintf(stderr, "%-40s %8.1f M vertices/s\n",
                       ("rig-lbs4 normals=" + std::string(normals ? "yes" : "no") + " threads=" + std::to_string(threads)).c_str(),
                       lbs[normals]);
        results.push_back(r);
      }
      for (bool normals : {false, true}) {
        rig::RigInstance& in = normals ? instance : positions_only;
        const double s = MedianSeconds(o.repeats, [&] { rig::EvaluateRig(rig, in, 0.0, pool); });
        const double rate = static_cast<double>(n) / s / 1e6;
        nlohmann::json r = {{"kernel", "rig"}, {"normals", normals}, {"layers", rig.layers.size()},
                            {"control_points", rig.point_count()}, {"threads", threads}, {"vertices", n},
                            {"mverts_per_s", rate}, {"ratio_to_lbs4", rate / lbs[normals]},
                            {"ratio_to_lbs4_positions", rate / lbs[0]}, {"simd", core::CpuKernelName()}};
        if (o.verbose)
          std::fprintf(stderr, "%-40s %8.1f M vertices/s  (%.2f x LBS-4 %s)\n",
                       ("rig normals=" + std::string(normals ? "yes" : "no") + " threads=" + std::to_string(threads)).c_str(),
                       rate, rate / lbs[normals], normals ? "with normals" : "positions only");
        results.push_back(r);
      }
    }
  }
  // --- A crowd: 100 instances of a 10,000-vertex figure sharing one rig, 60 frames per second.
  {
    constexpr int kInstances = 100;
    rig::TubeFigureOptions fo;
    fo.vertices = 10000;
    const rig::Scene scene = rig::MakeTubeFigure(fo);
    const FigureJoints f = Joints(scene);
    const rig::Rig rig = rig::BuildRig(scene, FigureRig(scene), {}, bind_pool);
    std::vector<rig::RigInstance> crowd(kInstances);
    for (rig::RigInstance& in : crowd) in.Resize(rig);
    const std::size_t per_instance = crowd[0].positions().size();
    for (int threads : o.threads) {
      core::ThreadPool pool(threads);
      for (rig::RigInstance& in : crowd) in.ResetSimulation();
      int frame = 0;
      const double s = MedianSeconds(o.repeats, [&] {
        const float t = static_cast<float>(frame++) / 60.0f;
        // Instances over the threads; each instance's own jobs then run inline on its thread.
        pool.ParallelFor(kInstances, 1, [&](std::size_t b, std::size_t e) {
          for (std::size_t i = b; i < e; ++i) {
            Pose(scene, f, t + 0.37f * static_cast<float>(i), crowd[i].locals);
            rig::EvaluateRig(rig, crowd[i], 1.0 / 60.0, pool);
          }
        });
      });
      nlohmann::json r = {{"kernel", "crowd"}, {"instances", kInstances}, {"vertices_per_instance", per_instance},
                          {"threads", threads}, {"ms_per_frame", 1e3 * s}, {"simd", core::CpuKernelName()}};
      if (o.verbose)
        std::fprintf(stderr, "%-40s %8.2f ms per frame\n",
                     ("crowd instances=100 threads=" + std::to_string(threads)).c_str(), 1e3 * s);
      results.push_back(r);
    }
  }
}

}  // namespace exo::cli
