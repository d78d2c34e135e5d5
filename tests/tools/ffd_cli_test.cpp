// `exo deform` with "ffd" entries: hand-checked results, the report, normals, bad specs.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "exo/core/offline/mesh_volume.h"
#include "exo/core/offline/obj.h"
#include "test_util.h"

namespace exo::test {
namespace {

// The unit cube, closed, outward faces (volume 1).
const char* kCube =
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
    "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

RunResult Deform(const std::filesystem::path& dir, const std::string& spec, const std::string& extra = "") {
  WriteText(dir / "spec.json", spec);
  return Exo("deform --spec " + (dir / "spec.json").string() + " " + (dir / "in.obj").string() + " " +
             (dir / "out.obj").string() + " " + extra);
}

TEST(FfdCli, StretchReportsVolumeAndDetJ) {
  const auto dir = TempDir("ffd_stretch");
  WriteText(dir / "in.obj", kCube);
  // Lattice [-1, 2]³, trilinear; the i = 1 face moves +3 in x: x' = -1 + (x + 1)·2, an affine
  // stretch by 2 along x. Points: x = 0 → 1, x = 1 → 3.
  std::string disp;
  for (int i = 0; i < 2; ++i)
    for (int jk = 0; jk < 4; ++jk) disp += std::string(disp.empty() ? "" : ", ") + (i ? "[3, 0, 0]" : "[0, 0, 0]");
  const auto r = Deform(dir, R"({"deformers": [{"type": "ffd", "origin": [-1, -1, -1], "axes": [[3, 0, 0], [0, 3, 0], [0, 0, 3]],
      "divisions": [1, 1, 1], "displacements": [)" + disp + "]}]}", "--report -");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto m = core::ReadObj(dir / "out.obj");
  ASSERT_EQ(m.vertex_count(), 8);
  EXPECT_NEAR(m.positions(0, 0), 1.0f, 1e-5f);
  EXPECT_NEAR(m.positions(1, 0), 3.0f, 1e-5f);
  EXPECT_NEAR(m.positions(1, 1), 0.0f, 1e-5f);
  const auto report = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  const auto& d = report["deformers"][0];
  EXPECT_EQ(d["type"], "ffd");
  EXPECT_EQ(d["closed"], true);
  EXPECT_NEAR(d["volume_before"].get<double>(), 1.0, 1e-6);
  EXPECT_NEAR(d["volume_after"].get<double>(), 2.0, 1e-5);
  EXPECT_NEAR(d["det_j_min"].get<double>(), 2.0, 1e-5);
  EXPECT_NEAR(d["det_j_max"].get<double>(), 2.0, 1e-5);
  EXPECT_EQ(d["inside_vertices"], 8);
}

TEST(FfdCli, ConstraintsMoveTheirPointsToTheTargets) {
  const auto dir = TempDir("ffd_constraints");
  WriteText(dir / "in.obj", kCube);
  // Default lattice: the mesh's bounding box; cubic B-spline over 4 cells... here 2×2×2 cells of
  // degree 2; vertex 7 (1, 1, 1) is pulled to (1.2, 1.1, 1.3), vertex 1 (0, 0, 0) stays, corner
  // control point 0 is fixed.
  const auto r = Deform(dir, R"({"deformers": [{"type": "ffd", "basis": "bspline", "divisions": [3, 3, 3], "degree": 2,
      "constraints": [{"point": [1, 1, 1], "target": [1.2, 1.1, 1.3]}, {"point": [0, 0, 0], "target": [0, 0, 0]}],
      "fixed": [0]}]})", "--report -");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto m = core::ReadObj(dir / "out.obj");
  EXPECT_NEAR(m.positions(6, 0), 1.2f, 1e-5f);
  EXPECT_NEAR(m.positions(6, 1), 1.1f, 1e-5f);
  EXPECT_NEAR(m.positions(6, 2), 1.3f, 1e-5f);
  EXPECT_NEAR(m.positions(0, 0), 0.0f, 1e-5f);
  const auto report = nlohmann::json::parse(r.output.substr(r.output.find('{')));
  EXPECT_EQ(report["deformers"][0]["manipulation"]["exact"], true);
  EXPECT_EQ(report["deformers"][0]["manipulation"]["free_control_points"], 63);
}

