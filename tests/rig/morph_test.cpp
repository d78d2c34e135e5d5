// The morph job: the glTF formula, validity with reasons, any split and any stride giving the same
// bits, morphing in place, and no allocation.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "alloc_counter.h"
#include "exo/core/job.h"
#include "exo/rig/morph.h"
#include "test_util.h"

namespace exo::rig {
namespace {

TEST(Morph, JobMatchesTheFormula) {
  const std::size_t n = 5;
  std::vector<Vec3f> pos(n), out(n), dp(2 * n), nrm(n, Vec3f::UnitZ()), nout(n), dn(2 * n, Vec3f(1, 0, 0));
  for (std::size_t v = 0; v < n; ++v) {
    pos[v] = Vec3f(float(v), 0, 0);
    dp[v] = Vec3f(0, 1, 0);
    dp[n + v] = Vec3f(0, 0, float(v));
  }
  const float w[2] = {0.5f, 2.0f};
  MorphJob j;
  j.weights = w;
  j.position_deltas = dp;
  j.normal_deltas = dn;
  j.in_positions = pos;
  j.out_positions = out;
  j.in_normals = nrm;
  j.out_normals = nout;
  ASSERT_TRUE(j.Run());
  for (std::size_t v = 0; v < n; ++v) {
    EXPECT_EQ(out[v], Vec3f(float(v), 0.5f, 2.0f * float(v)));
    EXPECT_LT((nout[v] - Vec3f(2.5f, 0, 1).normalized()).norm(), 1e-6);
  }
  // A slice writes its own vertices only, from their own deltas.
  std::vector<Vec3f> out2(n, Vec3f::Zero()), nout2(n, Vec3f::Zero());
  j.out_positions = out2;
  j.out_normals = nout2;
  ASSERT_TRUE(j.Slice(2, 5).Run());
  EXPECT_EQ(out2[0], Vec3f::Zero());
  EXPECT_EQ(out2[1], Vec3f::Zero());
  EXPECT_EQ(nout2[1], Vec3f::Zero());
  for (std::size_t v = 2; v < n; ++v) {
    EXPECT_EQ(out2[v], out[v]);
    EXPECT_EQ(nout2[v], nout[v]);
  }
}

// A random primitive with #T targets.
struct MorphFixture {
  std::size_t n, t;
  std::vector<float> weights;
  std::vector<Vec3f> pos, nrm, dp, dn, out_p, out_n;
  MorphFixture(std::size_t vertices, std::size_t targets, std::uint32_t seed) : n(vertices), t(targets) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1, 1);
    for (std::size_t k = 0; k < t; ++k) weights.push_back(k % 3 == 1 ? 0.0f : u(rng));  // some unused targets
    for (std::size_t v = 0; v < n; ++v) {
      pos.emplace_back(u(rng), u(rng), u(rng));
      nrm.push_back(Vec3f(u(rng), u(rng), u(rng)).normalized());
    }
    for (std::size_t i = 0; i < n * t; ++i) {
      dp.emplace_back(u(rng), u(rng), u(rng));
      dn.emplace_back(0.1f * u(rng), 0.1f * u(rng), 0.1f * u(rng));
    }
    out_p.resize(n);
    out_n.resize(n);
  }
  MorphJob Job() {
    MorphJob j;
    j.weights = weights;
    j.position_deltas = dp;
    j.normal_deltas = dn;
    j.in_positions = pos;
    j.out_positions = out_p;
    j.in_normals = nrm;
    j.out_normals = out_n;
    return j;
  }
};

void ResetOutputs(const MorphJob& j) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t v = 0; v < j.out_positions.size(); ++v) j.out_positions[v] = Vec3f::Constant(nan);
  for (std::size_t v = 0; v < j.out_normals.size(); ++v) j.out_normals[v] = Vec3f::Constant(nan);
}

