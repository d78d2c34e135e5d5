// The job contract (exo/core/job.h) for the cage, polyline, warp, 2D grid and Barr (bend, taper,
// twist) jobs, on hand-made bind tables: every Validate failure gives its reason, any split gives
// the same bits (outputs poisoned between the runs, normals through the job), interleaved
// attributes give the packed bits and leave the rest of the vertex alone, and nothing allocates.
// (FfdJob's are in ffd_test.cpp.)
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "core/job_checks.h"
#include "exo/core/bend.h"
#include "exo/core/cage.h"
#include "exo/core/grid2d.h"
#include "exo/core/job.h"
#include "exo/core/polyline.h"
#include "exo/core/taper.h"
#include "exo/core/twist.h"
#include "exo/core/warp.h"

namespace exo::core {
namespace {

using test::BadJob;

std::vector<Vec3f> Random(std::size_t n, unsigned seed, float lo = -1.0f, float hi = 1.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<Vec3f> p(n);
  for (Vec3f& v : p) v = {u(rng), u(rng), u(rng)};
  return p;
}

std::vector<unsigned char> BytesOf(test::Interleaved& a) { return test::Bytes(std::span<const Vec3f>(a.Packed())); }

// --- cage --------------------------------------------------------------------------------------

// A table of #B = 203 bound points and #C = 9 cage points with random weights, dense or CSR.
CageTable RandomCageTable(bool dense, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> w(-0.5f, 1.0f);
  CageTable t;
  t.rest_cage_points = Random(9, seed + 1);
  t.rest_points = Random(203, seed + 2);
  t.dense = dense;
  if (dense) {
    t.weights.resize(t.padded_point_count() * t.cage_point_count());
    for (std::size_t i = 0; i < t.point_count(); ++i)
      for (std::size_t k = 0; k < t.cage_point_count(); ++k) t.weights[t.DenseIndex(i, k)] = w(rng);
  } else {
    t.row_offsets = {0};
    for (std::size_t i = 0; i < t.point_count(); ++i) {
      for (std::int32_t k = 0; k < 9; ++k)
        if ((i + static_cast<std::size_t>(k)) % 3 != 0) {
          t.columns.push_back(k);
          t.weights.push_back(w(rng));
        }
      t.row_offsets.push_back(static_cast<std::int32_t>(t.columns.size()));
    }
  }
  return t;
}

TEST(JobContract, CageReasons) {
  const CageTable t = RandomCageTable(true, 1);
  CageTable short_weights = t, bad_csr = RandomCageTable(false, 2);
  short_weights.weights.pop_back();
  bad_csr.columns.pop_back();
  const std::vector<Vec3f> cage = Random(9, 3);
  static std::vector<Vec3f> out;
  out.assign(203, Vec3f::Zero());
  const CageJob good{&t, cage, out};
  test::ExpectReasons<CageJob>(
      good, {
                {"table: null", [](CageJob& j) { j.table = nullptr; }},
                {"table: dense", [&](CageJob& j) { j.table = &short_weights; }},
                {"table: CSR", [&](CageJob& j) {
                   j.table = &bad_csr;
                 }},
                {"cage_points:", [&](CageJob& j) { j.cage_points = std::span<const Vec3f>(cage).first(8); }},
                {"out_positions: size", [](CageJob& j) { j.out_positions = std::span<Vec3f>(out).first(202); }},
                {"begin, end:", [](CageJob& j) { j.end = 204; }},
                {"begin, end:", [](CageJob& j) { j.begin = 5, j.end = 4; }},
                {"out_positions: stride", [](CageJob& j) { j.out_positions = StridedSpan<Vec3f>(out.data(), 203, 6); }},
            });
}

TEST(JobContract, CageSplitsStridesAndAllocations) {
  for (bool dense : {true, false}) {
    const CageTable t = RandomCageTable(dense, 4);
    const std::vector<Vec3f> cage = Random(9, 5);
    std::vector<Vec3f> packed(t.point_count());
    ASSERT_TRUE((CageJob{&t, cage, packed}.Run()));
    test::Interleaved strided(t.point_count());
    const CageJob job{&t, cage, strided.span()};
    ASSERT_TRUE(job.Run());
    EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(packed)) == BytesOf(strided)) << dense;
    EXPECT_TRUE(strided.GapsUntouched());
    test::ExpectAnySplitGivesTheSameBits(job, [&] { strided.Poison(); }, [&] { return BytesOf(strided); });
    const CageJob packed_job{&t, cage, packed};
    test::ExpectAnySplitGivesTheSameBits(
        packed_job, [&] { test::Poison({packed.data()->data(), 3 * packed.size()}); },
        [&] { return test::Bytes(std::span<const Vec3f>(packed)); });
    ThreadPool pool(3);
    test::ExpectNoAllocation([&] {
      EXPECT_TRUE(RunParallel(job, pool, 16));
      EXPECT_TRUE(packed_job.Run());
    });
  }
}

