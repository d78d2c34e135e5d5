// tests/core/job_checks.h — checks of exo/core/job.h's contract shared by the tests of the core
// jobs: Validate's reasons, splits that give the same bits (outputs reset between the runs),
// interleaved attributes against packed ones, and no allocation.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <functional>
#include <limits>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "alloc_counter.h"
#include "exo/core/job.h"
#include "exo/core/mesh.h"
#include "exo/core/parallel.h"

namespace exo::core::test {

/// A bad variant of a job and the field its reason must start with.
template <class Job>
struct BadJob {
  const char* field;
  std::function<void(Job&)> spoil;
};

/// `good` validates without touching the reason; each spoiled copy fails, with a reason that starts
/// with its field, without a reason pointer too, and RunParallel refuses it with the same reason.
template <class Job>
void ExpectReasons(const Job& good, const std::vector<BadJob<Job>>& bad) {
  const char* reason = "untouched";
  ASSERT_TRUE(good.Validate(&reason));
  EXPECT_STREQ(reason, "untouched");
  SerialRunner serial;
  for (const BadJob<Job>& c : bad) {
    Job j = good;
    c.spoil(j);
    reason = nullptr;
    EXPECT_FALSE(j.Validate(&reason)) << c.field;
    ASSERT_NE(reason, nullptr) << c.field;
    EXPECT_EQ(std::string(reason).rfind(c.field, 0), 0u) << "reason \"" << reason << "\" for " << c.field;
    EXPECT_FALSE(j.Validate()) << c.field;
    EXPECT_FALSE(j.Run()) << c.field;
    const char* parallel_reason = nullptr;
    EXPECT_FALSE(RunParallel(j, serial, &parallel_reason)) << c.field;
    EXPECT_STREQ(parallel_reason, reason) << c.field;
  }
}

/// Fills every output byte with a pattern no job writes (a NaN), so a value a run did not write
/// cannot pass for one it wrote.
inline void Poison(std::span<float> out) { std::fill(out.begin(), out.end(), std::numeric_limits<float>::quiet_NaN()); }

/// The job whole, then over random partitions into slices (serially) and on a 4-thread pool with
/// grains 1, 7 and 333: `reset` poisons the outputs before each run and `outputs` returns the bytes
/// they hold; every run gives the bytes of the whole run.
template <class Job>
void ExpectAnySplitGivesTheSameBits(const Job& job, const std::function<void()>& reset,
                                    const std::function<std::vector<unsigned char>()>& outputs) {
  reset();
  ASSERT_TRUE(job.Run());
  const std::vector<unsigned char> whole = outputs();
  const std::size_t n = job.size();
  std::mt19937 rng(7);
  for (int round = 0; round < 4; ++round) {
    std::vector<std::size_t> cuts = {0, n};
    std::uniform_int_distribution<std::size_t> at(0, n);
    for (int c = 0; c < 5; ++c) cuts.push_back(at(rng));
    std::sort(cuts.begin(), cuts.end());
    reset();
    // Backwards, so a slice that wrote outside its range would be caught by a later one's absence.
    for (std::size_t k = cuts.size() - 1; k > 0; --k) ASSERT_TRUE(job.Slice(cuts[k - 1], cuts[k]).Run());
    EXPECT_TRUE(outputs() == whole) << "serial slices, round " << round;
  }
  ThreadPool pool(4);
  for (std::size_t grain : {std::size_t{1}, std::size_t{7}, std::size_t{333}}) {
    reset();
    ASSERT_TRUE(RunParallel(job, pool, grain));
    EXPECT_TRUE(outputs() == whole) << "grain " << grain;
  }
}

/// The bytes of spans of floats (Vec3f, Vec4f, ...), concatenated.
template <class... Spans>
std::vector<unsigned char> Bytes(const Spans&... spans) {
  std::vector<unsigned char> r;
  auto add = [&](const auto& s) {
    const auto* p = reinterpret_cast<const unsigned char*>(s.data());
    r.insert(r.end(), p, p + s.size() * sizeof(s[0]));
  };
  (add(spans), ...);
  return r;
}

/// An attribute of an engine's interleaved vertex: `count` Vec3f `stride_floats` floats apart, at
/// `offset` floats into the vertex, the other floats of the vertex left alone (checked unchanged).
struct Interleaved {
  std::vector<float> storage;
  std::size_t count = 0, stride = 0, offset = 0;
  static constexpr float kFill = 1234.5f;

  Interleaved(std::size_t n, std::size_t stride_floats = 7, std::size_t offset_floats = 2)
      : storage(n * stride_floats + 3, kFill), count(n), stride(stride_floats), offset(offset_floats) {}
  Interleaved(std::span<const Vec3f> values, std::size_t stride_floats = 7, std::size_t offset_floats = 2)
      : Interleaved(values.size(), stride_floats, offset_floats) {
    for (std::size_t i = 0; i < count; ++i) span()[i] = values[i];
  }
  StridedSpan<Vec3f> span() {
    return StridedSpan<Vec3f>(reinterpret_cast<Vec3f*>(storage.data() + offset), count, stride * sizeof(float));
  }
  StridedSpan<const Vec3f> cspan() { return span(); }
  std::vector<Vec3f> Packed() {
    std::vector<Vec3f> r(count);
    for (std::size_t i = 0; i < count; ++i) r[i] = span()[i];
    return r;
  }
  void Poison() {
    for (std::size_t i = 0; i < count; ++i) span()[i].setConstant(std::numeric_limits<float>::quiet_NaN());
  }
  /// True when no float outside the attribute changed.
  bool GapsUntouched() const {
    for (std::size_t f = 0; f < storage.size(); ++f) {
      const bool inside = f >= offset && (f - offset) / stride < count && (f - offset) % stride < 3;
      if (!inside && storage[f] != kFill) return false;
    }
    return true;
  }
};

/// No operator new while `run` runs (a pool's workers counted too).
inline void ExpectNoAllocation(const std::function<void()>& run) {
  const exo::test::AllocationCounter count;
  run();
  EXPECT_EQ(count.allocations(), 0u);
}

}  // namespace exo::core::test