TEST(Morph, ValidateRejectsWrongInputsWithAReason) {
  MorphFixture f(10, 3, 1);
  const MorphJob j = f.Job();
  const char* reason = "untouched";
  EXPECT_TRUE(j.Validate(&reason));
  EXPECT_STREQ(reason, "untouched");
  std::vector<Vec3f> wide(40);
  struct Case {
    const char* field;
    void (*spoil)(MorphJob&, std::vector<Vec3f>&);
  };
  const Case cases[] = {
      {"out_positions", [](MorphJob& b, std::vector<Vec3f>&) { b.out_positions = b.out_positions.subspan(0, 9); }},
      {"position_deltas", [](MorphJob& b, std::vector<Vec3f>&) { b.position_deltas = b.position_deltas.first(29); }},
      {"position_deltas", [](MorphJob& b, std::vector<Vec3f>&) { b.weights = b.weights.first(2); }},
      {"in_normals, out_normals", [](MorphJob& b, std::vector<Vec3f>&) { b.in_normals = {}; }},
      {"normal_deltas", [](MorphJob& b, std::vector<Vec3f>&) { b.normal_deltas = b.normal_deltas.first(10); }},
      {"begin, end", [](MorphJob& b, std::vector<Vec3f>&) { b.begin = 11; }},
      {"in_positions, out_positions",
       [](MorphJob& b, std::vector<Vec3f>& w) { b.out_positions = core::StridedSpan<Vec3f>(w.data(), 10, 10); }},
      {"in_normals, out_normals",
       [](MorphJob& b, std::vector<Vec3f>& w) { b.in_normals = core::StridedSpan<const Vec3f>(w.data(), 10, 13); }},
      {"out_positions: overlaps in_positions",
       [](MorphJob& b, std::vector<Vec3f>& w) {
         b.in_positions = std::span<const Vec3f>(w).first(10);
         b.out_positions = std::span<Vec3f>(w).subspan(1, 10);
       }},
      {"out_positions: overlaps in_normals",
       [](MorphJob& b, std::vector<Vec3f>&) { b.out_positions = std::span<Vec3f>(const_cast<Vec3f*>(b.in_normals.data()), 10); }},
      {"out_normals: overlaps in_normals",
       [](MorphJob& b, std::vector<Vec3f>& w) {
         b.in_normals = std::span<const Vec3f>(w).first(10);
         b.out_normals = std::span<Vec3f>(w).subspan(3, 10);
       }},
      {"out_normals: overlaps the positions",
       [](MorphJob& b, std::vector<Vec3f>&) { b.out_normals = std::span<Vec3f>(b.out_positions.data(), 10); }},
  };
  for (const Case& c : cases) {
    MorphJob bad = j;
    c.spoil(bad, wide);
    reason = nullptr;
    EXPECT_FALSE(bad.Validate(&reason)) << c.field;
    ASSERT_NE(reason, nullptr) << c.field;
    EXPECT_EQ(std::string(reason).rfind(c.field, 0), 0u) << "reason \"" << reason << "\" for " << c.field;
    std::fill(f.out_p.begin(), f.out_p.end(), Vec3f::Constant(-7.0f));
    EXPECT_FALSE(bad.Run());
    for (const Vec3f& p : f.out_p) ASSERT_EQ(p, Vec3f::Constant(-7.0f)) << "an invalid job wrote its output";
  }
}

TEST(Morph, AnySplitAndAnyStrideGiveTheSameBits) {
  MorphFixture f(3001, 4, 2);
  const MorphJob packed = f.Job();
  ResetOutputs(packed);
  ASSERT_TRUE(packed.Run());
  const std::vector<Vec3f> whole_p = f.out_p, whole_n = f.out_n;
  for (std::size_t v = 0; v < f.n; ++v) {
    ASSERT_FALSE(std::isnan(whole_p[v].x())) << "position " << v << " not written";
    ASSERT_FALSE(std::isnan(whole_n[v].x())) << "normal " << v << " not written";
  }
  for (const std::size_t grain : {1u, 5u, 1000u}) {
    ResetOutputs(packed);
    for (std::size_t b = 0; b < f.n; b += grain) ASSERT_TRUE(packed.Slice(b, std::min(f.n, b + grain)).Run());
    for (std::size_t v = 0; v < f.n; ++v) {
      ASSERT_TRUE(test::SameBits(whole_p[v], f.out_p[v])) << grain << " " << v;
      ASSERT_TRUE(test::SameBits(whole_n[v], f.out_n[v])) << grain << " " << v;
    }
  }
  // Interleaved {position, uv, normal} buffers in and out, on a pool.
  struct Vertex {
    Vec3f p;
    float uv[2];
    Vec3f n;
  };
  std::vector<Vertex> in(f.n), out(f.n);
  for (std::size_t v = 0; v < f.n; ++v) {
    in[v] = {f.pos[v], {1, 2}, f.nrm[v]};
    out[v] = {Vec3f::Zero(), {3, 4}, Vec3f::Zero()};
  }
  MorphJob strided = f.Job();
  strided.in_positions = core::StridedSpan<const Vec3f>(&in[0].p, f.n, sizeof(Vertex));
  strided.in_normals = core::StridedSpan<const Vec3f>(&in[0].n, f.n, sizeof(Vertex));
  strided.out_positions = core::StridedSpan<Vec3f>(&out[0].p, f.n, sizeof(Vertex));
  strided.out_normals = core::StridedSpan<Vec3f>(&out[0].n, f.n, sizeof(Vertex));
  core::ThreadPool pool(3);
  ASSERT_TRUE(core::RunParallel(strided, pool, 100));
  for (std::size_t v = 0; v < f.n; ++v) {
    ASSERT_TRUE(test::SameBits(out[v].p, whole_p[v])) << v;
    ASSERT_TRUE(test::SameBits(out[v].n, whole_n[v])) << v;
    ASSERT_EQ(out[v].uv[1], 4.0f);
  }
  // In place, on the interleaved buffer itself.
  MorphJob in_place = strided;
  in_place.out_positions = core::StridedSpan<Vec3f>(&in[0].p, f.n, sizeof(Vertex));
  in_place.out_normals = core::StridedSpan<Vec3f>(&in[0].n, f.n, sizeof(Vertex));
  const char* reason = nullptr;
  ASSERT_TRUE(in_place.Validate(&reason)) << reason;
  ASSERT_TRUE(core::RunParallel(in_place, pool, 100));
  for (std::size_t v = 0; v < f.n; ++v) {
    ASSERT_TRUE(test::SameBits(in[v].p, whole_p[v])) << v;
    ASSERT_TRUE(test::SameBits(in[v].n, whole_n[v])) << v;
  }
  // RunParallel allocates nothing.
  const test::AllocationCounter count;
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(core::RunParallel(strided, pool, 100));
  EXPECT_EQ(count.allocations(), 0u);
}

}  // namespace
}  // namespace exo::rig