// --- polyline ----------------------------------------------------------------------------------

struct PolylineFixture {
  std::vector<Vec3f> rest = {{0, 0, 0}, {1, 0, 0}, {2, 0.5f, 0}, {3, 0.5f, 0.5f}};
  std::vector<Vec3f> deformed = {{0, 0, 0}, {0.9f, 0.2f, 0}, {1.7f, 0.9f, 0.1f}, {2.5f, 1.5f, 0.7f}};
  std::vector<Eigen::Quaternionf> rotations = std::vector<Eigen::Quaternionf>(3);
  PolylineBinding binding;
  PolylineFixture() {
    EXPECT_TRUE(PolylineRotations(rest, deformed, rotations));
    std::mt19937 rng(6);
    std::uniform_real_distribution<float> u(0, 1), o(-0.3f, 0.3f);
    binding.point_count = 4;
    for (int i = 0; i < 301; ++i) {
      binding.segments.push_back(i % 3);
      const bool wedge = i % 3 != 2 && i % 5 == 0;
      binding.t.push_back(wedge ? 1.0f : u(rng));
      binding.wedge.push_back(wedge ? u(rng) : -1.0f);
      binding.offsets.push_back(Vec3f(o(rng), o(rng), o(rng)));
    }
    EXPECT_TRUE(binding.IsValid(nullptr));
  }
};

TEST(JobContract, PolylineReasons) {
  PolylineFixture f;
  PolylineBinding one_point = f.binding, short_t = f.binding;
  one_point.point_count = 1;
  short_t.t.pop_back();
  static std::vector<Vec3f> out;
  out.assign(301, Vec3f::Zero());
  const PolylineJob good{&f.binding, f.deformed, f.rotations, out};
  test::ExpectReasons<PolylineJob>(
      good, {
                {"binding: null", [](PolylineJob& j) { j.binding = nullptr; }},
                {"binding: a polyline", [&](PolylineJob& j) { j.binding = &one_point; }},
                {"binding: arrays", [&](PolylineJob& j) { j.binding = &short_t; }},
                {"deformed:", [&](PolylineJob& j) { j.deformed = std::span<const Vec3f>(f.deformed).first(3); }},
                {"rotations:", [&](PolylineJob& j) { j.rotations = std::span<const Eigen::Quaternionf>(f.rotations).first(2); }},
                {"out_positions: size", [](PolylineJob& j) { j.out_positions = std::span<Vec3f>(out).first(300); }},
                {"begin, end:", [](PolylineJob& j) { j.begin = 302; }},
                {"out_positions: stride", [](PolylineJob& j) { j.out_positions = StridedSpan<Vec3f>(out.data(), 301, 13); }},
            });
}