std::string StretchSpec(const std::string& stack_normals, const std::string& entry_normals) {
  std::string disp;
  for (int i = 0; i < 2; ++i)
    for (int jk = 0; jk < 4; ++jk) disp += std::string(disp.empty() ? "" : ", ") + (i ? "[3, 0, 0]" : "[0, 0, 0]");
  return R"({"normals": ")" + stack_normals + R"(", "deformers": [{"type": "ffd", "origin": [-1, -1, -1],
      "axes": [[3, 0, 0], [0, 3, 0], [0, 0, 3]], "normals": ")" + entry_normals + R"(", "displacements": [)" + disp + "]}]}";
}

TEST(FfdCli, NormalsTransformedOrRecomputed) {
  // The stretch x' = 2x + 1: cof(J) = diag(1, 2, 2) maps the corner normal (−1, −1, −1)/√3 (the
  // input's area-weighted normal, recomputed since the OBJ has none) to (−1, −2, −2)/3, which is
  // also the area-weighted normal of the stretched cube (faces of area 1, 2, 2).
  const auto dir = TempDir("ffd_normals");
  WriteText(dir / "in.obj", kCube);
  for (const char* mode : {"transform", "recompute"}) {
    std::filesystem::remove(dir / "out.obj");  // both modes expect the same normals: read this run's file
    const auto r = Deform(dir, StretchSpec("transform", mode), "--report -");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const auto report = nlohmann::json::parse(r.output.substr(r.output.find('{')));
    EXPECT_EQ(report["normals"], std::string(mode) == "transform" ? "transformed" : "recomputed");
    const auto m = core::ReadObj(dir / "out.obj");
    ASSERT_TRUE(m.has_normals()) << mode;
    EXPECT_NEAR(m.normals(0, 0), -1.0f / 3.0f, 1e-5f) << mode;
    EXPECT_NEAR(m.normals(0, 1), -2.0f / 3.0f, 1e-5f) << mode;
    EXPECT_NEAR(m.normals(0, 2), -2.0f / 3.0f, 1e-5f) << mode;
  }
}

