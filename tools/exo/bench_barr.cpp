// The twist and bend suites of `exo bench`: per-vertex closed forms like taper, with and without
// normals (the cofactor of the analytic Jacobian).
#include <cstdio>
#include <random>

#include "bench.h"
#include "exo/core/bend.h"
#include "exo/core/job.h"
#include "exo/core/twist.h"

namespace exo::cli {
namespace {

template <class Params, class Job>
void RunClosedForm(const char* kernel, const Params& params, const BenchOptions& o, std::vector<nlohmann::json>& results) {
  std::vector<core::Vec3f> in(o.vertices), out(o.vertices), n(o.vertices), nout(o.vertices);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 1);
  for (auto& p : in) p = {u(rng) - 0.5f, u(rng) - 0.5f, u(rng)};
  for (auto& p : n) p = core::Vec3f(u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f).normalized();
  for (bool normals : {false, true})
    for (int threads : o.threads) {
      core::ThreadPool pool(threads);
      const double s = MedianSeconds(o.repeats, [&] {
        if (normals) core::RunParallel(Job{&params, in, out, n, nout}, pool);
        else core::RunParallel(Job{&params, in, out, {}, {}}, pool);
      });
      nlohmann::json r = {{"kernel", kernel}, {"normals", normals}, {"threads", threads},
                          {"vertices", o.vertices}, {"mverts_per_s", static_cast<double>(o.vertices) / s / 1e6}};
      if (o.verbose)
        std::fprintf(stderr, "%-40s %8.1f M vertices/s\n",
                     (std::string(kernel) + (normals ? " +normals" : "") + " threads=" + std::to_string(threads)).c_str(),
                     r["mverts_per_s"].get<double>());
      results.push_back(r);
    }
}

}  // namespace

void RunTwistBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  core::TwistParams p;
  p.rate = 3.0f;
  RunClosedForm<core::TwistParams, core::TwistJob>("twist", p, o, results);
}

void RunBendBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  core::BendParams p;
  p.zmin = 0.3f;
  p.zmax = 0.8f;
  p.rate = 3.0f;
  p.y0 = 1.0f / 3.0f;
  RunClosedForm<core::BendParams, core::BendJob>("bend", p, o, results);
}

}  // namespace exo::cli