TEST(JobContract, PolylineSplitsStridesAndAllocations) {
  PolylineFixture f;
  std::vector<Vec3f> packed(301);
  ASSERT_TRUE((PolylineJob{&f.binding, f.deformed, f.rotations, packed}.Run()));
  test::Interleaved strided(301, 4, 1);
  const PolylineJob job{&f.binding, f.deformed, f.rotations, strided.span()};
  ASSERT_TRUE(job.Run());
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(packed)) == BytesOf(strided));
  EXPECT_TRUE(strided.GapsUntouched());
  test::ExpectAnySplitGivesTheSameBits(job, [&] { strided.Poison(); }, [&] { return BytesOf(strided); });
  const PolylineJob packed_job{&f.binding, f.deformed, f.rotations, packed};
  test::ExpectAnySplitGivesTheSameBits(
      packed_job, [&] { test::Poison({packed.data()->data(), 3 * packed.size()}); },
      [&] { return test::Bytes(std::span<const Vec3f>(packed)); });
  ThreadPool pool(3);
  test::ExpectNoAllocation([&] { EXPECT_TRUE(RunParallel(job, pool, 10)); });
}

// --- warp --------------------------------------------------------------------------------------

struct WarpFixture {
  WarpTable table;
  std::vector<Vec3f> displacements = Random(5, 7);
  std::vector<Vec3f> in = Random(257, 8);
  WarpFixture() {
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> w(0.01f, 1.0f);
    table.seed_count = 5;
    for (std::size_t j = 0; j < in.size(); ++j) {
      for (std::int32_t s = 0; s < 5; ++s)
        if ((j + static_cast<std::size_t>(s)) % 4 == 0 || j % 7 == 0) {
          table.seeds.push_back(s);
          table.weights.push_back(w(rng));
        }
      table.offsets.push_back(static_cast<std::int32_t>(table.seeds.size()));
    }
    EXPECT_TRUE(table.IsValid(nullptr));
  }
};

TEST(JobContract, WarpReasons) {
  WarpFixture f;
  WarpTable no_offsets = f.table, short_weights = f.table;
  no_offsets.offsets.clear();
  short_weights.weights.pop_back();
  static std::vector<Vec3f> in, out;
  in = f.in;
  in.push_back(Vec3f::Zero());  // one more, so a view one float on still lies inside
  out.assign(f.in.size(), Vec3f::Zero());
  const WarpJob good{&f.table, f.displacements, std::span<const Vec3f>(in).first(257), out};
  test::ExpectReasons<WarpJob>(
      good, {
                {"table: null", [](WarpJob& j) { j.table = nullptr; }},
                {"table: offsets", [&](WarpJob& j) { j.table = &no_offsets; }},
                {"table: seeds and weights", [&](WarpJob& j) { j.table = &short_weights; }},
                {"in_positions: size", [](WarpJob& j) { j.in_positions = std::span<const Vec3f>(in).first(256); }},
                {"in_positions: size", [](WarpJob& j) { j.in_positions = in; }},
                {"displacements:", [&](WarpJob& j) { j.displacements = std::span<const Vec3f>(f.displacements).first(4); }},
                {"out_positions: size", [](WarpJob& j) { j.out_positions = std::span<Vec3f>(out).first(256); }},
                {"begin, end:", [](WarpJob& j) { j.end = 258; }},
                {"in_positions, out_positions: stride",
                 [](WarpJob& j) { j.in_positions = StridedSpan<const Vec3f>(in.data(), 257, 10); }},
                {"out_positions: overlaps", [](WarpJob& j) {
                   j.out_positions = StridedSpan<Vec3f>(reinterpret_cast<Vec3f*>(in.data()->data() + 1), 257, 12);
                 }},
            });
}

