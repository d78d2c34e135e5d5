// tests/core/global_deformation_checks.h — checks shared by the taper, twist and bend tests
// (all three run through GlobalDeformationJob).
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "exo/core/global_deformation.h"
#include "exo/core/job.h"

namespace exo::core::test {

/// `params` leaves 100 random points exactly where they are and their unit normals unchanged
/// (to 1e-6).
template <class Params>
void ExpectIdentity(const Params& params) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-2, 2);
  std::vector<Vec3f> in(100), out(100), n(100), nout(100);
  for (auto& v : in) v = {u(rng), u(rng), u(rng)};
  for (auto& v : n) v = Vec3f(u(rng), u(rng), u(rng)).normalized();
  ASSERT_TRUE((GlobalDeformationJob<Params>{&params, in, out, n, nout}.Run()));
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(out[i], in[i]) << i;
    EXPECT_LT((nout[i] - n[i]).norm(), 1e-6f) << i;
  }
}

/// One Run over 10,007 points and normals gives the same bits as 4 threads over chunks of 333 and
/// as explicit slices of 7. Every output starts as NaN, so a value a run does not write shows.
template <class Params>
void ExpectAnySplitGivesTheSameBits(const Params& params) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 2);
  const std::size_t n = 10007;
  const Vec3f nan = Vec3f::Constant(std::numeric_limits<float>::quiet_NaN());
  std::vector<Vec3f> in(n), nin(n), a(n, nan), b(n, nan), na(n, nan), nb(n, nan);
  for (auto& v : in) v = {u(rng), u(rng), u(rng)};
  for (auto& v : nin) v = Vec3f(u(rng), u(rng), u(rng)).normalized();
  using Job = GlobalDeformationJob<Params>;
  ASSERT_TRUE((Job{&params, in, a, nin, na}.Run()));
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_FALSE(std::isnan(a[i].x()) || std::isnan(na[i].x())) << "vertex " << i << " not written";
  }
  ThreadPool pool(4);
  ASSERT_TRUE(RunParallel(Job{&params, in, b, nin, nb}, pool, 333));
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), n * sizeof(Vec3f)));
  EXPECT_EQ(0, std::memcmp(na.data(), nb.data(), n * sizeof(Vec3f)));
  std::fill(b.begin(), b.end(), nan);
  std::fill(nb.begin(), nb.end(), nan);
  const Job sliced{&params, in, b, nin, nb};
  for (std::size_t s = 0; s < n; s += 7) ASSERT_TRUE(sliced.Slice(s, std::min(n, s + 7)).Run());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), n * sizeof(Vec3f)));
  EXPECT_EQ(0, std::memcmp(na.data(), nb.data(), n * sizeof(Vec3f)));
}

}  // namespace exo::core::test
