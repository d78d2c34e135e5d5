// Cage deformer: OpenSubdiv refinement with creases and corners, mean value coordinates, the bind
// W = B·S and the runtime job (exo/core/cage.h, exo/core/offline/cage_bind.h).
#include "exo/core/cage.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/Eigenvalues>

#include <bit>
#include <cmath>
#include <functional>
#include <cstring>
#include <numbers>
#include <random>

#include "exo/core/cpu.h"
#include "exo/core/job.h"
#include "exo/core/offline/cage_bind.h"
#include "exo/core/offline/error.h"

namespace exo::core {
namespace {

Cage MakeCage(const std::vector<Eigen::Vector3f>& points, const std::vector<std::vector<std::int32_t>>& faces,
              const char* name = "test-cage") {
  Cage c;
  c.name = name;
  c.mesh.positions.resize(static_cast<Eigen::Index>(points.size()), 3);
  for (std::size_t i = 0; i < points.size(); ++i) c.mesh.positions.row(static_cast<Eigen::Index>(i)) = points[i].transpose();
  for (const auto& f : faces) c.mesh.AddFace(f);
  return c;
}

// The cube [-1, 1]³, outward quads. Vertex i has coordinates (±1 by bits 0, 1, 2 of i).
Cage Cube() {
  std::vector<Eigen::Vector3f> p;
  for (int i = 0; i < 8; ++i) p.emplace_back(i & 1 ? 1.f : -1.f, i & 2 ? 1.f : -1.f, i & 4 ? 1.f : -1.f);
  return MakeCage(p, {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}});
}

// A five-pointed star prism (non-convex, star-shaped about the z axis), z in [-0.5, 0.5].
Cage StarPrism() {
  std::vector<Eigen::Vector3f> p;
  for (int layer = 0; layer < 2; ++layer)
    for (int i = 0; i < 10; ++i) {
      const float a = std::numbers::pi_v<float> * static_cast<float>(i) / 5.0f;
      const float r = i % 2 ? 0.45f : 1.2f;
      p.emplace_back(r * std::cos(a), r * std::sin(a), layer ? 0.5f : -0.5f);
    }
  p.emplace_back(0.f, 0.f, -0.5f);  // 20: bottom centre
  p.emplace_back(0.f, 0.f, 0.5f);   // 21: top centre
  std::vector<std::vector<std::int32_t>> f;
  for (int i = 0; i < 10; ++i) {
    const int j = (i + 1) % 10;
    f.push_back({i, j, 10 + j, 10 + i});
    f.push_back({20, j, i});
    f.push_back({21, 10 + i, 10 + j});
  }
  return MakeCage(p, f);
}

// A genus-1 torus of square cross-section: 8 around the z axis × 4 around the tube.
Cage Torus() {
  std::vector<Eigen::Vector3f> p;
  const int n = 8;
  const float rr[4] = {1.0f, 2.0f, 2.0f, 1.0f}, zz[4] = {-0.5f, -0.5f, 0.5f, 0.5f};
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 4; ++k) {
      const float a = 2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / n;
      p.emplace_back(rr[k] * std::cos(a), rr[k] * std::sin(a), zz[k]);
    }
  std::vector<std::vector<std::int32_t>> f;
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 4; ++k) {
      const int i1 = (i + 1) % n, k1 = (k + 1) % 4;
      f.push_back({i * 4 + k, i * 4 + k1, i1 * 4 + k1, i1 * 4 + k});
    }
  return MakeCage(p, f);
}

// The reason IsValid gives, and the same reason named by the cage in the error RefineCage throws.
void ExpectInputError(const Cage& c, const std::string& expected) {
  std::string why;
  EXPECT_FALSE(c.IsValid(&why)) << "no error, expected: " << expected;
  EXPECT_NE(why.find(expected), std::string::npos) << why;
  EXPECT_FALSE(c.IsValid(nullptr));
  try {
    (void)RefineCage(c, 1);
    ADD_FAILURE() << "RefineCage accepted it, expected: " << expected;
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()), "test-cage: " + why);
  }
}

Eigen::Index Nearest(const Points3d& q, const Eigen::Vector3d& x) {
  Eigen::Index best = 0;
  (q.rowwise() - x.transpose()).rowwise().squaredNorm().minCoeff(&best);
  return best;
}

// ---------------------------------------------------------------------------------------------
// Runtime job validity first.

TEST(CageJob, ValidateRejectsBadShapes) {
  CageTable t;
  t.rest_cage_points = {Vec3f::Zero(), Vec3f::Ones()};
  t.rest_points = {Vec3f::Zero(), Vec3f::Zero(), Vec3f::Zero()};
  t.weights.assign(8, 0.5f);  // 3 rows padded to 4, 2 cage points
  std::string why;
  EXPECT_TRUE(t.IsValid(&why)) << why;
  std::vector<Vec3f> cage(2), cage3(3), out(3), out4(4);
  EXPECT_TRUE((CageJob{&t, cage, out, 0}.Validate()));
  EXPECT_FALSE((CageJob{nullptr, cage, out, 0}.Validate()));
  EXPECT_FALSE((CageJob{&t, cage3, out, 0}.Validate()));
  EXPECT_FALSE((CageJob{&t, cage, out4, 0}.Validate()));
  EXPECT_FALSE((CageJob{&t, cage, std::span<Vec3f>(out).first(2)}.Validate()));  // #B outputs
  CageJob range{&t, cage, out};
  range.begin = 1;
  range.end = 4;
  EXPECT_FALSE(range.Validate());
  range.end = 3;
  EXPECT_TRUE(range.Validate());
  t.weights.pop_back();
  EXPECT_FALSE(t.IsValid(nullptr));
  EXPECT_FALSE((CageJob{&t, cage, out, 0}.Run()));
  t.weights.push_back(std::numeric_limits<float>::quiet_NaN());
  EXPECT_FALSE(t.IsValid(nullptr));
  CageTable csr = t;
  csr.dense = false;
  csr.weights = {1.0f, 1.0f};
  csr.columns = {0, 2};
  csr.row_offsets = {0, 1, 2, 2};
  EXPECT_FALSE(csr.IsValid(nullptr));  // column 2 out of range
  csr.columns = {0, 1};
  EXPECT_TRUE(csr.IsValid(&why)) << why;
  csr.row_offsets = {0, 2, 1, 2};
  EXPECT_FALSE(csr.IsValid(nullptr));
}

TEST(CageJob, FormulaAtHandCheckedPoints) {
  // x_i = r_i + Σ_k W_ik (P'_k − P_k), dense and CSR.
  CageTable t;
  t.rest_cage_points = {Vec3f(0, 0, 0), Vec3f(1, 0, 0)};
  t.rest_points = {Vec3f(0.25f, 0, 0), Vec3f(5, 5, 5)};
  // Dense rows in blocks of 4: W_ik at 4·k + i (one block).
  t.weights = {0.75f, 0.0f, 0.0f, 0.0f, 0.25f, 0.0f, 0.0f, 0.0f};
  const std::vector<Vec3f> moved = {Vec3f(0, 1, 0), Vec3f(1, 0, 2)};
  std::vector<Vec3f> out(2);
  ASSERT_TRUE((CageJob{&t, moved, out, 0}.Run()));
  EXPECT_LT((out[0] - Vec3f(0.25f, 0.75f, 0.5f)).norm(), 1e-6f);
  EXPECT_EQ(out[1], Vec3f(5, 5, 5));
  CageTable c = t;
  c.dense = false;
  c.weights = {0.75f, 0.25f};
  c.columns = {0, 1};
  c.row_offsets = {0, 2, 2};
  std::vector<Vec3f> out2(2);
  ASSERT_TRUE((CageJob{&c, moved, out2, 0}.Run()));
  EXPECT_EQ(out2[0], out[0]);
  EXPECT_EQ(out2[1], out[1]);
}

// ---------------------------------------------------------------------------------------------
// Validation of cages.

TEST(CageValidate, BadCagesAreErrorsNamingThePlace) {
  std::string why;
  EXPECT_TRUE(Cube().IsValid(&why)) << why;
  EXPECT_TRUE(StarPrism().IsValid(&why)) << why;
  EXPECT_TRUE(Torus().IsValid(&why)) << why;
  Cage open = Cube();
  open.mesh.face_offsets.pop_back();
  open.mesh.face_vertices.resize(20);
  ExpectInputError(open, "is a boundary edge: the cage is open");
  Cage flipped = Cube();
  std::swap(flipped.mesh.face_vertices[1], flipped.mesh.face_vertices[3]);
  ExpectInputError(flipped, "not consistently oriented");
  Cage repeated = Cube();
  repeated.mesh.face_vertices[1] = repeated.mesh.face_vertices[0];
  ExpectInputError(repeated, "face 0 is degenerate: it uses vertex 0 twice");
  Cage flat = Cube();
  for (Eigen::Index v = 0; v < 8; ++v) flat.mesh.positions(v, 2) = 0.0f;  // every face collinear or flat
  ExpectInputError(flat, "is degenerate: it has zero area");
  Cage unused = Cube();
  unused.mesh.positions.conservativeResize(9, 3);
  unused.mesh.positions.row(8) << 5, 5, 5;
  ExpectInputError(unused, "vertex 8 is used by no face");
  // Three faces on one edge: the cube plus a fin glued to edge (0, 1).
  Cage fin = Cube();
  fin.mesh.positions.conservativeResize(10, 3);
  fin.mesh.positions.row(8) << -1, -3, -3;
  fin.mesh.positions.row(9) << 1, -3, -3;
  const std::int32_t fa[4] = {0, 1, 9, 8}, fb[4] = {8, 9, 1, 0};
  fin.mesh.AddFace(fa);
  fin.mesh.AddFace(fb);
  ExpectInputError(fin, "more than two faces share it (non-manifold edge)");
  // Two cubes sharing one vertex (vertex 7 of the first is vertex 0 of the second).
  Cage two = Cube();
  two.mesh.positions.conservativeResize(15, 3);
  for (int i = 1; i < 8; ++i)
    two.mesh.positions.row(7 + i) << (i & 1 ? 3.f : 1.f), (i & 2 ? 3.f : 1.f), (i & 4 ? 3.f : 1.f);
  const Cage cube = Cube();
  for (std::int32_t f = 0; f < 6; ++f) {
    std::vector<std::int32_t> g;
    for (std::int32_t v : cube.mesh.face(f)) g.push_back(v == 0 ? 7 : v + 7);
    two.mesh.AddFace(g);
  }
  ExpectInputError(two, "vertex 7 is non-manifold");
  Cage crease = Cube();
  crease.creases.push_back({0, 7, 1.0f});
  ExpectInputError(crease, "crease 0 (0, 7): not an edge of the cage");
  Cage corner = Cube();
  corner.corners.push_back({8, 1.0f});
  ExpectInputError(corner, "corner 0 (vertex 8): vertex index out of range");
  Cage out_of_range = Cube();
  out_of_range.mesh.face_vertices[5] = 8;
  ExpectInputError(out_of_range, "face 1: vertex index 8 out of range");
  Cage tiny = MakeCage({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}, {0, 2, 1}});
  ExpectInputError(tiny, "at least 4 vertices");
}

