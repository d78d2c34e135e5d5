// tests/core/global_deformation_checks.h — checks shared by the taper, twist and bend tests
// (all three run through GlobalDeformationJob).
#pragma once

#include <gtest/gtest.h>

#include <cstring>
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

/// One Run over 10,007 points and normals gives the same bits as 4 threads over chunks of 333.
template <class Params>
void ExpectAnySplitGivesTheSameBits(const Params& params) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1, 2);
  const std::size_t n = 10007;
  std::vector<Vec3f> in(n), nin(n), a(n), b(n), na(n), nb(n);
  for (auto& v : in) v = {u(rng), u(rng), u(rng)};
  for (auto& v : nin) v = Vec3f(u(rng), u(rng), u(rng)).normalized();
  using Job = GlobalDeformationJob<Params>;
  ASSERT_TRUE((Job{&params, in, a, nin, na}.Run()));
  ThreadPool pool(4);
  ASSERT_TRUE(RunParallel(Job{&params, in, b, nin, nb}, pool, 333));
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), n * sizeof(Vec3f)));
  EXPECT_EQ(0, std::memcmp(na.data(), nb.data(), n * sizeof(Vec3f)));
}

}  // namespace exo::core::test