TEST(JobContract, WarpSplitsStridesInPlaceAndAllocations) {
  WarpFixture f;
  std::vector<Vec3f> packed(f.in.size());
  ASSERT_TRUE((WarpJob{&f.table, f.displacements, f.in, packed}.Run()));
  test::Interleaved in(f.in, 9, 3), out(f.in.size(), 5, 0);
  const WarpJob job{&f.table, f.displacements, in.cspan(), out.span()};
  ASSERT_TRUE(job.Run());
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(packed)) == BytesOf(out));
  EXPECT_TRUE(out.GapsUntouched());
  EXPECT_TRUE(in.GapsUntouched());
  test::ExpectAnySplitGivesTheSameBits(job, [&] { out.Poison(); }, [&] { return BytesOf(out); });
  // In place, interleaved: the same bits.
  test::Interleaved inplace(f.in, 9, 3);
  ASSERT_TRUE((WarpJob{&f.table, f.displacements, inplace.cspan(), inplace.span()}.Run()));
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(packed)) == BytesOf(inplace));
  ThreadPool pool(3);
  test::ExpectNoAllocation([&] { EXPECT_TRUE(RunParallel(job, pool, 10)); });
}

// --- 2D grid -----------------------------------------------------------------------------------

struct GridFixture {
  Grid2dBinding binding;
  std::vector<Vec2f> deformed;
  std::vector<Vec3f> in = Random(263, 10, -0.2f, 3.2f);
  GridFixture() {
    binding.plane = GridPlane::kYZ;
    binding.nu = 4;
    binding.nv = 3;
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(0, 1), d(-0.2f, 0.2f);
    for (std::size_t k = 0; k < in.size(); ++k) {
      binding.cells.push_back(k % 9 == 0 ? -1 : static_cast<std::int32_t>(k % 6));
      binding.uv.push_back(Vec2f(u(rng), u(rng)));
    }
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 4; ++i) deformed.push_back(Vec2f(i + d(rng), j + d(rng)));
    EXPECT_TRUE(binding.IsValid(nullptr));
  }
};

TEST(JobContract, Grid2dReasons) {
  GridFixture f;
  Grid2dBinding thin = f.binding, short_uv = f.binding;
  thin.nv = 1;
  short_uv.uv.pop_back();
  static std::vector<Vec3f> in, out;
  in = f.in;
  in.push_back(Vec3f::Zero());  // one more, so a view one float on still lies inside
  out.assign(f.in.size(), Vec3f::Zero());
  const Grid2dJob good{&f.binding, f.deformed, std::span<const Vec3f>(in).first(263), out};
  test::ExpectReasons<Grid2dJob>(
      good, {
                {"binding: null", [](Grid2dJob& j) { j.binding = nullptr; }},
                {"binding: a grid", [&](Grid2dJob& j) { j.binding = &thin; }},
                {"binding: cells and uv", [&](Grid2dJob& j) { j.binding = &short_uv; }},
                {"deformed:", [&](Grid2dJob& j) { j.deformed = std::span<const Vec2f>(f.deformed).first(11); }},
                {"in_positions: size", [](Grid2dJob& j) { j.in_positions = std::span<const Vec3f>(in).first(262); }},
                {"out_positions: size", [](Grid2dJob& j) { j.out_positions = std::span<Vec3f>(out).first(262); }},
                {"begin, end:", [](Grid2dJob& j) { j.begin = 9, j.end = 8; }},
                {"in_positions, out_positions: stride",
                 [](Grid2dJob& j) { j.out_positions = StridedSpan<Vec3f>(out.data(), 263, 7); }},
                {"out_positions: overlaps", [](Grid2dJob& j) {
                   j.out_positions = StridedSpan<Vec3f>(reinterpret_cast<Vec3f*>(in.data()->data() + 2), 263, 12);
                 }},
            });
}

