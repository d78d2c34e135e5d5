// End-to-end tests of the "cage" entry of `exo deform`: paths relative to the spec, the sidecar,
// affine maps reproduced, the report, and bad cages giving exit 2 with a message.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "exo/core/offline/obj.h"
#include "test_util.h"

namespace exo::test {
namespace {

// The cube [-1, 1]³ (vertex i at ±1 by bits 0, 1, 2 of i), outward quads, as OBJ (1-based).
std::string CubeObj(double scale = 1.0, double dx = 0.0) {
  std::string s;
  for (int i = 0; i < 8; ++i)
    s += "v " + std::to_string((i & 1 ? 1 : -1) * scale + dx) + " " + std::to_string((i & 2 ? 1 : -1) * scale) + " " +
         std::to_string((i & 4 ? 1 : -1) * scale) + "\n";
  s += "f 1 3 4 2\nf 5 6 8 7\nf 1 2 6 5\nf 3 7 8 4\nf 1 5 7 3\nf 2 4 8 6\n";
  return s;
}

const char* kInner = "v 0 0 0\nv 0.3 0 0.1\nv 0 0.2 -0.3\nv -0.25 -0.25 0.25\nv 2.5 0 0\nf 1 2 3\nf 1 3 4\nf 2 3 5\n";

RunResult Deform(const std::filesystem::path& dir, const std::string& extra = "") {
  return Exo("deform --spec " + (dir / "spec.json").string() + " " + (dir / "in.obj").string() + " " +
             (dir / "out.obj").string() + extra);
}

TEST(CageCli, ScaledAndShiftedCageMovesInsidePointsByTheSameMapAndKeepsOutsideOnes) {
  const auto dir = TempDir("cage_affine");
  std::filesystem::create_directories(dir / "cages");
  WriteText(dir / "cages" / "cage.obj", CubeObj());
  WriteText(dir / "cages" / "posed.obj", CubeObj(2.0, 0.5));  // x → 2x + (0.5, 0, 0)
  WriteText(dir / "in.obj", kInner);
  WriteText(dir / "spec.json",
            R"({"deformers": [{"type": "cage", "cage": "cages/cage.obj", "deformed": "cages/posed.obj",
                "level": 1, "corners": [[0, 2]]}]})");
  const auto r = Deform(dir, " --report " + (dir / "report.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto in = core::ReadObj(dir / "in.obj"), out = core::ReadObj(dir / "out.obj");
  for (int v = 0; v < 4; ++v) {
    const Eigen::Vector3f expected = 2.0f * in.positions.row(v).transpose() + Eigen::Vector3f(0.5f, 0, 0);
    EXPECT_LT((out.positions.row(v).transpose() - expected).norm(), 2e-5f) << v;
  }
  EXPECT_EQ(out.positions.row(4), in.positions.row(4));  // outside: kept
  const auto report = nlohmann::json::parse(ReadText(dir / "report.json"));
  const auto& d = report["deformers"][0];
  EXPECT_EQ(d["type"], "cage");
  EXPECT_EQ(d["level"], 1);
  EXPECT_EQ(d["coarse_points"], 8);
  EXPECT_EQ(d["refined_points"], 26);
  EXPECT_EQ(d["triangles"], 48);
  EXPECT_EQ(d["points_inside"], 4);
  EXPECT_EQ(d["points_outside"], 1);
  EXPECT_GT(d["table_bytes"].get<double>(), 0.0);
  EXPECT_TRUE(d.contains("bind_seconds"));
  // The error budget (default 1e-4 of the cage's size): an 8-point cage gains nothing from the
  // compressed layout, so its table is exact.
  EXPECT_EQ(d["tolerance"], 1e-4);
  EXPECT_NEAR(d["error_budget"].get<double>(), 1e-4 * d["cage_size"].get<double>(), 1e-12);
  EXPECT_GT(d["cage_size"].get<double>(), 3.0);  // the refined cube's diagonal
  EXPECT_EQ(d["layout"], "dense");
  EXPECT_EQ(d["weight_error_l1_max"], 0.0);
  EXPECT_EQ(d["error_bound"], 0.0);
  // A budget out of range is bad input naming the field.
  WriteText(dir / "spec.json",
            R"({"deformers": [{"type": "cage", "cage": "cages/cage.obj", "deformed": "cages/posed.obj",
                "tolerance": 1.5}]})");
  const auto bad = Deform(dir);
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_NE(bad.output.find("deformers[0].tolerance"), std::string::npos) << bad.output;
}