// ---------------------------------------------------------------------------------------------
// Refinement with OpenSubdiv.

TEST(CageRefine, CatmullClarkRulesCreasesAndCornersAtHandCheckedPoints) {
  // Smooth cube, level 1: the corner (1,1,1) goes to (Q + 2R + (n − 3)S)/n = (1/3 + 4/3)/3 = 5/9;
  // the edge point of edge (1,1,±1) is (v_1 + v_2 + f_1 + f_2)/4 = (3/4, 3/4, 0).
  const RefinedCage smooth = RefineCage(Cube(), 1);
  EXPECT_EQ(smooth.point_count(), 8 + 12 + 6);
  EXPECT_EQ(smooth.triangles.size(), 24u * 2);
  const Eigen::Vector3d corner(5.0 / 9, 5.0 / 9, 5.0 / 9);
  EXPECT_LT((smooth.points.row(Nearest(smooth.points, corner)).transpose() - corner).norm(), 1e-12);
  const Eigen::Vector3d edge(0.75, 0.75, 0);
  EXPECT_LT((smooth.points.row(Nearest(smooth.points, edge)).transpose() - edge).norm(), 1e-12);
  // An infinitely sharp corner stays put; an infinitely sharp edge takes its midpoint.
  Cage tagged = Cube();
  tagged.corners.push_back({7, 10.0f});
  tagged.creases.push_back({3, 7, 10.0f});  // (1,1,-1)–(1,1,1)
  const RefinedCage sharp = RefineCage(tagged, 1);
  const Eigen::Vector3d v7(1, 1, 1), mid(1, 1, 0);
  EXPECT_LT((sharp.points.row(Nearest(sharp.points, v7)).transpose() - v7).norm(), 1e-12);
  EXPECT_LT((sharp.points.row(Nearest(sharp.points, mid)).transpose() - mid).norm(), 1e-12);
  // A semi-sharp crease (sharpness 0.5) lands in between (OpenSubdiv blends the rules).
  Cage semi = Cube();
  semi.creases.push_back({3, 7, 0.5f});
  const RefinedCage half = RefineCage(semi, 1);
  const Eigen::Vector3d hp = half.points.row(Nearest(half.points, mid)).transpose();
  EXPECT_GT(hp.x(), 0.75 + 1e-6);
  EXPECT_LT(hp.x(), 1.0 - 1e-6);
}

TEST(CageRefine, FullySharpCageRefinesToItsOwnPolygons) {
  Cage c = Cube();
  for (std::int32_t f = 0; f < 6; ++f) {
    const auto face = c.mesh.face(f);
    for (std::size_t i = 0; i < 4; ++i) c.creases.push_back({face[i], face[(i + 1) % 4], 10.0f});
  }
  const RefinedCage r = RefineCage(c, 2);
  EXPECT_EQ(r.point_count(), 6 * 9 + 12 * 3 + 8);  // the 5×5 grid on each face of the cube
  for (Eigen::Index i = 0; i < r.points.rows(); ++i) {
    EXPECT_NEAR(r.points.row(i).cwiseAbs().maxCoeff(), 1.0, 1e-12) << i;  // on the cube
    for (int k = 0; k < 3; ++k) {
      const double g = r.points(i, k) * 2.0;  // on the bilinear grid of step 1/2
      EXPECT_NEAR(g, std::round(g), 1e-12) << i;
    }
  }
  // Without the tags the same cage shrinks away from its corners.
  const RefinedCage s = RefineCage(Cube(), 2);
  EXPECT_LT(s.points.cwiseAbs().rowwise().maxCoeff().minCoeff(), 0.9);
}

TEST(CageRefine, StencilsArePartitionsOfUnityAndReproduceAffineMaps) {
  for (const Cage& c : {Cube(), StarPrism(), Torus()}) {
    for (int level : {0, 1, 2}) {
      const RefinedCage r = RefineCage(c, level);
      for (std::size_t i = 0; i + 1 < r.stencil_offsets.size(); ++i) {
        double sum = 0;
        for (std::int32_t n = r.stencil_offsets[i]; n < r.stencil_offsets[i + 1]; ++n) sum += r.stencil_weights[static_cast<std::size_t>(n)];
        EXPECT_NEAR(sum, 1.0, 1e-12);
      }
      Eigen::Matrix3d A;
      A << 1.2, 0.3, -0.1, 0.0, 0.8, 0.4, 0.2, -0.3, 1.1;
      const Eigen::RowVector3d t(0.5, -2, 3);
      const Points3d moved = (r.coarse_points * A.transpose()).rowwise() + t;
      const Points3d expected = (r.points * A.transpose()).rowwise() + t;
      EXPECT_LT((r.Refine(moved) - expected).cwiseAbs().maxCoeff(), 1e-12);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Mean value coordinates.

TEST(MeanValue, FastEqualsReferenceAndReproducesLinearFunctions) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.6, 1.6);
  for (const Cage& c : {Cube(), StarPrism(), Torus()}) {
    const RefinedCage r = RefineCage(c, 1);
    const MeanValueMesh mesh = MakeMeanValueMesh(r.points, r.triangles);
    MeanValueScratch scratch;
    std::vector<double> fast(static_cast<std::size_t>(r.point_count())), ref(fast.size());
    for (int n = 0; n < 200; ++n) {
      Eigen::Vector3d x(u(rng), u(rng), u(rng));
      if (c.mesh.vertex_count() == 32) x *= 1.5;  // the torus is larger
      const MeanValuePoint a = MeanValueCoordinates(mesh, x, fast, scratch);
      const MeanValuePoint b = MeanValueCoordinatesReference(r.points, r.triangles, x, ref);
      ASSERT_TRUE(a.finite && b.finite);
      EXPECT_NEAR(a.winding, b.winding, 1e-9);
      EXPECT_NEAR(std::abs(a.winding), std::round(std::abs(a.winding)), 1e-6);
      double err = 0, sum = 0;
      Eigen::Vector3d rep = Eigen::Vector3d::Zero();
      for (std::size_t k = 0; k < fast.size(); ++k) {
        err = std::max(err, std::abs(fast[k] - ref[k]));
        sum += fast[k];
        rep += fast[k] * r.points.row(static_cast<Eigen::Index>(k)).transpose();
      }
      EXPECT_LT(err, 1e-10) << x.transpose();
      EXPECT_NEAR(sum, 1.0, 1e-12);
      EXPECT_LT((rep - x).norm(), 1e-9) << x.transpose();  // linear precision (inside and outside)
      if (std::abs(a.winding) > 0.5) {
        double wmin = 0;
        for (double w : fast) wmin = std::min(wmin, w);
        if (c.mesh.vertex_count() == 8) {
          EXPECT_GE(wmin, -1e-12);  // positive inside a convex cage
        }
      }
    }
  }
}

TEST(MeanValue, PointsOnVerticesFacesAndNearFacesAreFiniteAndExact) {
  const RefinedCage r = RefineCage(Cube(), 1);
  const MeanValueMesh mesh = MakeMeanValueMesh(r.points, r.triangles);
  MeanValueScratch scratch;
  std::vector<double> w(static_cast<std::size_t>(r.point_count())), ref(w.size());
  auto value = [&](const std::vector<double>& b) {
    Eigen::Vector3d v = Eigen::Vector3d::Zero();
    for (std::size_t k = 0; k < b.size(); ++k) v += b[k] * r.points.row(static_cast<Eigen::Index>(k)).transpose();
    return v;
  };
  // On every vertex: that vertex's weight is 1.
  for (Eigen::Index j = 0; j < r.points.rows(); ++j) {
    const MeanValuePoint p = MeanValueCoordinates(mesh, r.points.row(j).transpose(), w, scratch);
    EXPECT_TRUE(p.on_surface && p.finite);
    EXPECT_EQ(w[static_cast<std::size_t>(j)], 1.0);
  }
  // On triangles (centroids, edge midpoints) and 1e-9..1e-3 off them, both sides.
  for (std::size_t t = 0; t < r.triangles.size(); t += 5) {
    const Eigen::Vector3i& tri = r.triangles[t];
    const Eigen::Vector3d a = r.points.row(tri[0]), b = r.points.row(tri[1]), c = r.points.row(tri[2]);
    const Eigen::Vector3d n = (b - a).cross(c - a).normalized();
    for (const Eigen::Vector3d& on : {Eigen::Vector3d((a + b + c) / 3), Eigen::Vector3d((a + b) / 2),
                                      Eigen::Vector3d(0.6 * a + 0.3 * b + 0.1 * c)}) {
      MeanValuePoint p = MeanValueCoordinates(mesh, on, w, scratch);
      EXPECT_TRUE(p.on_surface && p.finite);
      EXPECT_LT((value(w) - on).norm(), 1e-12);
      for (double off : {1e-9, -1e-9, 1e-6, -1e-6, 1e-5, -1e-5, 1e-3, -1e-3}) {
        const Eigen::Vector3d x = on + off * n;
        p = MeanValueCoordinates(mesh, x, w, scratch);
        ASSERT_TRUE(p.finite) << off;
        for (double v : w) ASSERT_TRUE(std::isfinite(v));
        if (std::abs(off) < 1e-6 * mesh.scale) {  // snapped: the surface value of its closest point
          EXPECT_TRUE(p.on_surface);
          EXPECT_LE((value(w) - x).norm(), std::abs(off) + 1e-15) << off;  // no farther than `on`
        } else {
          EXPECT_FALSE(p.on_surface);
          EXPECT_LT((value(w) - x).norm(), 1e-9) << off;
        }
        // Figure 4's √(1 − c²) loses ~1e-16/δ² near a face: the reference is checked farther out.
        if (std::abs(off) >= 1e-3) {
          MeanValueCoordinatesReference(r.points, r.triangles, x, ref);
          EXPECT_LT((value(ref) - x).norm(), 1e-8) << off;
        }
      }
    }
  }
  // In the plane of a face, outside it (the triangles of that face are skipped): exact, finite.
  for (const Eigen::Vector3d& x : {Eigen::Vector3d(2.5, 0.1, 0.0), Eigen::Vector3d(0.2, 3.0, -0.3)}) {
    const MeanValuePoint p = MeanValueCoordinates(mesh, x, w, scratch);
    ASSERT_TRUE(p.finite);
    EXPECT_LT((value(w) - x).norm(), 1e-9);
    EXPECT_NEAR(p.winding, 0.0, 1e-9);
  }
}

// ---------------------------------------------------------------------------------------------
// The bind and the runtime.

std::vector<Vec3f> RandomPoints(std::size_t n, float lo, float hi, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<Vec3f> p(n);
  // Three statements, not Vec3f(u(rng), u(rng), u(rng)): the order a call's arguments are
  // evaluated in is unspecified (g++ goes right to left, clang left to right), so the points, and
  // which of them fall inside the torus, would depend on the compiler.
  for (auto& x : p) {
    const float a = u(rng), b = u(rng), c = u(rng);
    x = Vec3f(a, b, c);
  }
  return p;
}

std::vector<Vec3f> Apply(const CageTable& t, const std::vector<Vec3f>& cage_points, TaskRunner& runner) {
  std::vector<Vec3f> out(t.point_count());
  EXPECT_TRUE(RunParallel(CageJob{&t, cage_points, out, 0}, runner, 7));
  return out;
}

std::vector<Vec3f> CagePoints(const RefinedCage& r, const Eigen::Matrix3d& A, const Eigen::Vector3d& t) {
  std::vector<Vec3f> p(static_cast<std::size_t>(r.coarse_count));
  for (std::size_t k = 0; k < p.size(); ++k)
    p[k] = (A * r.coarse_points.row(static_cast<Eigen::Index>(k)).transpose() + t).cast<float>();
  return p;
}

TEST(CageBind, UndeformedIsIdentityAndAffineMapsAreReproduced) {
  SerialRunner serial;
  Eigen::Matrix3d A;
  A << 0.9, 0.4, 0.0, -0.2, 1.3, 0.1, 0.3, 0.0, 0.7;
  const Eigen::Vector3d t(0.3, -0.2, 0.5);
  for (const Cage& c : {Cube(), StarPrism(), Torus()}) {
    const RefinedCage r = RefineCage(c, 2);
    const double size = (r.points.colwise().maxCoeff() - r.points.colwise().minCoeff()).norm();
    CageBindOptions o;
    o.outside = CageOutside::kAll;  // affine reproduction holds outside too
    std::vector<Vec3f> pts = RandomPoints(150, -2.5f, 2.5f, 3);
    // One point surely inside each cage: the centre of the cube and the prism, the middle of the
    // torus's tube.
    pts.push_back(Vec3f(0.f, 0.f, 0.f));
    pts.push_back(Vec3f(1.5f, 0.f, 0.f));
    CageBindSummary s;
    const CageTable table = BindCage(r, pts, o, serial, &s);
    EXPECT_EQ(s.degenerate, 0u);
    EXPECT_GT(s.inside, 0u);
    // W·P = r (the identity through the weights, not only through the displacement form).
    for (std::size_t i = 0; i < pts.size(); ++i) {
      Eigen::Vector3d x = Eigen::Vector3d::Zero();
      for (std::size_t k = 0; k < table.cage_point_count(); ++k)
        x += table.Weight(i, k) * r.coarse_points.row(static_cast<Eigen::Index>(k)).transpose();
      EXPECT_LT((x - pts[i].cast<double>()).norm(), 1e-5 * size) << i;
    }
    const auto same = Apply(table, CagePoints(r, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()), serial);
    for (std::size_t i = 0; i < pts.size(); ++i) EXPECT_LT((same[i] - pts[i]).norm(), 1e-5 * size);
    const auto moved = Apply(table, CagePoints(r, A, t), serial);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3d expected = A * pts[i].cast<double>() + t;
      EXPECT_LT((moved[i].cast<double>() - expected).norm(), 1e-5 * size) << i;
    }
  }
}