TEST(JobContract, Grid2dSplitsStridesInPlaceAndAllocations) {
  GridFixture f;
  std::vector<Vec3f> packed(f.in.size());
  ASSERT_TRUE((Grid2dJob{&f.binding, f.deformed, f.in, packed}.Run()));
  test::Interleaved in(f.in, 6, 3), out(f.in.size(), 8, 4);
  const Grid2dJob job{&f.binding, f.deformed, in.cspan(), out.span()};
  ASSERT_TRUE(job.Run());
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(packed)) == BytesOf(out));
  EXPECT_TRUE(out.GapsUntouched());
  test::ExpectAnySplitGivesTheSameBits(job, [&] { out.Poison(); }, [&] { return BytesOf(out); });
  test::Interleaved inplace(f.in, 6, 3);
  ASSERT_TRUE((Grid2dJob{&f.binding, f.deformed, inplace.cspan(), inplace.span()}.Run()));
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(packed)) == BytesOf(inplace));
  ThreadPool pool(3);
  test::ExpectNoAllocation([&] { EXPECT_TRUE(RunParallel(job, pool, 10)); });
}

// --- Barr: bend, taper, twist ------------------------------------------------------------------

BendParams Bend() {
  BendParams p;
  p.frame.origin = Vec3f(0.1f, -0.2f, 0.3f);
  p.frame.axes = Eigen::AngleAxisf(0.4f, Vec3f(1, 2, 3).normalized()).toRotationMatrix();
  p.zmin = -0.3f;
  p.zmax = 0.5f;
  p.y0 = 1.5f;
  p.rate = 0.8f;
  return p;
}
TaperParams Taper() {
  TaperParams p;
  p.axis = 1;
  p.z0 = -0.5f;
  p.z1 = 0.8f;
  p.s0 = 1.2f;
  p.s1 = 0.4f;
  return p;
}
TwistParams Twist() {
  TwistParams p;
  p.frame.origin = Vec3f(0.5f, 0, 0);
  p.axis = 0;
  p.rate = 1.3f;
  return p;
}

template <class Params>
void ExpectGlobalReasons(const Params& params, const Params& invalid) {
  using Job = GlobalDeformationJob<Params>;
  static std::vector<Vec3f> in, out, nin, nout, shared;
  in = Random(100, 12);
  nin = Random(100, 13);
  out.assign(100, Vec3f::Zero());
  nout.assign(100, Vec3f::Zero());
  shared.assign(200, Vec3f::Zero());
  const Job good{&params, in, out, nin, nout};
  test::ExpectReasons<Job>(
      good, {
                {"params: null", [](Job& j) { j.params = nullptr; }},
                {"params: invalid", [&](Job& j) { j.params = &invalid; }},
                {"out_positions: size", [](Job& j) { j.out_positions = std::span<Vec3f>(out).first(99); }},
                {"in_normals, out_normals: must", [](Job& j) { j.in_normals = {}; }},
                {"in_normals, out_normals: must", [](Job& j) { j.out_normals = std::span<Vec3f>(nout).first(1); }},
                {"begin, end:", [](Job& j) { j.end = 101; }},
                {"in_positions, out_positions: stride",
                 [](Job& j) { j.in_positions = StridedSpan<const Vec3f>(in.data(), 100, 11); }},
                {"in_normals, out_normals: stride",
                 [](Job& j) { j.out_normals = StridedSpan<Vec3f>(nout.data(), 100, 8); }},
                {"out_positions: overlaps in_positions", [](Job& j) {
                   j.in_positions = std::span<const Vec3f>(shared).first(100);
                   j.out_positions = std::span<Vec3f>(shared).subspan(50, 100);
                 }},
                {"out_positions: overlaps the normals", [](Job& j) { j.out_positions = nout; }},
                {"out_normals: overlaps in_normals", [](Job& j) {
                   j.in_normals = std::span<const Vec3f>(shared).first(100);
                   j.out_normals = std::span<Vec3f>(shared).subspan(1, 100);
                 }},
                {"out_normals: overlaps in_positions", [](Job& j) { j.out_normals = StridedSpan<Vec3f>(in.data(), 100, 12); }},
            });
}

