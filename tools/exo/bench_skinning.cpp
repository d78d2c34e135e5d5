// The skinning suite of `exo bench`: LBS and DQS, the baselines of every deformer's speed.
// 4 influences per vertex with random weights over 64 joints (random rigid transforms), positions
// only and with normals. Records {"kernel": "lbs" | "dqs", "influences": 4, "normals": ...,
// "threads": ..., "vertices": ..., "mverts_per_s": ...}, and {"kernel": "lbs-loop", ...}: a plain
// Eigen loop over the same data (positions only, one thread; the blended Matrix4f, then the
// transform), compiled here with the project's flags, the yardstick of the LBS kernel.
#include <cstdio>
#include <random>

#include "bench.h"
#include "exo/core/cpu.h"
#include "exo/core/job.h"
#include "exo/rig/skinning.h"

namespace exo::cli {

void RunSkinningBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  constexpr int kInfluences = 4, kJoints = 64;
  const std::size_t n = o.vertices;
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1, 1), w01(0.01f, 1);
  std::vector<Eigen::Matrix4f> mats(kJoints);
  for (auto& m : mats) {
    rig::Transform t;
    t.rotation = Eigen::Quaternionf(Eigen::Vector4f(u(rng), u(rng), u(rng), u(rng)).normalized());
    t.translation = {u(rng), u(rng), u(rng)};
    m = t.Matrix();
  }
  std::vector<rig::DualQuatJoint> dqs(kJoints);
  rig::ToDualQuatJoints(mats, dqs);
  std::vector<std::uint16_t> joints(n * kInfluences);
  std::vector<float> weights(n * kInfluences);
  std::vector<core::Vec3f> pos(n), nrm(n), out_p(n), out_n(n);
  for (std::size_t v = 0; v < n; ++v) {
    float sum = 0;
    for (int i = 0; i < kInfluences; ++i) {
      joints[v * kInfluences + static_cast<std::size_t>(i)] = static_cast<std::uint16_t>(rng() % kJoints);
      sum += weights[v * kInfluences + static_cast<std::size_t>(i)] = w01(rng);
    }
    for (int i = 0; i < kInfluences; ++i) weights[v * kInfluences + static_cast<std::size_t>(i)] /= sum;
    pos[v] = {u(rng), u(rng), u(rng)};
    nrm[v] = core::Vec3f(u(rng), u(rng), u(rng)).normalized();
  }
  // With LBS: --filter skinning (or a part of it), skinning-lbs, lbs-loop.
  if (o.filter.empty() || std::string("skinning").find(o.filter) != std::string::npos ||
      o.filter.find("lbs") != std::string::npos) {
    const double s = MedianSeconds(o.repeats, [&] {
      for (std::size_t v = 0; v < n; ++v) {
        const std::size_t b = v * kInfluences;
        Eigen::Matrix4f m = weights[b] * mats[joints[b]];
        for (std::size_t i = 1; i < kInfluences; ++i) m += weights[b + i] * mats[joints[b + i]];
        out_p[v] = (m * pos[v].homogeneous()).head<3>();
      }
    });
    nlohmann::json r = {{"kernel", "lbs-loop"}, {"influences", kInfluences}, {"normals", false}, {"threads", 1},
                        {"vertices", n}, {"mverts_per_s", static_cast<double>(n) / s / 1e6}};
    if (o.verbose) std::fprintf(stderr, "%-40s %8.1f M vertices/s\n", "lbs-loop influences=4 normals=no threads=1", r["mverts_per_s"].get<double>());
    results.push_back(r);
  }
  for (rig::SkinningMethod method : {rig::SkinningMethod::kLinear, rig::SkinningMethod::kDualQuaternion}) {
    const std::string kernel = rig::ToString(method);
    // --filter skinning (or a part of it) runs both; "skinning-lbs" / "skinning-dqs" one of them.
    if (!o.filter.empty() && std::string("skinning").find(o.filter) == std::string::npos &&
        o.filter.find(kernel) == std::string::npos)
      continue;
    for (bool normals : {false, true})
      for (int threads : o.threads) {
        rig::SkinningJob job;
        job.method = method;
        job.world_from_bind = mats;
        job.dual_quats = dqs;
        job.influences = kInfluences;
        job.joints = joints;
        job.weights = weights;
        job.in_positions = pos;
        job.out_positions = out_p;
        if (normals) {
          job.in_normals = nrm;
          job.out_normals = out_n;
        }
        core::ThreadPool pool(threads);
        const double s = MedianSeconds(o.repeats, [&] { core::RunParallel(job, pool); });
        nlohmann::json r = {{"kernel", kernel}, {"influences", kInfluences}, {"normals", normals},
                            {"threads", threads}, {"vertices", n},
                            {"mverts_per_s", static_cast<double>(n) / s / 1e6}};
        r["simd"] = core::CpuKernelName();
        if (o.verbose)
          std::fprintf(stderr, "%-40s %8.1f M vertices/s\n",
                       (kernel + " influences=4 normals=" + (normals ? "yes" : "no") + " threads=" + std::to_string(threads)).c_str(),
                       r["mverts_per_s"].get<double>());
        results.push_back(r);
      }
  }
}

}  // namespace exo::cli