TEST(CageBind, FastApplyEqualsReferenceForAnyThreadsAndSplits) {
  const Cage cage = StarPrism();
  const RefinedCage r = RefineCage(cage, 2);
  const std::vector<Vec3f> pts = RandomPoints(300, -1.3f, 1.3f, 11);
  SerialRunner serial;
  CageBindOptions o;
  o.csr_fill = 0.0;  // dense
  o.tolerance = 0.0;  // the exact table
  CageBindSummary s;
  const CageTable table = BindCage(r, pts, o, serial, &s);
  EXPECT_TRUE(table.dense);
  EXPECT_GT(s.inside, 10u);
  EXPECT_GT(s.outside, 10u);
  // A non-affine deformation: every cage vertex pushed along its own random direction.
  std::mt19937 rng(5);
  std::normal_distribution<double> g(0.0, 0.15);
  Points3d moved = r.coarse_points;
  for (Eigen::Index k = 0; k < moved.rows(); ++k) moved.row(k) += Eigen::RowVector3d(g(rng), g(rng), g(rng));
  std::vector<Vec3f> cage_points(static_cast<std::size_t>(moved.rows()));
  for (std::size_t k = 0; k < cage_points.size(); ++k) cage_points[k] = moved.row(static_cast<Eigen::Index>(k)).transpose().cast<float>();
  const auto fast = Apply(table, cage_points, serial);
  // Reference: textbook MVC on the refined rest cage, applied to the refined deformed cage, double.
  const Points3d q = r.Refine(moved);
  std::vector<double> b(static_cast<std::size_t>(r.point_count()));
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const MeanValuePoint p = MeanValueCoordinatesReference(r.points, r.triangles, pts[i].cast<double>(), b);
    Eigen::Vector3d x = pts[i].cast<double>();
    if (p.on_surface || std::abs(p.winding) > 0.5) {
      x.setZero();
      for (std::size_t k = 0; k < b.size(); ++k) x += b[k] * q.row(static_cast<Eigen::Index>(k)).transpose();
    }
    EXPECT_LT((fast[i].cast<double>() - x).norm(), 1e-5) << i;
  }
  // Bit-for-bit the same for 1, 2, 3 threads, any grain, and hand-made slices.
  for (int threads : {1, 2, 3}) {
    ThreadPool pool(threads);
    const auto again = Apply(table, cage_points, pool);
    EXPECT_EQ(std::memcmp(again.data(), fast.data(), fast.size() * sizeof(Vec3f)), 0) << threads;
    const CageTable bound2 = BindCage(r, pts, o, pool);
    EXPECT_EQ(bound2.weights, table.weights) << threads;  // the bind is deterministic too
  }
  std::vector<Vec3f> sliced(pts.size());
  const CageJob whole{&table, cage_points, sliced, 0};
  for (auto [b0, e0] : {std::pair<std::size_t, std::size_t>{0, 1}, {1, 100}, {100, 101}, {101, 300}})
    ASSERT_TRUE(whole.Slice(b0, e0).Run());
  EXPECT_EQ(std::memcmp(sliced.data(), fast.data(), fast.size() * sizeof(Vec3f)), 0);
  // The dense rows' builds (AVX-512, AVX2, portable) give the same bits, for any slice (ranges
  // that start and end inside a block of 4 rows, a vector of 16 or 8 rows, or the last blocks)
  // and into a strided output.
  for (CageKernel kernel : {CageKernel::kAuto, CageKernel::kAvx2, CageKernel::kPortable}) {
    std::vector<Vec3f> built(pts.size(), Vec3f::Constant(-7.0f));
    CageJob job{&table, cage_points, built, 0};
    job.kernel = kernel;
    for (auto [b0, e0] : {std::pair<std::size_t, std::size_t>{0, 3}, {3, 37}, {37, 64}, {64, 203}, {203, 300}})
      ASSERT_TRUE(job.Slice(b0, e0).Run());
    EXPECT_EQ(std::memcmp(built.data(), fast.data(), fast.size() * sizeof(Vec3f)), 0) << static_cast<int>(kernel);
    std::vector<float> interleaved(pts.size() * 5, -7.0f);
    CageJob strided{&table, cage_points, StridedSpan<Vec3f>(reinterpret_cast<Vec3f*>(interleaved.data() + 1), pts.size(), 5 * sizeof(float)), 0};
    strided.kernel = kernel;
    ASSERT_TRUE(strided.Run());
    for (std::size_t i = 0; i < pts.size(); ++i) {
      EXPECT_EQ(std::memcmp(&interleaved[5 * i + 1], fast[i].data(), sizeof(Vec3f)), 0) << i;
      EXPECT_EQ(interleaved[5 * i], -7.0f);
      EXPECT_EQ(interleaved[5 * i + 4], -7.0f);
    }
  }
  // CSR and dense layouts give the same bits.
  o.csr_fill = 1.0;
  const CageTable csr = BindCage(r, pts, o, serial);
  EXPECT_FALSE(csr.dense);
  EXPECT_LT(csr.nonzeros(), table.nonzeros());  // the outside rows are empty
  const auto from_csr = Apply(csr, cage_points, serial);
  EXPECT_EQ(std::memcmp(from_csr.data(), fast.data(), fast.size() * sizeof(Vec3f)), 0);
}