TEST(JobContract, BarrReasons) {
  BendParams bad_bend = Bend();
  bad_bend.rate = 0.0f;
  ExpectGlobalReasons(Bend(), bad_bend);
  TaperParams bad_taper = Taper();
  bad_taper.z1 = bad_taper.z0;
  ExpectGlobalReasons(Taper(), bad_taper);
  TwistParams bad_twist = Twist();
  bad_twist.axis = 3;
  ExpectGlobalReasons(Twist(), bad_twist);
}

template <class Params>
void ExpectGlobalSplitsAndStrides(const Params& params) {
  using Job = GlobalDeformationJob<Params>;
  const std::vector<Vec3f> in = Random(311, 14, -1.0f, 1.5f);
  std::vector<Vec3f> nin = Random(311, 15);
  for (Vec3f& n : nin) n.normalize();
  std::vector<Vec3f> out(in.size()), nout(in.size()), pos_only(in.size());
  ASSERT_TRUE((Job{&params, in, out, nin, nout}.Run()));
  ASSERT_TRUE((Job{&params, in, pos_only, {}, {}}.Run()));
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(out)) == test::Bytes(std::span<const Vec3f>(pos_only)));
  // One interleaved vertex: position at 0, normal at 3 (stride 8); inputs in another layout.
  test::Interleaved ip(in, 6, 0), inn(nin, 6, 3), op(in.size(), 8, 0), on(in.size(), 8, 3);
  const Job job{&params, ip.cspan(), op.span(), inn.cspan(), on.span()};
  ASSERT_TRUE(job.Run());
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(out), std::span<const Vec3f>(nout)) ==
              test::Bytes(std::span<const Vec3f>(op.Packed()), std::span<const Vec3f>(on.Packed())));
  test::ExpectAnySplitGivesTheSameBits(
      job, [&] { op.Poison(), on.Poison(); },
      [&] { return test::Bytes(std::span<const Vec3f>(op.Packed()), std::span<const Vec3f>(on.Packed())); });
  const Job packed{&params, in, out, nin, nout};
  test::ExpectAnySplitGivesTheSameBits(
      packed,
      [&] {
        test::Poison({out.data()->data(), 3 * out.size()});
        test::Poison({nout.data()->data(), 3 * nout.size()});
      },
      [&] { return test::Bytes(std::span<const Vec3f>(out), std::span<const Vec3f>(nout)); });
  // Both attributes in place in one interleaved buffer.
  test::Interleaved p2(in, 7, 0);
  for (std::size_t i = 0; i < in.size(); ++i) {
    p2.storage[7 * i + 3] = nin[i].x(), p2.storage[7 * i + 4] = nin[i].y(), p2.storage[7 * i + 5] = nin[i].z();
  }
  const StridedSpan<Vec3f> pos = p2.span(), nrm(reinterpret_cast<Vec3f*>(p2.storage.data() + 3), in.size(), 28);
  ASSERT_TRUE((Job{&params, pos, pos, nrm, nrm}.Run()));
  std::vector<Vec3f> pp(in.size()), nn(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) pp[i] = pos[i], nn[i] = nrm[i];
  EXPECT_TRUE(test::Bytes(std::span<const Vec3f>(out), std::span<const Vec3f>(nout)) ==
              test::Bytes(std::span<const Vec3f>(pp), std::span<const Vec3f>(nn)));
  ThreadPool pool(3);
  test::ExpectNoAllocation([&] {
    EXPECT_TRUE(RunParallel(job, pool, 10));
    EXPECT_TRUE(RunParallel(packed, pool, 10));
  });
}

TEST(JobContract, BarrSplitsStridesInPlaceAndAllocations) {
  ExpectGlobalSplitsAndStrides(Bend());
  ExpectGlobalSplitsAndStrides(Taper());
  ExpectGlobalSplitsAndStrides(Twist());
}

}  // namespace
}  // namespace exo::core
