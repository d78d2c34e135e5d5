// The taper suite of `exo bench`: the simplest per-vertex kernel, a floor for the others.
#include <cstdio>
#include <random>

#include "bench.h"
#include "exo/core/job.h"
#include "exo/core/taper.h"

namespace exo::cli {

void RunTaperBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  std::vector<core::Vec3f> in(o.vertices), out(o.vertices);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 1);
  for (auto& p : in) p = {u(rng), u(rng), u(rng)};
  core::TaperParams params;
  for (int threads : o.threads) {
    core::ThreadPool pool(threads);
    const double s = MedianSeconds(o.repeats, [&] { core::RunParallel(core::TaperJob{&params, in, out, {}, {}}, pool); });
    nlohmann::json r = {{"kernel", "taper"}, {"normals", false}, {"threads", threads},
                        {"vertices", o.vertices}, {"mverts_per_s", static_cast<double>(o.vertices) / s / 1e6}};
    if (o.verbose) std::fprintf(stderr, "%-40s %8.1f M vertices/s\n", ("taper threads=" + std::to_string(threads)).c_str(), r["mverts_per_s"].get<double>());
    results.push_back(r);
  }
}

}  // namespace exo::cli