TEST(CageBind, PointsOnTheRefinedSurfaceFollowItExactly) {
  const RefinedCage r = RefineCage(Torus(), 2);
  std::vector<Vec3f> pts;
  std::vector<Eigen::Vector4d> where;  // triangle, barycentric a, b, c
  for (std::size_t t = 0; t < r.triangles.size(); t += 3) {
    const Eigen::Vector3i& tri = r.triangles[t];
    for (const Eigen::Vector3d& bc : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(1.0 / 3, 1.0 / 3, 1.0 / 3),
                                      Eigen::Vector3d(0.5, 0.5, 0), Eigen::Vector3d(0.2, 0.1, 0.7)}) {
      const Eigen::Vector3d x = bc[0] * r.points.row(tri[0]) + bc[1] * r.points.row(tri[1]) + bc[2] * r.points.row(tri[2]);
      pts.push_back(x.cast<float>());
      where.emplace_back(static_cast<double>(t), bc[0], bc[1], bc[2]);
    }
  }
  SerialRunner serial;
  CageBindSummary s;
  const CageTable table = BindCage(r, pts, CageBindOptions{}, serial, &s);
  EXPECT_EQ(s.on_surface + s.inside, pts.size());  // float rounding may put a few just inside
  Points3d moved = r.coarse_points;
  for (Eigen::Index k = 0; k < moved.rows(); ++k) moved(k, 2) += 0.3 * std::sin(3.0 * k);
  std::vector<Vec3f> cp(static_cast<std::size_t>(moved.rows()));
  for (std::size_t k = 0; k < cp.size(); ++k) cp[k] = moved.row(static_cast<Eigen::Index>(k)).transpose().cast<float>();
  const auto out = Apply(table, cp, serial);
  const Points3d q = r.Refine(moved);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const Eigen::Vector3i& tri = r.triangles[static_cast<std::size_t>(where[i][0])];
    const Eigen::Vector3d expected = where[i][1] * q.row(tri[0]) + where[i][2] * q.row(tri[1]) + where[i][3] * q.row(tri[2]);
    EXPECT_LT((out[i].cast<double>() - expected).norm(), 2e-5) << i;
  }
}

TEST(CageBind, DeformationIsContinuousAndSmoothInside) {
  const RefinedCage r = RefineCage(Cube(), 2);
  // A line through the interior, step h; a non-affine deformation (one corner pulled out).
  const double h = 1e-3;
  std::vector<Vec3f> pts;
  for (int i = 0; i <= 1000; ++i) pts.push_back(Vec3f(-0.5f + static_cast<float>(i * h), 0.1f + 0.2f * static_cast<float>(i * h), -0.2f));
  SerialRunner serial;
  const CageTable table = BindCage(r, pts, CageBindOptions{}, serial);
  auto cp = CagePoints(r, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  cp[7] += Vec3f(0.6f, 0.4f, 0.5f);
  const auto out = Apply(table, cp, serial);
  double max_first = 0, max_second = 0;
  for (std::size_t i = 1; i + 1 < out.size(); ++i) {
    max_first = std::max(max_first, static_cast<double>((out[i + 1] - out[i]).norm()) / h);
    max_second = std::max(max_second, static_cast<double>((out[i + 1] - 2 * out[i] + out[i - 1]).norm()) / (h * h));
  }
  EXPECT_LT(max_first, 3.0);  // |dx/ds| stays near the line's own speed (≈ 1.02): no jumps
  // A kink of slope change k would show as k/h = 1000·k; float rounding adds ~1e-7/h² = 0.1.
  EXPECT_LT(max_second, 5.0);
}

TEST(CageBind, OutsidePoliciesKeepAllFalloff) {
  Cage c = Cube();  // fully sharp, so the refined surface is the cube and distances are by hand
  for (std::int32_t f = 0; f < 6; ++f) {
    const auto face = c.mesh.face(f);
    for (std::size_t i = 0; i < 4; ++i) c.creases.push_back({face[i], face[(i + 1) % 4], 10.0f});
  }
  const RefinedCage r = RefineCage(c, 1);
  const std::vector<Vec3f> pts = {Vec3f(0.2f, 0.1f, 0.0f), Vec3f(1.5f, 0.0f, 0.0f), Vec3f(0.0f, 2.25f, 0.0f),
                                  Vec3f(3.0f, 0.0f, 0.0f)};
  const Eigen::Vector3d t(0.4, -0.2, 0.1);
  SerialRunner serial;
  const auto cp = CagePoints(r, Eigen::Matrix3d::Identity(), t);
  CageBindOptions o;
  auto moved = Apply(BindCage(r, pts, o, serial), cp, serial);
  EXPECT_LT((moved[0].cast<double>() - (pts[0].cast<double>() + t)).norm(), 1e-6);
  for (int i = 1; i < 4; ++i) EXPECT_EQ(moved[static_cast<std::size_t>(i)], pts[static_cast<std::size_t>(i)]);
  o.outside = CageOutside::kAll;
  moved = Apply(BindCage(r, pts, o, serial), cp, serial);
  for (int i = 0; i < 4; ++i)
    EXPECT_LT((moved[static_cast<std::size_t>(i)].cast<double>() - (pts[static_cast<std::size_t>(i)].cast<double>() + t)).norm(), 1e-5);
  o.outside = CageOutside::kFalloff;
  o.falloff = 1.0;
  CageBindSummary s;
  moved = Apply(BindCage(r, pts, o, serial, &s), cp, serial);
  EXPECT_EQ(s.outside, 3u);
  EXPECT_EQ(s.outside_moved, 1u);
  // d = 0.5: φ = 0.5² (1 + 1) = 0.5; d = 1.25, 2: beyond the falloff.
  EXPECT_LT((moved[1].cast<double>() - (pts[1].cast<double>() + 0.5 * t)).norm(), 1e-6);
  EXPECT_EQ(moved[2], pts[2]);
  EXPECT_EQ(moved[3], pts[3]);
  CageBindOptions bad;
  bad.outside = CageOutside::kFalloff;
  EXPECT_FALSE(bad.IsValid(nullptr));
}

TEST(CageBind, TorusHoleIsOutsideAndTubeIsInside) {
  const RefinedCage r = RefineCage(Torus(), 2);
  const std::vector<Vec3f> pts = {Vec3f(0, 0, 0), Vec3f(1.5f, 0, 0), Vec3f(0, -1.5f, 0.1f), Vec3f(0, 0, 2)};
  SerialRunner serial;
  CageBindSummary s;
  const CageTable table = BindCage(r, pts, CageBindOptions{}, serial, &s);
  EXPECT_EQ(s.inside, 2u);
  EXPECT_EQ(s.outside, 2u);
  const auto out = Apply(table, CagePoints(r, 2.0 * Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()), serial);
  EXPECT_EQ(out[0], pts[0]);
  EXPECT_LT((out[1] - 2.0f * pts[1]).norm(), 1e-5f);
  EXPECT_LT((out[2] - 2.0f * pts[2]).norm(), 1e-5f);
  EXPECT_EQ(out[3], pts[3]);
}

TEST(CageBind, PruningStaysWithinItsBound) {
  const RefinedCage r = RefineCage(StarPrism(), 1);
  const std::vector<Vec3f> pts = RandomPoints(200, -0.6f, 0.6f, 9);
  SerialRunner serial;
  CageBindOptions o;
  const CageTable full = BindCage(r, pts, o, serial);
  o.prune = 0.05;
  CageBindSummary s;
  const CageTable pruned = BindCage(r, pts, o, serial, &s);
  EXPECT_LT(s.nonzeros, full.nonzeros());
  EXPECT_GT(s.prune_l1_max, 0.0);
  std::mt19937 rng(2);
  std::normal_distribution<float> g(0.0f, 0.2f);
  auto cp = CagePoints(r, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  Vec3f mean = Vec3f::Zero();
  std::vector<Vec3f> disp(cp.size());
  for (std::size_t k = 0; k < cp.size(); ++k) {
    disp[k] = Vec3f(g(rng), g(rng), g(rng)) + Vec3f(1, 2, 3);
    cp[k] += disp[k];
    mean += disp[k] / static_cast<float>(cp.size());
  }
  double spread = 0;
  for (const Vec3f& d : disp) spread = std::max(spread, static_cast<double>((d - mean).norm()));
  const auto a = Apply(full, cp, serial), b = Apply(pruned, cp, serial);
  double worst = 0;
  for (std::size_t i = 0; i < a.size(); ++i) worst = std::max(worst, static_cast<double>((a[i] - b[i]).norm()));
  EXPECT_GT(worst, 0.0);
  EXPECT_LE(worst, s.prune_l1_max * spread + 1e-5);
}

// ---------------------------------------------------------------------------------------------
// The compressed layout.

// The arm's cage of assets/arm_cage.obj (an 8-sided prism, radius 0.18, z from −0.1 to 1.1, 24
// rings, fan caps with infinitely sharp rims): 194 points.
Cage ArmLikeCage() {
  std::vector<Eigen::Vector3f> p;
  std::vector<std::vector<std::int32_t>> f;
  const int around = 8, rings = 24;
  for (int j = 0; j < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const float a = 2.0f * std::numbers::pi_v<float> * (static_cast<float>(i) + 0.5f) / around;
      p.emplace_back(0.18f * std::cos(a), 0.18f * std::sin(a), -0.1f + 1.2f * static_cast<float>(j) / (rings - 1));
    }
  p.emplace_back(0.0f, 0.0f, -0.1f);
  p.emplace_back(0.0f, 0.0f, 1.1f);
  const int bottom = around * rings, top = bottom + 1;
  for (int j = 0; j + 1 < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const int i1 = (i + 1) % around;
      f.push_back({j * around + i, j * around + i1, (j + 1) * around + i1, (j + 1) * around + i});
    }
  for (int i = 0; i < around; ++i) {
    const int i1 = (i + 1) % around;
    f.push_back({bottom, i1, i});
    f.push_back({top, (rings - 1) * around + i, (rings - 1) * around + i1});
  }
  Cage c = MakeCage(p, f);
  for (int i = 0; i < around; ++i) {
    c.creases.push_back({i, (i + 1) % around, 10.0f});
    c.creases.push_back({(rings - 1) * around + i, (rings - 1) * around + (i + 1) % around, 10.0f});
  }
  return c;
}

// Points on an arm's skin (radius 0.1, z in [0.05, 0.95]) ring by ring, like a mesh's vertices,
// a few of them inside it.
std::vector<Vec3f> ArmSkin(int around, int rings) {
  std::vector<Vec3f> p;
  for (int j = 0; j < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const float a = 2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / around;
      const float radius = i % 7 == 3 ? 0.05f : 0.1f;
      p.emplace_back(radius * std::cos(a), radius * std::sin(a), 0.05f + 0.9f * static_cast<float>(j) / (rings - 1));
    }
  return p;
}

// Cage points bent: above z = 0.5 turned about the x axis through (0, −0.6, 0.5), by up to 60°.
std::vector<Vec3f> BentArmCage(const RefinedCage& r) {
  std::vector<Vec3f> p(static_cast<std::size_t>(r.coarse_count));
  for (std::size_t k = 0; k < p.size(); ++k) {
    const Eigen::Vector3d x = r.coarse_points.row(static_cast<Eigen::Index>(k)).transpose();
    const double a = std::max(0.0, x.z() - 0.5) * 2.0;  // up to 1.2 rad
    const Eigen::Vector3d c(0.0, -0.6, 0.5);
    const Eigen::Vector3d y = c + Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()) * (x - c);
    p[k] = y.cast<float>();
  }
  return p;
}

double CageSize(const RefinedCage& r) { return (r.points.colwise().maxCoeff() - r.points.colwise().minCoeff()).norm(); }

TEST(CageCompressed, WithinItsBudgetOfTheExactTable) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const std::vector<Vec3f> pts = ArmSkin(32, 24);  // 768 points: 3 regions
  ThreadPool pool(2);
  CageBindOptions exact_options;
  exact_options.tolerance = 0.0;
  const CageTable exact = BindCage(r, pts, exact_options, pool);
  CageBindOptions o;  // the default budget
  ASSERT_EQ(o.tolerance, 1e-4);
  CageBindSummary s;
  const CageTable c = BindCage(r, pts, o, pool, &s);
  std::string why;
  ASSERT_TRUE(c.IsValid(&why)) << why;
  ASSERT_TRUE(c.compressed());
  EXPECT_TRUE(s.compressed);
  EXPECT_EQ(s.regions, 3u);
  EXPECT_GT(s.regions_low_rank, 0u);
  EXPECT_LT(c.bytes(), exact.bytes()) << s.inside << " inside, " << s.outside << " outside, ranks "
                                            << ::testing::PrintToString(c.region_rank);  // the point of it
  EXPECT_GT(s.weight_error_l1_max, 0.0);
  EXPECT_LE(s.weight_error_l1_max, o.tolerance);
  EXPECT_NEAR(s.cage_size, CageSize(r), 1e-12);
  // Row by row: ‖w' − w‖₁ within the budget (Weight rounds each to float: #C half-ulps more),
  // and the affine moments kept.
  const std::size_t C = c.cage_point_count();
  double worst_l1 = 0.0;
  std::vector<double> row(C);
  EXPECT_GT(s.regions_quantized, 0u);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    double l1 = 0.0, sum_c = 0.0, sum_e = 0.0;
    Eigen::Vector3d m_c = Eigen::Vector3d::Zero(), m_e = Eigen::Vector3d::Zero();
    c.RowWeights(i, row);
    for (std::size_t k = 0; k < C; ++k) {
      const double wc = row[k], we = exact.Weight(i, k);
      if (k == i % C) {
        EXPECT_NEAR(c.Weight(i, k), wc, 1e-7) << i;  // Weight: the same, rounded to float
      }
      const Eigen::Vector3d P = r.coarse_points.row(static_cast<Eigen::Index>(k)).transpose();
      l1 += std::abs(wc - we);
      sum_c += wc;
      sum_e += we;
      m_c += wc * P;
      m_e += we * P;
    }
    worst_l1 = std::max(worst_l1, l1);
    EXPECT_NEAR(sum_c, sum_e, 1e-6) << i;
    EXPECT_LT((m_c - m_e).norm(), 1e-6) << i;
  }
  EXPECT_LE(worst_l1, o.tolerance + 1e-6);
  EXPECT_GT(worst_l1, 1e-7);  // it is an approximation, not the exact table
  // Applied to a bend of up to 69° (cage points moving up to half the cage's size): within the
  // stated bound ‖w' − w‖₁ · max_k ‖D_k − a(P_k)‖ (here a = 0) and within the budget · size.
  const std::vector<Vec3f> bent = BentArmCage(r);
  double spread = 0.0;
  for (std::size_t k = 0; k < C; ++k) spread = std::max(spread, static_cast<double>((bent[k] - c.rest_cage_points[k]).norm()));
  ASSERT_GT(spread, 0.3 * s.cage_size);
  ASSERT_LT(spread, s.cage_size);
  const auto a = Apply(exact, bent, pool), b = Apply(c, bent, pool);
  double worst = 0.0;
  for (std::size_t i = 0; i < pts.size(); ++i) worst = std::max(worst, static_cast<double>((a[i] - b[i]).norm()));
  EXPECT_GT(worst, 0.0);
  EXPECT_LE(worst, s.weight_error_l1_max * spread + 1e-6 * s.cage_size);
  EXPECT_LE(worst, o.tolerance * s.cage_size);
}

