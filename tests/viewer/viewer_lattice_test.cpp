// exo-viewer end to end on FFD lattices: scripted control point drags (box selection, view plane,
// axis constraint) and direct manipulation change the saved spec, and the deformed mesh the viewer
// shows is exactly what `exo deform` makes of the saved spec.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "exo/core/offline/obj.h"
#include "viewer_test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::string kArm = (SourceDir() / "assets" / "arm.obj").string();

// The arm (z from 0 to 1, radius 0.1) in a 1 x 1 x 3 Bezier lattice with explicit box: 2·2·4 = 16
// control points, index (i·2 + j)·4 + k; the z = 1 end is k = 3: indices 3, 7, 11, 15.
const char* kSpec = R"({"deformers": [{"type": "ffd", "origin": [-0.1, -0.1, 0], "axes": [[0.2, 0, 0], [0, 0.2, 0], [0, 0, 1]],
  "divisions": [1, 1, 3]}]})";

/// Vertex positions of an OBJ.
core::Points3f Positions(const fs::path& p) { return core::ReadObj(p).positions; }

TEST(ViewerLattice, AScriptedDragChangesTheSavedSpecAndTheMeshExactlyAsExoDeformDoes) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_lattice_drag");
  WriteText(dir / "spec.json", kSpec);
  // Side view (the eye on +x): the z = 1 end of the arm is on the left of the picture.
  WriteText(dir / "script.json", R"js([
    {"action": "camera", "view": "side"},
    {"action": "screenshot", "path": "before.png"},
    {"action": "box_select", "deformer": 0, "from_px": [0, 0], "to_px": [220, 360]},
    {"action": "check", "selected_points": 4},
    {"action": "screenshot", "path": "selected.png"},
    {"action": "drag_point", "deformer": 0, "delta_px": [0, -60]},
    {"action": "screenshot", "path": "dragged.png"},
    {"action": "export_mesh", "path": "viewer.obj"},
    {"action": "save", "path": "saved.json"},
    {"action": "undo"},
    {"action": "screenshot", "path": "undone.png"},
    {"action": "drag_point", "deformer": 0, "points": [99], "delta_px": [1, 1], "expect_error": "control point 99 out of range (16 control points)"},
    {"action": "drag_point", "deformer": 5, "points": [0], "delta_px": [1, 1], "expect_error": "deformer 5 has no control points"}
  ])js");
  const auto r = Viewer(kArm + " --spec " + ShellQuote(dir / "spec.json") + " --size 640x360 --script " + ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("selected 4 control points"), std::string::npos) << r.output;

  // The saved spec: the four k = 3 points moved by the same displacement, straight up (a vertical
  // drag in a view whose plane is y-z), the twelve others not at all.
  const json saved = json::parse(ReadText(dir / "saved.json"));
  const json& d = saved["deformers"][0]["displacements"];
  ASSERT_EQ(d.size(), 16u);
  for (int i = 0; i < 16; ++i) {
    const bool moved = i % 4 == 3;
    const double dx = d[i][0], dy = d[i][1], dz = d[i][2];
    if (moved) {
      EXPECT_GT(dy, 0.05) << i;
      EXPECT_LT(std::abs(dx), 1e-3 * dy) << i;  // float unprojection: zero to ~1e-4 relative
      EXPECT_LT(std::abs(dz), 1e-3 * dy) << i;
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(d[i][c].get<double>(), d[3][c].get<double>(), 1e-6) << i;
    } else {
      EXPECT_EQ(d[i], json::array({0.0, 0.0, 0.0})) << i;
    }
  }
  EXPECT_EQ(saved["deformers"][0]["divisions"], json::array({1, 1, 3}));

  // `exo deform` with the saved spec gives exactly the mesh the viewer showed.
  const auto e = Exo("deform --spec " + ShellQuote(dir / "saved.json") + " " + kArm + " " + ShellQuote(dir / "cli.obj"));
  ASSERT_EQ(e.exit_code, 0) << e.output;
  const core::Points3f viewer = Positions(dir / "viewer.obj"), cli = Positions(dir / "cli.obj"),
                       rest = Positions(kArm);
  ASSERT_EQ(viewer.rows(), cli.rows());
  EXPECT_TRUE(viewer == cli);
  EXPECT_EQ(ReadText(dir / "viewer.obj"), ReadText(dir / "cli.obj"));
  // The z = 1 end rose by the displacement (Bernstein weights there: only the k = 3 points); z = 0
  // stayed (to float rounding of the lattice's identity).
  for (Eigen::Index v = 0; v < rest.rows(); ++v) {
    if (rest(v, 2) == 1.0f) {
      EXPECT_NEAR(viewer(v, 1) - rest(v, 1), static_cast<double>(d[3][1]), 1e-5) << v;
    }
    if (rest(v, 2) == 0.0f) {
      EXPECT_NEAR(viewer(v, 1), rest(v, 1), 1e-6) << v;
    }
  }

  const Image before = ReadPng(dir / "before.png"), selected = ReadPng(dir / "selected.png"),
              dragged = ReadPng(dir / "dragged.png"), undone = ReadPng(dir / "undone.png");
  EXPECT_GT(DifferentPixels(before, selected), 10);  // the selected points turn yellow
  EXPECT_GT(DifferentPixels(selected, dragged), 1000);
  EXPECT_EQ(DifferentPixels(selected, undone), 0);  // undo restores the picture exactly (selection kept)
}