TEST(FfdCli, BadSpecsExitTwoNamingThePath) {
  const auto dir = TempDir("ffd_bad");
  WriteText(dir / "in.obj", kCube);
  struct Case {
    std::string spec, expected;
  };
  const Case cases[] = {
      {R"({"deformers": [{"type": "ffd", "axes": [[1, 0, 0], [0, 1, 0], [1, 1, 0]]}]})",
       "deformers[0].axes: axes S, T, U are degenerate"},
      {R"({"deformers": [{"type": "ffd", "axes": [[1, 0, 0], [0, 1, 0]]}]})", "deformers[0].axes: expected three axes"},
      {R"({"deformers": [{"type": "ffd", "divisions": [1, 1, 1], "control_points": [[0, 0, 0]]}]})",
       "deformers[0].control_points: expected 8 control points for divisions [1, 1, 1], got 1"},
      {R"({"deformers": [{"type": "ffd", "divisions": [1, 1, 1], "displacements": [[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0]]}]})",
       "deformers[0].displacements[7]: expected an array of 3 numbers"},
      {R"({"deformers": [{"type": "ffd", "basis": "bspline", "divisions": [4, 2, 4], "degree": [3, 3, 3]}]})",
       "deformers[0].degree[1]: degree 3 exceeds divisions 2"},
      {R"({"deformers": [{"type": "ffd", "basis": "bspline", "divisions": [4, 2, 4], "degree": 4}]})",
       "deformers[0].degree: degree 4 exceeds divisions 2"},
      {R"({"deformers": [{"type": "ffd", "degree": 2}]})", "deformers[0].degree: \"degree\" applies to basis \"bspline\""},
      {R"({"deformers": [{"type": "ffd", "origin": [0, 0, "NaN"]}]})", "deformers[0].origin[2]: expected a number"},
      {R"({"deformers": [{"type": "ffd", "origin": [0, 0, NaN]}]})", "spec.json:1:"},
      {R"({"deformers": [{"type": "ffd", "falloff": 1e999}]})", "number '1e999' is beyond the range of a double"},
      {R"({"deformers": [{"type": "ffd", "outside": "wrap"}]})", "deformers[0].outside: \"wrap\" is not one of"},
      {R"({"deformers": [{"type": "ffd", "outside": "falloff", "falloff": -1}]})",
       "deformers[0].falloff: falloff distance must be positive"},
      {R"({"deformers": [{"type": "ffd", "fixed": [8]}]})", "deformers[0].fixed[0]: control point index 8 out of range"},
      {R"({"deformers": [{"type": "ffd", "constraints": [{"point": [0, 0, 0]}]}]})",
       "deformers[0].constraints[0].target: missing"},
      {R"({"deformers": [{"type": "ffd", "constraints": [{"point": [0, 0, 0], "target": [1, 1, 1], "w": 1}]}]})",
       "deformers[0].constraints[0].w: unknown field"},
      {R"({"deformers": [{"type": "ffd", "divisions": [0, 1, 1]}]})", "deformers[0].divisions[0]: divisions must be"},
      {R"({"deformers": [{"type": "ffd", "divisions": [8, 1, 1]}]})", "deformers[0].divisions[0]: a Bezier lattice's divisions"},
      {R"({"deformers": [{"type": "ffd", "basis": "bspline", "divisions": [4096, 4096, 4096]}]})",
       "deformers[0].divisions: 68769820673 control points; at most"},
      {R"({"deformers": [{"type": "ffd", "control_points": [], "displacements": []}]})", "deformers[0].displacements: give"},
      {R"({"deformers": [{"type": "ffd", "normals": "flip"}]})", "deformers[0].normals: \"flip\" is not one of"},
  };
  for (const auto& c : cases) {
    WriteText(dir / "out.obj", "previous content\n");
    const auto r = Deform(dir, c.spec);
    EXPECT_EQ(r.exit_code, 2) << c.spec << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.spec << "\n" << r.output;
    EXPECT_EQ(ReadText(dir / "out.obj"), "previous content\n") << c.spec;
  }
  // A flat mesh and no axes: the default lattice (the bounding box) is degenerate.
  WriteText(dir / "in.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const auto r = Deform(dir, R"({"deformers": [{"type": "ffd"}]})");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("deformers[0]: axes S, T, U are degenerate"), std::string::npos) << r.output;
}

// The top middle control points of a 4³ quadratic B-spline lattice around assets/sphere.obj pushed
// down by 0.5: the sphere loses ~10 % of its volume, which "preserve_volume" gives back.
std::string SphereSquashSpec(const std::string& extra) {
  std::string disp;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k)
        disp += std::string(disp.empty() ? "" : ", ") + (k == 3 && i % 3 && j % 3 ? "[0, 0, -0.5]" : "[0, 0, 0]");
  return R"({"deformers": [{"type": "ffd", "origin": [-1.2, -1.2, -1.2], "axes": [[2.4, 0, 0], [0, 2.4, 0], [0, 0, 2.4]],
    "divisions": [3, 3, 3], "basis": "bspline", "degree": 2, "displacements": [)" + disp + "]" + extra + "}]}";
}