// The bind takes each region's leading eigenvectors from a subspace iteration (a block of 48,
// two products): its ranks are those the exact eigenvectors need (computed here with the full
// eigen-decomposition, in double), or one more where the floats' rounding asks for it.
TEST(CageCompressed, RanksAreThoseOfTheExactEigenvectors) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const std::vector<Vec3f> pts = ArmSkin(32, 24);  // 768 points: 3 regions
  SerialRunner serial;
  CageBindOptions exact_options;
  exact_options.tolerance = 0.0;
  const CageTable exact = BindCage(r, pts, exact_options, serial);
  CageBindSummary summary;
  CageBindOptions float_options;
  float_options.int16 = false;  // the ranks of the float encoding; the int16 one's are checked below
  const CageTable c = BindCage(r, pts, float_options, serial, &summary);
  ASSERT_TRUE(c.compressed());
  EXPECT_EQ(summary.regions_quantized, 0u);
  EXPECT_EQ(summary.regions_full_eigen, 0u) << ::testing::PrintToString(c.region_rank);  // within the block
  // The int16 encoding takes the float encoding's rank or up to 12 more (its rounding), the
  // first that meets the budget: on this arm a few more.
  CageBindSummary s16;
  const CageTable q = BindCage(r, pts, CageBindOptions{}, serial, &s16);
  EXPECT_GT(s16.regions_quantized, 0u);
  for (std::size_t j = 0; j < q.region_count(); ++j) {
    if (!q.region_quantized[j]) continue;
    EXPECT_GE(q.region_rank[j], c.region_rank[j]) << j;
    EXPECT_LE(q.region_rank[j], c.region_rank[j] + 4) << j << ": " << ::testing::PrintToString(q.region_rank) << " against "
                                                       << ::testing::PrintToString(c.region_rank);
  }
  const std::size_t C = c.cage_point_count();
  const Eigen::Index Ci = static_cast<Eigen::Index>(C);
  Eigen::MatrixXd A(Ci, 4);
  const Eigen::RowVector3d o = r.coarse_points.colwise().mean();
  for (Eigen::Index k = 0; k < Ci; ++k) {
    A(k, 0) = 1.0;
    A.block<1, 3>(k, 1) = r.coarse_points.row(k) - o;
  }
  const Eigen::MatrixXd F = (A.transpose() * A).ldlt().solve(A.transpose());
  std::size_t compared = 0;
  for (std::size_t j = 0; j < c.region_count(); ++j) {
    const std::size_t first = j * CageTable::kRegionRows, n = std::min(CageTable::kRegionRows, pts.size() - first);
    Eigen::MatrixXd W(static_cast<Eigen::Index>(n), Ci);
    for (std::size_t l = 0; l < n; ++l)
      for (std::size_t k = 0; k < C; ++k)
        W(static_cast<Eigen::Index>(l), static_cast<Eigen::Index>(k)) = exact.Weight(first + l, k);
    const Eigen::MatrixXd Wp = W - (W * A) * F;
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Wp.transpose() * Wp);
    Eigen::MatrixXd E = Wp;
    int rank = 0;
    while (E.rowwise().lpNorm<1>().maxCoeff() > CageBindOptions{}.tolerance) {
      const Eigen::VectorXd v = eig.eigenvectors().col(Ci - 1 - rank);
      E -= (Wp * v) * v.transpose();
      ++rank;
    }
    if (c.region_rank[j] < 0) continue;  // exact rows (fewer bytes)
    ++compared;
    EXPECT_GE(c.region_rank[j], rank) << j;
    EXPECT_LE(c.region_rank[j], rank + 1) << j;
  }
  EXPECT_GT(compared, 0u);
}

