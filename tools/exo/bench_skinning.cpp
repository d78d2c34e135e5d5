// The skinning suite of `exo bench`: LBS and DQS, the baselines of every deformer's speed.
// 4 influences per vertex with random weights over 64 joints (random rigid transforms), positions
// only and with normals. Records {"kernel": "lbs" | "dqs", "influences": 4, "normals": ...,
// "threads": ..., "vertices": ..., "mverts_per_s": ...} (the median run); LBS and DQS are timed in
// turns (InterleavedSeconds), and DQS's record adds its speed over LBS's of the same rounds:
// "ratio_to_lbs" (median over rounds), "ratio_to_lbs_min", "ratio_to_lbs_max" (the spread) and
// "ratio_to_lbs_best" (fastest run over fastest run). And {"kernel": "lbs-loop", ...}: a plain
// Eigen loop over the same data (positions only, one thread; the blended Matrix4f, then the
// transform), compiled here with the project's flags, the yardstick of the LBS kernel.
#include <cstdio>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "bench.h"
#include "exo/core/cpu.h"
#include "exo/core/job.h"
#include "exo/rig/skinning.h"

namespace exo::cli {
namespace {

constexpr int kInfluences = 4, kJoints = 64;

// The suite's data: kJoints random rigid transforms, kInfluences random weights a vertex over
// random joints, random positions and unit normals, and the outputs.
struct SkinningData {
  std::vector<Eigen::Matrix4f> mats;
  std::vector<rig::DualQuatJoint> dqs;
  std::vector<std::uint16_t> joints;
  std::vector<float> weights;
  std::vector<core::Vec3f> pos, nrm, out_p, out_n;
  explicit SkinningData(std::size_t n) : mats(kJoints), dqs(kJoints), joints(n * kInfluences), weights(n * kInfluences),
                                         pos(n), nrm(n), out_p(n), out_n(n) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(-1, 1), w01(0.01f, 1);
    for (auto& m : mats) {
      rig::Transform t;
      t.rotation = Eigen::Quaternionf(Eigen::Vector4f(u(rng), u(rng), u(rng), u(rng)).normalized());
      t.translation = {u(rng), u(rng), u(rng)};
      m = t.Matrix();
    }
    rig::ToDualQuatJoints(mats, dqs);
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
  }
  rig::SkinningJob Job(rig::SkinningMethod method, bool normals) {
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
    return job;
  }
};

}  // namespace

std::function<void(core::TaskRunner&)> LbsYardstick(std::size_t vertices) {
  auto data = std::make_shared<SkinningData>(vertices);
  const rig::SkinningJob job = data->Job(rig::SkinningMethod::kLinear, false);
  return [data, job](core::TaskRunner& runner) { core::RunParallel(job, runner); };
}

void RunSkinningBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  const std::size_t n = o.vertices;
  SkinningData data(n);
  const std::vector<Eigen::Matrix4f>& mats = data.mats;
  const std::vector<std::uint16_t>& joints = data.joints;
  const std::vector<float>& weights = data.weights;
  const std::vector<core::Vec3f>& pos = data.pos;
  std::vector<core::Vec3f>& out_p = data.out_p;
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
  // The methods asked for: --filter skinning (or a part of it) runs both; "skinning-lbs" /
  // "skinning-dqs" one of them.
  std::vector<rig::SkinningMethod> methods;
  for (rig::SkinningMethod method : {rig::SkinningMethod::kLinear, rig::SkinningMethod::kDualQuaternion})
    if (o.filter.empty() || std::string("skinning").find(o.filter) != std::string::npos ||
        o.filter.find(rig::ToString(method)) != std::string::npos)
      methods.push_back(method);
  if (methods.empty()) return;
  for (bool normals : {false, true})
    for (int threads : o.threads) {
      core::ThreadPool pool(threads);
      std::vector<rig::SkinningJob> jobs;
      std::vector<std::function<void()>> runs;
      for (rig::SkinningMethod method : methods) jobs.push_back(data.Job(method, normals));
      for (const rig::SkinningJob& job : jobs) runs.push_back([&job, &pool] { core::RunParallel(job, pool); });
      // LBS and DQS timed in turns in this process (InterleavedSeconds), so a change of load
      // weighs on both: DQS's record carries its ratio to LBS per pair of runs.
      const std::vector<std::vector<double>> t = InterleavedSeconds(o.repeats, runs);
      for (std::size_t m = 0; m < methods.size(); ++m) {
        const std::string kernel = rig::ToString(methods[m]);
        const double s = Median(t[m]);
        nlohmann::json r = {{"kernel", kernel}, {"influences", kInfluences}, {"normals", normals},
                            {"threads", threads}, {"vertices", n},
                            {"mverts_per_s", static_cast<double>(n) / s / 1e6}};
        r["simd"] = core::CpuKernelName();
        std::string ratio_text;
        if (methods[m] == rig::SkinningMethod::kDualQuaternion && methods.size() == 2) {
          const RatioSpread q = PairRatios(t[0], t[1]);
          r["ratio_to_lbs"] = q.median;
          r["ratio_to_lbs_min"] = q.min;
          r["ratio_to_lbs_max"] = q.max;
          r["ratio_to_lbs_best"] = q.of_minima;
          char buf[160];
          std::snprintf(buf, sizeof buf, "  %.3f x LBS (pairs %.3f-%.3f, best runs %.3f)", q.median, q.min, q.max,
                        q.of_minima);
          ratio_text = buf;
        }
        if (o.verbose)
          std::fprintf(stderr, "%-40s %8.1f M vertices/s%s\n",
                       (kernel + " influences=4 normals=" + (normals ? "yes" : "no") + " threads=" + std::to_string(threads)).c_str(),
                       r["mverts_per_s"].get<double>(), ratio_text.c_str());
        results.push_back(r);
      }
    }
}

}  // namespace exo::cli
