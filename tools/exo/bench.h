// tools/exo/bench.h — the kernel benchmark suites behind `exo bench`.
//
// Each suite measures its kernels and appends one JSON record per configuration to `results`,
// e.g. {"kernel": "ffd", "basis": "bezier", "control_points": [4, 4, 4], "normals": false,
// "threads": 1, "vertices": 1000000, "mverts_per_s": 153.2}, mverts_per_s being the median of
// `repeats` timed runs after a warm-up. Suites live in bench_*.cpp and are listed in cmd_bench.cpp.
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <functional>
#include <string>
#include <vector>

namespace exo::core {
class TaskRunner;
}  // namespace exo::core

namespace exo::cli {

struct BenchOptions {
  std::size_t vertices = 1000000;  ///< vertices per kernel run
  int repeats = 7;                 ///< timed runs per configuration (the median is reported)
  std::vector<int> threads;        ///< thread counts to measure (default: 1 and all cores)
  std::string filter;              ///< only kernels whose name contains this (empty: all)
  bool verbose = true;             ///< print a human-readable line per record on stderr
  std::string character;           ///< rig-load: the glTF whose rig is loaded (empty: the suite is skipped)
};

using BenchSuite = void (*)(const BenchOptions& options, std::vector<nlohmann::json>& results);

// Suites (bench_*.cpp).
void RunTaperBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);
void RunTwistBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);     // bench_barr.cpp
void RunBendBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);      // bench_barr.cpp
void RunWarpBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);      // bench_bound.cpp
void RunGrid2dBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);    // bench_bound.cpp
void RunPolylineBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);  // bench_bound.cpp
void RunCageBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);
void RunSkinningBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);
void RunFfdBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);
void RunRigBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);  // rig and crowd
void RunRigLoadBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);  // bench_load.cpp
void RunFitBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);      // bench_fit.cpp
void RunBindBenchmarks(const BenchOptions& options, std::vector<nlohmann::json>& results);     // bench_bind.cpp

/// A run of the skinning suite's LBS-4 job, positions only, over `vertices` vertices on the runner
/// it is given (its data, built once, is held by the function): the yardstick another suite times
/// its kernel against in turns (InterleavedSeconds, PairRatios), as the skinning suite times DQS.
std::function<void(core::TaskRunner&)> LbsYardstick(std::size_t vertices);

/// Times `run` (after one warm-up call) `repeats` times and returns the median in seconds (wall
/// clock; the process's CPU time under `exo bench --cpu-time`).
double MedianSeconds(int repeats, const std::function<void()>& run);

/// The A/B protocol: warms every run up once, then times them in turns, `repeats` rounds (round r
/// in the order given when r is even, reversed when odd, so neither always runs first), as
/// MedianSeconds times them. Returns the seconds of each run in each round: t[run][round].
/// Kernels compared this way share the process and the same minutes of the machine's load.
std::vector<std::vector<double>> InterleavedSeconds(int repeats, const std::vector<std::function<void()>>& runs);
double Median(std::vector<double> v);

/// Speed of b over speed of a (t_a / t_b) over rounds timed by InterleavedSeconds: `median`,
/// `min` and `max` of the rounds' ratios (each round's two runs were timed one after the other),
/// and `of_minima`, min(t_a) / min(t_b) (on a loaded machine noise only adds time, so each
/// kernel's fastest round is the nearest to its cost).
struct RatioSpread {
  double median = 0, min = 0, max = 0, of_minima = 0;
};
RatioSpread PairRatios(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace exo::cli