TEST(MeanValue, LanesEqualOnePointAtATime) {
  // MeanValueCoordinatesLanes against MeanValueCoordinates, point by point, on the arm's cage at
  // level 2: points inside and outside, eight to a call in every mix; points on a vertex, on a
  // face, and a hair off a face's plane are left to the one-point kernel (their bit is 0).
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const MeanValueMesh mesh = MakeMeanValueMesh(r.points, r.triangles);
  const std::size_t R = static_cast<std::size_t>(r.point_count());
  std::vector<Eigen::Vector3d> xs;
  for (const Vec3f& p : ArmSkin(12, 6)) xs.push_back(p.cast<double>());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.4, 1.4);
  for (int k = 0; k < 40; ++k) xs.emplace_back(0.3 * u(rng), 0.3 * u(rng), u(rng));  // some outside
  const std::size_t special = xs.size();
  const Eigen::Vector3d a = r.points.row(r.triangles[100][0]), b = r.points.row(r.triangles[100][1]),
                        c = r.points.row(r.triangles[100][2]);
  const Eigen::Vector3d normal = (b - a).cross(c - a).normalized();
  xs.push_back(a);                                                      // on a vertex
  xs.push_back((a + b + c) / 3.0);                                      // on a face
  xs.push_back((a + b + c) / 3.0 + 1e-9 * normal);                      // a hair off it
  xs.push_back(a + 2.0 * (b - a) + 1e-9 * normal);                      // in the face's plane, off the face
  while (xs.size() % kMeanValueLanes) xs.emplace_back(0.0, 0.0, 0.5);
  MeanValueScratch scratch;
  MeanValueLanesScratch lanes;
  std::vector<double> one(R);
  int computed = 0, left = 0;
  for (std::size_t g = 0; g < xs.size(); g += kMeanValueLanes) {
    MeanValuePoint out[kMeanValueLanes];
    const unsigned bits = MeanValueCoordinatesLanes(mesh, &xs[g], lanes, out);
    for (std::size_t l = 0; l < kMeanValueLanes; ++l) {
      const std::size_t i = g + l;
      if (i >= special && i < special + 4) {
        EXPECT_FALSE(bits >> l & 1u) << i;
      }
      if (!(bits >> l & 1u)) {
        ++left;
        continue;
      }
      ++computed;
      const MeanValuePoint p = MeanValueCoordinates(mesh, xs[i], one, scratch);
      ASSERT_FALSE(p.on_surface) << i;
      EXPECT_EQ(out[l].finite, p.finite) << i;
      EXPECT_FALSE(out[l].on_surface) << i;
      EXPECT_NEAR(out[l].winding, p.winding, 1e-9) << i;
      double worst = 0.0, l1 = 0.0, sum = 0.0;
      for (std::size_t k = 0; k < R; ++k) {
        worst = std::max(worst, std::abs(lanes.weights[kMeanValueLanes * k + l] - one[k]));
        l1 += std::abs(one[k]);
        sum += lanes.weights[kMeanValueLanes * k + l];
      }
      // Outside, the coordinates cancel (positive and negative triangles): rounding grows with it.
      EXPECT_LT(worst, (std::abs(p.winding) > 0.5 ? 1e-13 : 1e-11) * l1) << i;
      EXPECT_NEAR(sum, 1.0, 1e-12) << i;
    }
  }
  EXPECT_GT(computed, 100);
  EXPECT_GE(left, 4);
}

TEST(MeanValue, LaneBuildsGiveTheSameBits) {
  // The portable, AVX2 and AVX-512 builds of the lanes (those the CPU runs) on the same points:
  // inside, outside, and lanes left to the one-point kernel (on a vertex, a hair off a face), in
  // every position of the eight; the weights, the lanes computed and the winding numbers bit for
  // bit, then w = b·S of the weights.
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const MeanValueMesh mesh = MakeMeanValueMesh(r.points, r.triangles);
  const std::size_t R = static_cast<std::size_t>(r.point_count()), C = static_cast<std::size_t>(r.coarse_count);
  std::vector<Eigen::Vector3d> xs;
  for (const Vec3f& p : ArmSkin(8, 6)) xs.push_back(p.cast<double>());
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.4, 1.4);
  for (int k = 0; k < 24; ++k) xs.emplace_back(0.3 * u(rng), 0.3 * u(rng), u(rng));
  const Eigen::Vector3d a = r.points.row(r.triangles[40][0]), b = r.points.row(r.triangles[40][1]),
                        c = r.points.row(r.triangles[40][2]);
  for (int k = 0; k < 3; ++k) xs.insert(xs.begin() + 3 + 9 * k, k == 1 ? a : (a + b + c) / 3.0 + 1e-9 * (b - a).cross(c - a));
  while (xs.size() % kMeanValueLanes) xs.emplace_back(0.01, 0.0, 0.5);
  std::vector<MeanValueBuild> builds = {MeanValueBuild::kPortable};
  if (CpuHasAvx2Fma()) builds.push_back(MeanValueBuild::kAvx2);
  if (CpuHasAvx512()) builds.push_back(MeanValueBuild::kAvx512);
  std::printf("lane builds compared: %zu (%s)\n", builds.size(), CpuKernelName());
  // S by columns, as BindCage composes it.
  std::vector<std::int32_t> offsets(C + 1, 0), rows;
  std::vector<double> values;
  for (std::size_t k = 0; k < C; ++k) {
    for (std::size_t q = 0; q < R; ++q)
      for (std::int32_t n = r.stencil_offsets[q]; n < r.stencil_offsets[q + 1]; ++n)
        if (static_cast<std::size_t>(r.stencil_indices[static_cast<std::size_t>(n)]) == k) {
          rows.push_back(static_cast<std::int32_t>(q));
          values.push_back(r.stencil_weights[static_cast<std::size_t>(n)]);
        }
    offsets[k + 1] = static_cast<std::int32_t>(rows.size());
  }
  std::vector<double> w_storage(kMeanValueLanes * C + 8);
  double* w = w_storage.data() + ((64 - reinterpret_cast<std::uintptr_t>(w_storage.data()) % 64) % 64) / sizeof(double);
  int left = 0;
  for (std::size_t g = 0; g < xs.size(); g += kMeanValueLanes) {
    std::vector<double> first_b, first_w;
    unsigned first_bits = 0;
    std::vector<double> first_winding;
    for (MeanValueBuild build : builds) {
      MeanValueLanesScratch lanes;
      MeanValuePoint out[kMeanValueLanes];
      const unsigned bits = MeanValueCoordinatesLanes(mesh, &xs[g], lanes, out, build);
      std::vector<double> winding;
      for (int l = 0; l < kMeanValueLanes; ++l) {
        if (!(bits >> l & 1u)) {  // the one-point kernel's lane: no weights to compare
          for (std::size_t k = 0; k < R; ++k) lanes.weights[kMeanValueLanes * k + static_cast<std::size_t>(l)] = 0.0;
          continue;
        }
        winding.push_back(out[l].winding);
        EXPECT_TRUE(out[l].finite);
      }
      const std::vector<double> bw(lanes.weights, lanes.weights + kMeanValueLanes * R);
      ComposeLanes(C, offsets.data(), rows.data(), values.data(), lanes.weights, w, build);
      std::vector<double> ww(w, w + kMeanValueLanes * C);
      if (build == builds.front()) {
        first_b = bw;
        first_w = ww;
        first_bits = bits;
        first_winding = winding;
        left += kMeanValueLanes - std::popcount(bits);
        continue;
      }
      EXPECT_EQ(bits, first_bits) << g;
      EXPECT_EQ(winding, first_winding) << g;
      ASSERT_EQ(std::memcmp(bw.data(), first_b.data(), bw.size() * sizeof(double)), 0) << g << " " << static_cast<int>(build);
      EXPECT_EQ(std::memcmp(ww.data(), first_w.data(), ww.size() * sizeof(double)), 0) << g << " " << static_cast<int>(build);
    }
  }
  EXPECT_GE(left, 3);
}

TEST(CageBind, ExactTableEqualsTheTextbookBind) {
  // The bind's exact table (tolerance 0: four-lane coordinates, the one-point kernel near the
  // surface, w = b·S by columns) against the reference: the textbook coordinates of every point,
  // times the stencils, in double. Within 1e-6 per weight (the table stores floats).
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  std::vector<Vec3f> pts = ArmSkin(16, 8);
  // Points on the refined surface and a hair off it, which the one-point kernel binds.
  for (int t : {7, 900, 2001}) {
    const Eigen::Vector3d a = r.points.row(r.triangles[static_cast<std::size_t>(t)][0]),
                          b = r.points.row(r.triangles[static_cast<std::size_t>(t)][1]),
                          c = r.points.row(r.triangles[static_cast<std::size_t>(t)][2]);
    pts.push_back(((a + b + c) / 3.0).cast<float>());
    pts.push_back(a.cast<float>());
  }
  ThreadPool pool(2);
  CageBindOptions o;
  o.tolerance = 0.0;
  o.csr_fill = 0.0;
  o.outside = CageOutside::kAll;
  CageBindSummary s;
  const CageTable table = BindCage(r, pts, o, pool, &s);
  ASSERT_TRUE(table.dense);
  EXPECT_GE(s.on_surface, 6u);
  const std::size_t C = table.cage_point_count(), R = static_cast<std::size_t>(r.point_count());
  std::vector<double> b(R);
  double worst = 0.0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const MeanValuePoint p = MeanValueCoordinatesReference(r.points, r.triangles, pts[i].cast<double>(), b);
    ASSERT_TRUE(p.finite);
    std::vector<double> w(C, 0.0);
    for (std::size_t q = 0; q < R; ++q)
      for (std::int32_t n = r.stencil_offsets[q]; n < r.stencil_offsets[q + 1]; ++n)
        w[static_cast<std::size_t>(r.stencil_indices[static_cast<std::size_t>(n)])] +=
            b[q] * r.stencil_weights[static_cast<std::size_t>(n)];
    for (std::size_t k = 0; k < C; ++k) {
      worst = std::max(worst, std::abs(static_cast<double>(table.Weight(i, k)) - w[k]));
      ASSERT_NEAR(table.Weight(i, k), w[k], 1e-6) << i << " " << k;
    }
  }
  EXPECT_GT(worst, 0.0);
  ThreadPool one(1);
  EXPECT_EQ(BindCage(r, pts, o, one).weights, table.weights);  // 1 and 2 threads: the same bits
}