TEST(ViewerLattice, AnAxisConstrainedDragMovesAlongTheAxisOnly) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_lattice_axis");
  WriteText(dir / "spec.json", kSpec);
  WriteText(dir / "script.json", R"([
    {"action": "camera", "view": "three-quarter"},
    {"action": "drag_point", "deformer": 0, "points": [15], "delta_px": [-40, -25], "constraint": "z"},
    {"action": "save"}
  ])");
  const auto r = Viewer(kArm + " --spec " + ShellQuote(dir / "spec.json") + " --size 640x360 --script " + ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json d = json::parse(ReadText(dir / "spec.json"))["deformers"][0]["displacements"];
  EXPECT_EQ(d[15][0], 0.0);
  EXPECT_EQ(d[15][1], 0.0);
  EXPECT_GT(std::abs(d[15][2].get<double>()), 0.01);
  for (int i = 0; i < 15; ++i) EXPECT_EQ(d[i], json::array({0.0, 0.0, 0.0})) << i;
}

TEST(ViewerLattice, DirectManipulationMovesTheSkinPointAndMatchesExoDeform) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_lattice_direct");
  WriteText(dir / "spec.json", kSpec);
  const core::Points3f rest = Positions(kArm);
  // A vertex at the middle of the arm, on its surface.
  Eigen::Index v = 0;
  for (Eigen::Index i = 0; i < rest.rows(); ++i)
    if (std::abs(rest(i, 2) - 0.5f) < std::abs(rest(v, 2) - 0.5f) || (rest(i, 2) == rest(v, 2) && rest(i, 1) < rest(v, 1))) v = i;
  WriteText(dir / "script.json", R"([
    {"action": "camera", "view": "side"},
    {"action": "drag_skin", "deformer": 0, "vertex": )" + std::to_string(v) + R"(, "delta_px": [0, 50]},
    {"action": "export_mesh", "path": "viewer.obj"},
    {"action": "save"}
  ])");
  const auto r = Viewer(kArm + " --spec " + ShellQuote(dir / "spec.json") + " --size 640x360 --script " + ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto e = Exo("deform --spec " + ShellQuote(dir / "spec.json") + " " + kArm + " " + ShellQuote(dir / "cli.obj"));
  ASSERT_EQ(e.exit_code, 0) << e.output;
  const core::Points3f viewer = Positions(dir / "viewer.obj"), cli = Positions(dir / "cli.obj");
  EXPECT_TRUE(viewer == cli);
  // A downward drag in the side view moves the picked point down (−y), not across (x).
  const Eigen::RowVector3f moved = viewer.row(v) - rest.row(v);
  EXPECT_LT(moved.y(), -0.02f);
  EXPECT_NEAR(moved.x(), 0.0f, 1e-4f);
  // Least norm: the point moved most; the arm's ends (far from it in the lattice) moved less.
  for (Eigen::Index i = 0; i < rest.rows(); ++i) {
    if (rest(i, 2) == 0.0f || rest(i, 2) == 1.0f) {
      EXPECT_LT((viewer.row(i) - rest.row(i)).norm(), moved.norm()) << i;
    }
  }
}

}  // namespace
}  // namespace exo::test