TEST(CageCli, DisplacementsSidecarAndPolicies) {
  const auto dir = TempDir("cage_disp");
  WriteText(dir / "cage.obj", CubeObj());
  // A sidecar with every edge infinitely sharp: the refined cage is the cube itself, so the
  // falloff distance of (2.5, 0, 0) is 1.5 by hand.
  WriteText(dir / "cage.cage.json",
            R"({"creases": [[0,2,10],[2,3,10],[3,1,10],[1,0,10],[4,5,10],[5,7,10],[7,6,10],[6,4,10],
                            [0,4,10],[2,6,10],[3,7,10],[1,5,10]]})");
  WriteText(dir / "in.obj", kInner);
  const std::string disp = R"([[0.1,0,0],[0.1,0,0],[0.1,0,0],[0.1,0,0],[0.1,0,0],[0.1,0,0],[0.1,0,0],[0.1,0,0]])";
  WriteText(dir / "spec.json", R"({"deformers": [{"type": "cage", "cage": "cage.obj", "displacements": )" + disp +
                                   R"(, "outside": "falloff", "falloff": 3}]})");
  auto r = Deform(dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto in = core::ReadObj(dir / "in.obj"), out = core::ReadObj(dir / "out.obj");
  for (int v = 0; v < 4; ++v) EXPECT_NEAR(out.positions(v, 0) - in.positions(v, 0), 0.1f, 1e-6f) << v;
  // φ(1.5/3) = 0.5² · 2 = 0.5 of the translation.
  EXPECT_NEAR(out.positions(4, 0) - in.positions(4, 0), 0.05f, 1e-6f);
  WriteText(dir / "spec.json", R"({"deformers": [{"type": "cage", "cage": "cage.obj", "displacements": )" + disp +
                                   R"(, "outside": "all"}]})");
  r = Deform(dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  out = core::ReadObj(dir / "out.obj");
  EXPECT_NEAR(out.positions(4, 0) - in.positions(4, 0), 0.1f, 1e-5f);
}

struct BadCase {
  std::string cage;       // cage.obj
  std::string posed;      // posed.obj ("" for none)
  std::string entry;      // extra fields
  std::string expected;   // in the message
};

TEST(CageCli, BadCagesExitTwoWithAMessage) {
  const auto dir = TempDir("cage_bad");
  WriteText(dir / "in.obj", kInner);
  const std::string cube = CubeObj();
  const std::string open = cube.substr(0, cube.rfind("f "));  // last face removed
  const std::string flipped = cube.substr(0, cube.find("f 1 3 4 2")) + "f 1 2 4 3" + cube.substr(cube.find("f 1 3 4 2") + 9);
  const std::string degenerate = cube + "v 0 0 0\nv 0.5 0 0\nv 1 0 0\nf 9 10 11\n";
  const std::string finned = cube + "v -1 -3 -3\nv 1 -3 -3\nf 1 2 10 9\nf 9 10 2 1\n";
  const BadCase cases[] = {
      {open, "", "", "cage.obj: edge"},
      {open, "", "", "is a boundary edge: the cage is open, and mean value coordinates are defined only for closed cages"},
      {flipped, "", "", "not consistently oriented"},
      {degenerate, "", "", "face 6 is degenerate: it has zero area"},
      {finned, "", "", "non-manifold edge"},
      {cube, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n", "",
       "posed.obj: topology differs from the rest cage"},
      {cube, CubeObj().substr(0, CubeObj().rfind("f ")) + "f 2 6 8 4\n", "", "its faces differ from those of"},
      {cube, "", R"(, "creases": [[0, 7, 1]])", "deformers[0].creases[0]: (0, 7) is not an edge of"},
      {cube, "", R"(, "corners": [[9, 1]])", "deformers[0].corners[0][0]: vertex 9 out of range"},
      {cube, "", R"(, "level": 9)", "deformers[0].level: level must be 0 to 6"},
      {cube, "", R"(, "outside": "falloff")", "deformers[0].falloff: required with"},
      {cube, "", R"(, "falloff": 1)", "deformers[0].falloff: falloff is used only with"},
      {cube, "", R"(, "displacements": [[0,0,0]])", "deformers[0].displacements: give either"},
  };
  for (const auto& c : cases) {
    WriteText(dir / "cage.obj", c.cage);
    std::string spec = R"({"deformers": [{"type": "cage", "cage": "cage.obj")";
    if (c.expected.find("give either") != std::string::npos) spec += R"(, "deformed": "cage.obj")";
    else if (!c.posed.empty()) {
      WriteText(dir / "posed.obj", c.posed);
      spec += R"(, "deformed": "posed.obj")";
    } else {
      spec += R"(, "deformed": "cage.obj")";
    }
    WriteText(dir / "spec.json", spec + c.entry + "}]}");
    WriteText(dir / "out.obj", "previous\n");
    const auto r = Deform(dir);
    EXPECT_EQ(r.exit_code, 2) << c.expected << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.expected << "\n" << r.output;
    EXPECT_EQ(ReadText(dir / "out.obj"), "previous\n");
  }
  // Neither deformed nor displacements.
  WriteText(dir / "cage.obj", CubeObj());
  WriteText(dir / "spec.json", R"({"deformers": [{"type": "cage", "cage": "cage.obj"}]})");
  auto r = Deform(dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("deformers[0].deformed: required"), std::string::npos) << r.output;
  // A missing cage file names it.
  WriteText(dir / "spec.json", R"({"deformers": [{"type": "cage", "cage": "nope.obj", "deformed": "nope.obj"}]})");
  r = Deform(dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("nope.obj"), std::string::npos) << r.output;
}

TEST(CageCli, BundledDemoCageBendsTheArm) {
  const auto dir = TempDir("cage_demo");
  // The bundled demo's spec at level 1 (4× fewer triangles than its level 2: the test stays fast).
  auto spec = nlohmann::json::parse(ReadText(AssetsDir() / "demo" / "arm-cage.json"));
  ASSERT_EQ(spec["deformers"][0]["level"], 2);
  spec["deformers"][0]["level"] = 1;
  spec["deformers"][0]["cage"] = (AssetsDir() / "arm_cage.obj").string();
  spec["deformers"][0]["deformed"] = (AssetsDir() / "arm_cage_bent.obj").string();
  WriteText(dir / "spec.json", spec.dump());
  const auto r = Exo("deform --spec " + (dir / "spec.json").string() + " " + (AssetsDir() / "arm.obj").string() +
                     " " + (dir / "out.obj").string() + " --report " + (dir / "report.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto report = nlohmann::json::parse(ReadText(dir / "report.json"));
  EXPECT_EQ(report["deformers"][0]["points_outside"], 0);  // the cage encloses the whole arm
  const auto in = core::ReadObj(AssetsDir() / "arm.obj"), out = core::ReadObj(dir / "out.obj");
  // Below z = 0.5 the cage is unchanged near the bottom: points there barely move; the top bends to −y.
  float bottom_move = 0, top_y = 0;
  for (Eigen::Index v = 0; v < in.positions.rows(); ++v) {
    if (in.positions(v, 2) < 0.1f) bottom_move = std::max(bottom_move, (out.positions.row(v) - in.positions.row(v)).norm());
    if (in.positions(v, 2) > 0.99f) top_y = std::min(top_y, out.positions(v, 1));
  }
  EXPECT_LT(bottom_move, 0.01f);
  EXPECT_LT(top_y, -0.2f);
}

}  // namespace
}  // namespace exo::test