TEST(CageCompressed, UnmovedIsIdentityAndAffineMapsStayExact) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const std::vector<Vec3f> pts = ArmSkin(32, 16);  // 512 points
  SerialRunner serial;
  CageBindOptions o;
  o.tolerance = 1e-2;  // a coarse budget: what stays exact does not come from it
  CageBindSummary s;
  const CageTable c = BindCage(r, pts, o, serial, &s);
  ASSERT_TRUE(c.compressed());
  ASSERT_GT(s.regions_low_rank, 0u);
  ASSERT_GT(s.regions_quantized, 0u);  // the int16 encoding (α derived, V̂ rounded)
  EXPECT_GT(s.weight_error_l1_max, 1e-3);
  // Unmoved: the rest points bit for bit.
  const auto same = Apply(c, c.rest_cage_points, serial);
  EXPECT_EQ(std::memcmp(same.data(), pts.data(), pts.size() * sizeof(Vec3f)), 0);
  // A translation and a general affine map of the cage: the same map of the points, to float
  // rounding (≪ the budget's 1e-2 of the cage's size).
  Eigen::Matrix3d A;
  A << 0.9, 0.4, 0.0, -0.2, 1.3, 0.1, 0.3, 0.0, 0.7;
  const Eigen::Vector3d t(0.3, -0.2, 0.5);
  const auto shifted = Apply(c, CagePoints(r, Eigen::Matrix3d::Identity(), t), serial);
  const auto mapped = Apply(c, CagePoints(r, A, t), serial);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    EXPECT_LT((shifted[i].cast<double>() - (pts[i].cast<double>() + t)).norm(), 2e-6 * s.cage_size) << i;
    EXPECT_LT((mapped[i].cast<double>() - (A * pts[i].cast<double>() + t)).norm(), 1e-5 * s.cage_size) << i;
  }
}

TEST(CageCompressed, DeterministicForAnyThreadCountAndSplit) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const std::vector<Vec3f> pts = ArmSkin(30, 20);  // 600 points: the last region has 88
  SerialRunner serial;
  CageBindSummary s;
  const CageTable c = BindCage(r, pts, CageBindOptions{}, serial, &s);
  ASSERT_TRUE(c.compressed());
  ASSERT_EQ(s.regions_quantized, 3u);
  const std::vector<Vec3f> bent = BentArmCage(r);
  std::vector<Vec3f> whole(pts.size());
  ASSERT_TRUE((CageJob{&c, bent, whole, 0}.Run()));
  for (int threads : {1, 2, 3}) {
    ThreadPool pool(threads);
    const CageTable again = BindCage(r, pts, CageBindOptions{}, pool);
    EXPECT_EQ(again.weights, c.weights) << threads;
    EXPECT_EQ(again.region_rank, c.region_rank) << threads;
    EXPECT_EQ(again.region_offsets, c.region_offsets) << threads;
    EXPECT_EQ(again.quantized, c.quantized) << threads;
    EXPECT_EQ(again.region_quantized, c.region_quantized) << threads;
    const auto out = Apply(c, bent, pool);
    EXPECT_EQ(std::memcmp(out.data(), whole.data(), whole.size() * sizeof(Vec3f)), 0) << threads;
  }
  // Slices that cut lane blocks and regions.
  std::vector<Vec3f> sliced(pts.size());
  const CageJob job{&c, bent, sliced, 0};
  for (auto [b0, e0] : {std::pair<std::size_t, std::size_t>{0, 3}, {3, 255}, {255, 257}, {257, 513}, {513, 600}})
    ASSERT_TRUE(job.Slice(b0, e0).Run());
  EXPECT_EQ(std::memcmp(sliced.data(), whole.data(), whole.size() * sizeof(Vec3f)), 0);
}

// The compressed layout's two kernels (CageKernel): each within float rounding of the table's
// formula evaluated in double, G = [F·D; Vᵀ·D] and x_i = r_i + c_i·G, by the bound the header
// states; the AVX2 build bit for bit the same through a strided output and any slice.
TEST(CageCompressed, FastKernelEqualsReferenceWithinRounding) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const std::vector<Vec3f> pts = ArmSkin(31, 23);  // 713 points: 3 regions, the last of 201 rows
  SerialRunner serial;
  CageBindOptions float_options;
  float_options.int16 = false;
  const CageTable c = BindCage(r, pts, float_options, serial);
  ASSERT_TRUE(c.compressed());
  std::size_t low_rank = 0;
  for (int rank : c.region_rank) low_rank += rank >= 0;
  ASSERT_GT(low_rank, 0u);
  // The bend, plus a non-affine jitter of every cage point.
  std::vector<Vec3f> moved = BentArmCage(r);
  std::mt19937 rng(9);
  std::normal_distribution<float> jitter(0.0f, 0.02f);
  for (Vec3f& p : moved) p += Vec3f(jitter(rng), jitter(rng), jitter(rng));
  const std::size_t B = pts.size(), C = c.cage_point_count();
  std::vector<Vec3f> fast(B), ref(B);
  ASSERT_TRUE((CageJob{&c, moved, fast, 0}.Run()));
  CageJob reference{&c, moved, ref, 0};
  reference.kernel = CageKernel::kPortable;
  ASSERT_TRUE(reference.Run());
  std::vector<Eigen::Vector3d> D(C);
  for (std::size_t k = 0; k < C; ++k) D[k] = (moved[k] - c.rest_cage_points[k]).cast<double>();
  const double u = std::ldexp(1.0, -22);
  std::size_t differ = 0;
  double worst = 0.0, worst_bound = 0.0;
  for (std::size_t j = 0; j < c.region_count(); ++j) {
    const int rank = c.region_rank[j];
    const std::size_t first = j * CageTable::kRegionRows, rows = std::min(CageTable::kRegionRows, B - first);
    if (rank < 0) {  // exact rows: one kernel
      for (std::size_t l = 0; l < rows; ++l) EXPECT_EQ(fast[first + l], ref[first + l]);
      continue;
    }
    const std::size_t R = static_cast<std::size_t>(rank), Q = R + 4;
    const float* w = c.weights.data() + c.region_offsets[j];
    // Row q of [F; Vᵀ] at cage point k; G and Σ_k |basis| |D| in double.
    auto basis = [&](std::size_t q, std::size_t k) {
      return static_cast<double>(q < 4 ? c.affine_fit[q * C + k] : w[k * R + q - 4]);
    };
    std::vector<Eigen::Vector3d> G(Q, Eigen::Vector3d::Zero()), Gabs(Q, Eigen::Vector3d::Zero());
    for (std::size_t q = 0; q < Q; ++q)
      for (std::size_t k = 0; k < C; ++k) {
        G[q] += basis(q, k) * D[k];
        Gabs[q] += std::abs(basis(q, k)) * D[k].cwiseAbs();
      }
    for (std::size_t l = 0; l < rows; ++l) {
      const float* coeff = w + C * R + (l / 8) * 8 * Q + l % 8;
      Eigen::Vector3d x = pts[first + l].cast<double>(), s1 = Eigen::Vector3d::Zero(), s2 = Eigen::Vector3d::Zero();
      for (std::size_t q = 0; q < Q; ++q) {
        const double cq = coeff[8 * q];
        x += cq * G[q];
        s1 += std::abs(cq) * G[q].cwiseAbs();
        s2 += std::abs(cq) * Gabs[q];
      }
      const Eigen::Vector3d bound =
          u * (static_cast<double>(C + 2) * s2 + static_cast<double>(Q + 2) * s1 + pts[first + l].cast<double>().cwiseAbs());
      const std::size_t i = first + l;
      EXPECT_TRUE(((fast[i].cast<double>() - x).cwiseAbs().array() <= bound.array()).all())
          << i << ": " << (fast[i].cast<double>() - x).transpose() << " bound " << bound.transpose();
      EXPECT_TRUE(((ref[i].cast<double>() - x).cwiseAbs().array() <= bound.array()).all()) << i;
      differ += fast[i] != ref[i];
      worst = std::max(worst, static_cast<double>((fast[i] - ref[i]).cwiseAbs().maxCoeff()));
      worst_bound = std::max(worst_bound, bound.maxCoeff());
    }
  }
  // The bound is the worst case; the two kernels meet far closer, within 1e-6 of the cage's size
  // (a rank left out of the sum is 5e-6 away here).
  EXPECT_LT(worst_bound, 1e-3);
  EXPECT_LE(worst, 1e-6 * CageSize(r));
  // Two builds on an AVX2 machine (fused multiply-adds round differently), one otherwise.
  if (CpuHasAvx2Fma()) EXPECT_GT(differ, 0u);
  else EXPECT_EQ(differ, 0u);
  // Through an interleaved buffer (stride 20 bytes) and in slices cutting blocks of 8 and regions.
  std::vector<float> buffer(5 * B, -1.0f);
  const StridedSpan<Vec3f> strided(reinterpret_cast<Vec3f*>(buffer.data()), B, 20);
  const CageJob job{&c, moved, strided, 0};
  for (auto [b0, e0] : {std::pair<std::size_t, std::size_t>{0, 5}, {5, 13}, {13, 250}, {250, 262}, {262, 700}, {700, 713}})
    ASSERT_TRUE(job.Slice(b0, e0).Run());
  for (std::size_t i = 0; i < B; ++i) {
    EXPECT_EQ(strided[i], fast[i]) << i;
    EXPECT_EQ(buffer[5 * i + 3], -1.0f);  // the bytes between outputs untouched
  }
}