TEST(FfdCli, PreserveVolumeGivesTheSphereItsVolumeBack) {
  const auto dir = TempDir("ffd_preserve_volume");
  std::filesystem::copy_file(AssetsDir() / "sphere.obj", dir / "in.obj", std::filesystem::copy_options::overwrite_existing);
  const auto plain = Deform(dir, SphereSquashSpec(""), "--report -");
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const auto p = nlohmann::json::parse(plain.output.substr(plain.output.find('{')))["deformers"][0];
  const double rest = p["volume_before"].get<double>();
  EXPECT_LT(p["volume_after"].get<double>(), 0.95 * rest);
  EXPECT_FALSE(p.contains("preserve_volume"));

  const auto r = Deform(dir, SphereSquashSpec(R"(, "preserve_volume": true)"), "--report -");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto d = nlohmann::json::parse(r.output.substr(r.output.find('{')))["deformers"][0];
  EXPECT_NEAR(d["volume_after"].get<double>() / rest, 1.0, 1e-6);  // measured on the written mesh
  const auto& v = d["preserve_volume"];
  ASSERT_EQ(v["components"].size(), 1u);
  EXPECT_NEAR(v["components"][0]["volume_rest"].get<double>(), rest, 1e-9 * rest);
  EXPECT_NEAR(v["components"][0]["volume_before"].get<double>(), p["volume_after"].get<double>(), 1e-6 * rest);
  EXPECT_NEAR(v["components"][0]["volume_after"].get<double>() / rest, 1.0, 1e-6);
  EXPECT_EQ(v["open_components"], 0);
  EXPECT_EQ(v["free_control_points"], 60);
  EXPECT_EQ(v["converged"], true);
  EXPECT_GT(v["displacement_max"].get<double>(), 0.01);
  EXPECT_GT(v["displacement_rms"].get<double>(), 0.0);
  EXPECT_LE(v["displacement_rms"].get<double>(), v["displacement_max"].get<double>());
  // The file matches the report.
  const auto m = core::ReadObj(dir / "out.obj");
  EXPECT_NEAR(core::SignedVolume(core::FindClosedComponents(m).triangles[0], core::AsSpan(m.positions)),
              v["components"][0]["volume_after"].get<double>(), 1e-12 * rest);
}

TEST(FfdCli, BadPreserveVolumeExitsTwoNamingThePath) {
  const auto dir = TempDir("ffd_preserve_volume_bad");
  WriteText(dir / "in.obj", kCube);
  const std::string cube = R"("origin": [-1, -1, -1], "axes": [[3, 0, 0], [0, 3, 0], [0, 0, 3]])";
  const std::string moved = R"(, "displacements": [[0,0,0], [0,0,0], [0,0,0], [0,0,0], [3,0,0], [3,0,0], [3,0,0], [3,0,0]])";
  struct Case {
    std::string spec, expected;
  } cases[] = {
      {R"({"deformers": [{"type": "ffd", "preserve_volume": "yes"}]})", "deformers[0].preserve_volume"},
      {R"({"deformers": [{"type": "ffd", "preserve_volume": true, "volume_free": "all"}]})", "deformers[0].volume_free"},
      {R"({"deformers": [{"type": "ffd", "volume_free": "unfixed"}]})", "deformers[0].volume_free: \"volume_free\" applies with"},
      // Every control point moved or fixed: nothing can give the volume back.
      {R"({"deformers": [{"type": "ffd", )" + cube + moved + R"(, "fixed": [0, 1, 2, 3], "preserve_volume": true}]})",
       "deformers[0].preserve_volume: closed component 0: no free control point changes its volume"},
  };
  for (const auto& c : cases) {
    WriteText(dir / "out.obj", "previous content\n");
    const auto r = Deform(dir, c.spec);
    EXPECT_EQ(r.exit_code, 2) << c.spec << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.spec << "\n" << r.output;
    EXPECT_EQ(ReadText(dir / "out.obj"), "previous content\n") << c.spec;
  }
  // An open mesh has no volume to keep.
  WriteText(dir / "in.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n");
  const auto r = Deform(dir, R"({"deformers": [{"type": "ffd", "preserve_volume": true}]})");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("deformers[0].preserve_volume: the mesh has no closed component to keep the volume of (1 open)"),
            std::string::npos) << r.output;
}

}  // namespace
}  // namespace exo::test