TEST(CageCompressed, ValidateRejectsBadRegions) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const std::vector<Vec3f> pts = ArmSkin(32, 12);
  SerialRunner serial;
  CageBindOptions float_options;
  float_options.int16 = false;
  const CageTable c = BindCage(r, pts, float_options, serial);
  ASSERT_TRUE(c.compressed());
  std::vector<Vec3f> out(pts.size());
  const char* reason = nullptr;
  EXPECT_TRUE((CageJob{&c, c.rest_cage_points, out, 0}.Validate(&reason)));
  // A rank above the kernel's (with floats to match it): rejected, not run.
  CageTable bad = c;
  bad.region_rank[0] = CageTable::kMaxRank + 1;
  bad.weights.assign(bad.weights.size() + CageRegionFloats(std::min(CageTable::kRegionRows, pts.size()), CageTable::kMaxRank + 1, c.cage_point_count()) -
                         (c.region_offsets[1] - c.region_offsets[0]), 0.0f);
  for (std::size_t j = 0; j < c.region_count(); ++j)
    bad.region_offsets[j + 1] = bad.region_offsets[j] + CageRegionFloats(std::min(CageTable::kRegionRows, pts.size() - j * CageTable::kRegionRows), bad.region_rank[j], c.cage_point_count());
  ASSERT_EQ(bad.region_offsets.back(), bad.weights.size());
  EXPECT_FALSE((CageJob{&bad, c.rest_cage_points, out, 0}.Validate(&reason)));
  EXPECT_FALSE(bad.IsValid(nullptr));
  bad = c;
  bad.region_rank[0] += 1;  // its floats no longer match
  EXPECT_FALSE((CageJob{&bad, c.rest_cage_points, out, 0}.Validate(&reason)));
  bad = c;
  bad.affine_fit.pop_back();
  EXPECT_FALSE((CageJob{&bad, c.rest_cage_points, out, 0}.Validate(&reason)));
  bad = c;
  bad.dense = true;
  EXPECT_FALSE(bad.IsValid(nullptr));
  CageBindOptions o;
  o.tolerance = -1e-4;
  EXPECT_FALSE(o.IsValid(nullptr));
  // The int16 encoding's arrays: each edit rejected by the job and by the full check, naming it.
  const std::vector<Vec3f> pts16 = ArmSkin(32, 16);
  const CageTable q = BindCage(r, pts16, CageBindOptions{}, serial);
  ASSERT_EQ(q.region_quantized[0], 1) << ::testing::PrintToString(q.region_rank);
  out.resize(pts16.size());
  EXPECT_TRUE((CageJob{&q, q.rest_cage_points, out, 0}.Validate(&reason)));
  std::string why;
  EXPECT_TRUE(q.IsValid(&why)) << why;
  auto rejected = [&](const std::function<void(CageTable&)>& edit, const std::string& expected) {
    CageTable h = q;
    edit(h);
    std::string w;
    EXPECT_FALSE(h.IsValid(&w)) << expected;
    EXPECT_NE(w.find(expected), std::string::npos) << w << " (expected " << expected << ")";
    EXPECT_FALSE((CageJob{&h, q.rest_cage_points, out, 0}.Validate(&reason))) << expected;
  };
  rejected([](CageTable& h) { h.region_quantized[0] = 2; }, "region encoding must be 0, or 1");
  rejected([](CageTable& h) { h.region_quantized[0] = 0; }, "region 0 size disagrees with its rank");
  rejected([](CageTable& h) { h.region_quantized.pop_back(); }, "#regions encodings");
  rejected([](CageTable& h) { h.region_quantized_offsets[0] = 2; }, "#regions encodings");
  rejected([](CageTable& h) { h.region_quantized_offsets[1] -= 1; }, "region 0 int16 size disagrees with its rank");
  rejected([](CageTable& h) { h.quantized.pop_back(); }, "int16 offsets disagree with the int16 values");
  rejected([](CageTable& h) { h.region_rank[0] += 1; }, "region 0 size disagrees with its rank");
  rejected([&](CageTable& h) {
    h.region_rank[0] = 0;  // rank 0 has no int16 encoding (its floats made to match)
    h.weights.erase(h.weights.begin(), h.weights.begin() + static_cast<std::ptrdiff_t>(h.region_offsets[1]));
    for (std::size_t j = 1; j < h.region_offsets.size(); ++j) h.region_offsets[j] -= q.region_offsets[1];
  }, "region encoding must be 0, or 1 with a rank of 1 or more");
  CageTable plain = c;  // region arrays without the compressed layout
  plain.region_offsets.clear();
  plain.region_rank.clear();
  plain.affine_fit.clear();
  plain.region_quantized.clear();
  plain.region_quantized_offsets.clear();
  plain.quantized.push_back(0);
  why.clear();
  EXPECT_FALSE(plain.IsValid(&why));
  EXPECT_NE(why.find("region arrays without region offsets"), std::string::npos) << why;
}

// The int16 encoding (CageBindOptions::int16, the default): chosen where it meets the budget, its
// kernels against the stored weights' result in double, AVX2 and AVX-512 bit for bit, any split.
TEST(CageCompressed, Int16KernelsEqualTheStoredWeightsInDouble) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  const std::vector<Vec3f> pts = ArmSkin(31, 23);  // 713 points: 3 regions, the last of 201 rows
  SerialRunner serial;
  CageBindSummary s;
  const CageTable c = BindCage(r, pts, CageBindOptions{}, serial, &s);
  ASSERT_TRUE(c.compressed());
  ASSERT_EQ(s.regions_quantized, 3u) << ::testing::PrintToString(c.region_rank);
  EXPECT_LE(s.weight_error_l1_max, CageBindOptions{}.tolerance);
  std::vector<Vec3f> moved = BentArmCage(r);
  std::mt19937 rng(9);
  std::normal_distribution<float> jitter(0.0f, 0.02f);
  for (Vec3f& p : moved) p += Vec3f(jitter(rng), jitter(rng), jitter(rng));
  const std::size_t B = pts.size(), C = c.cage_point_count();
  std::vector<Vec3f> fast(B), avx2(B), ref(B);
  ASSERT_TRUE((CageJob{&c, moved, fast, 0}.Run()));
  CageJob job2{&c, moved, avx2, 0};
  job2.kernel = CageKernel::kAvx2;
  ASSERT_TRUE(job2.Run());
  CageJob reference{&c, moved, ref, 0};
  reference.kernel = CageKernel::kPortable;
  ASSERT_TRUE(reference.Run());
  std::vector<double> w(C);
  double worst_fast = 0.0, worst_ref = 0.0, moved_most = 0.0;
  std::size_t differ = 0;
  for (std::size_t i = 0; i < B; ++i) {
    c.RowWeights(i, w);
    Eigen::Vector3d x = pts[i].cast<double>();
    for (std::size_t k = 0; k < C; ++k) x += w[k] * (moved[k] - c.rest_cage_points[k]).cast<double>();
    worst_fast = std::max(worst_fast, (fast[i].cast<double>() - x).cwiseAbs().maxCoeff());
    worst_ref = std::max(worst_ref, (ref[i].cast<double>() - x).cwiseAbs().maxCoeff());
    moved_most = std::max(moved_most, (x - pts[i].cast<double>()).norm());
    differ += fast[i] != ref[i];
  }
  EXPECT_GT(moved_most, 0.1 * CageSize(r));  // a real deformation
  EXPECT_LE(worst_fast, 1e-6 * CageSize(r));
  EXPECT_LE(worst_ref, 1e-6 * CageSize(r));
  // Fused against separate multiplies and adds: not the same bits, but the AVX2 and AVX-512 builds are.
  if (CpuHasAvx2Fma()) {
    EXPECT_GT(differ, 0u);
  }
  EXPECT_EQ(std::memcmp(fast.data(), avx2.data(), B * sizeof(Vec3f)), 0) << CpuKernelName();
  // Through an interleaved buffer and in slices cutting blocks of 16 and regions; each build.
  for (CageKernel kernel : {CageKernel::kAuto, CageKernel::kAvx2, CageKernel::kPortable}) {
    const std::vector<Vec3f>& whole = kernel == CageKernel::kPortable ? ref : fast;
    std::vector<float> buffer(5 * B, -1.0f);
    const StridedSpan<Vec3f> strided(reinterpret_cast<Vec3f*>(buffer.data()), B, 20);
    CageJob sj{&c, moved, strided, 0};
    sj.kernel = kernel;
    std::vector<Vec3f> packed(B);
    CageJob pj{&c, moved, packed, 0};
    pj.kernel = kernel;
    for (auto [b0, e0] : {std::pair<std::size_t, std::size_t>{0, 5}, {5, 13}, {13, 77}, {77, 250}, {250, 262}, {262, 700}, {700, 713}}) {
      ASSERT_TRUE(sj.Slice(b0, e0).Run());
      ASSERT_TRUE(pj.Slice(b0, e0).Run());
    }
    for (std::size_t i = 0; i < B; ++i) {
      EXPECT_EQ(strided[i], whole[i]) << i;
      EXPECT_EQ(packed[i], whole[i]) << i;
      EXPECT_EQ(buffer[5 * i + 3], -1.0f);
    }
  }
}

// Points outside the cage (policy keep: zero rows) do not reproduce affine maps: a region with
// them keeps the float encoding, whose α is stored.
TEST(CageCompressed, RegionsWithZeroRowsKeepTheFloatEncoding) {
  const RefinedCage r = RefineCage(ArmLikeCage(), 2);
  std::vector<Vec3f> pts = ArmSkin(32, 16);  // 512 points: 2 regions
  for (std::size_t l = 0; l < 8; ++l) pts[300 + l] = Vec3f(5.0f, 5.0f, 5.0f + static_cast<float>(l));  // far outside, in region 1
  SerialRunner serial;
  CageBindSummary s;
  const CageTable c = BindCage(r, pts, CageBindOptions{}, serial, &s);
  ASSERT_TRUE(c.compressed());
  EXPECT_EQ(s.outside, 8u);
  EXPECT_EQ(c.region_quantized[0], 1);
  EXPECT_EQ(c.region_quantized[1], 0);
  EXPECT_LE(s.weight_error_l1_max, CageBindOptions{}.tolerance);
  const auto out = Apply(c, BentArmCage(r), serial);
  for (std::size_t l = 0; l < 8; ++l) EXPECT_EQ(out[300 + l], pts[300 + l]);  // kept where they are
}

}  // namespace
}  // namespace exo::core
