// exo-viewer end to end on Catmull-Clark cages: the cage overlay (control mesh and refined surface)
// is drawn where the cage is; a scripted box selection and drag of cage control points changes
// the saved spec (a "deformed" file becomes "displacements") and the deformed mesh exactly as
// `exo deform` does with the saved spec; undo restores the picture exactly.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "exo/core/offline/obj.h"
#include "viewer_test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kAssets = SourceDir() / "assets";
const std::string kArm = (kAssets / "arm.obj").string();

/// Pixels of the cage overlay colour (blue, docs/viewer.md): blue well above red and green. The
/// skin (warm), the grid and the background (grey) have none.
bool IsCageBlue(const std::uint8_t* p) { return p[2] > p[0] + 60 && p[2] > p[1] + 25; }

struct Count {
  long total = 0, inside = 0;
};
Count CageBlue(const Image& im, double x0, double y0, double x1, double y1) {
  Count c;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      if (!IsCageBlue(im.at(x, y))) continue;
      ++c.total;
      c.inside += x >= x0 * im.width && x < x1 * im.width && y >= y0 * im.height && y < y1 * im.height;
    }
  return c;
}

TEST(ViewerCage, TheDemoCageIsDrawnAroundTheArm) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_cage_picture");
  const std::string spec = ShellQuote(kAssets / "demo" / "arm-cage.json");
  for (const char* flags : {"", " --no-overlays"}) {
    const fs::path png = dir / (std::string(flags).empty() ? "cage.png" : "plain.png");
    const auto r = Viewer(kArm + " --spec " + spec + " --size 640x360" + flags + " --screenshot " + ShellQuote(png));
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  const Image cage = ReadPng(dir / "cage.png"), plain = ReadPng(dir / "plain.png");
  ASSERT_FALSE(cage.empty());
  ASSERT_FALSE(plain.empty());
  // The three-quarter view frames the bent arm in the middle of the picture; the cage (radius
  // 0.18 around the arm's 0.1) reaches a little beyond it, down to the bottom edge.
  const Count with = CageBlue(cage, 0.15, 0.15, 0.85, 1.0), without = CageBlue(plain, 0, 0, 1, 1);
  EXPECT_GT(with.inside, 2000);
  EXPECT_GE(with.inside, with.total * 99 / 100);  // all of it around the arm
  EXPECT_EQ(without.total, 0);                    // the blue is the overlay's
  // The skin is there, in both pictures, inside the cage's box.
  EXPECT_GT(Foreground(plain, 0.15, 0.15, 0.85, 1.0).inside, 10000);
}

/// The `v` lines of an OBJ.
core::Points3f Positions(const fs::path& p) { return core::ReadObj(p).positions; }

TEST(ViewerCage, AScriptedBoxSelectAndDragChangesTheSavedSpecAndTheMeshExactlyAsExoDeformDoes) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_cage_drag");
  // The demo's cage and bent cage (absolute paths), at level 1 to keep the binds quick.
  const json spec = {{"deformers",
                      {{{"type", "cage"},
                        {"cage", (kAssets / "arm_cage.obj").string()},
                        {"deformed", (kAssets / "arm_cage_bent.obj").string()},
                        {"level", 1}}}}};
  WriteText(dir / "spec.json", spec.dump());
  // Side view (the eye on +x): the bent z = 1.1 end of the cage is at the lower left of the
  // picture; the box takes its last ring, the cap centre 193 and the near parts of the rings before
  // (the rings lie diagonally in the picture), and the drag pulls them down.
  WriteText(dir / "script.json", R"js([
    {"action": "camera", "view": "side"},
    {"action": "box_select", "deformer": 0, "from_px": [0, 0], "to_px": [220, 360]},
    {"action": "screenshot", "path": "selected.png"},
    {"action": "drag_point", "deformer": 0, "delta_px": [0, 60]},
    {"action": "check", "modified": true},
    {"action": "screenshot", "path": "dragged.png"},
    {"action": "export_mesh", "path": "viewer.obj"},
    {"action": "save", "path": "saved.json"},
    {"action": "undo"},
    {"action": "screenshot", "path": "undone.png"},
    {"action": "drag_skin", "deformer": 0, "vertex": 0, "delta_px": [1, 1], "expect_error": "is not an ffd lattice"},
    {"action": "drag_point", "deformer": 0, "points": [194], "delta_px": [1, 1], "expect_error": "control point 194 out of range (194 control points)"}
  ])js");
  const auto r = Viewer(kArm + " --spec " + ShellQuote(dir / "spec.json") + " --size 640x360 --script " +
                        ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::size_t at = r.output.find("exo-viewer: selected ");
  ASSERT_NE(at, std::string::npos) << r.output;
  const int selected = std::stoi(r.output.substr(at + 21));

  // The saved entry: "deformed" replaced by 194 displacements from the rest cage. The selected
  // points are the bent cage moved by one common displacement, straight down (a vertical drag in a
  // view whose plane is y-z); the others are the bent cage itself (to float rounding of P' − P).
  const json saved = json::parse(ReadText(dir / "saved.json"));
  const json& entry = saved["deformers"][0];
  EXPECT_FALSE(entry.contains("deformed"));
  EXPECT_EQ(entry["level"], 1);
  const json& d = entry["displacements"];
  ASSERT_EQ(d.size(), 194u);
  const core::Points3f rest = Positions(kAssets / "arm_cage.obj"), bent = Positions(kAssets / "arm_cage_bent.obj");
  std::vector<int> moved;
  std::vector<Eigen::Vector3d> offsets;
  for (int k = 0; k < 194; ++k) {
    Eigen::Vector3d off;
    for (int c = 0; c < 3; ++c) off[c] = rest(k, c) + d[k][c].get<double>() - bent(k, c);
    if (off.norm() > 1e-5) {
      moved.push_back(k);
      offsets.push_back(off);
    } else {
      EXPECT_LT(off.norm(), 1e-6) << k;
    }
  }
  EXPECT_EQ(static_cast<int>(moved.size()), selected);
  ASSERT_FALSE(moved.empty());
  const Eigen::Vector3d d0 = offsets[0];
  EXPECT_LT(d0.y(), -0.05);
  EXPECT_LT(std::abs(d0.x()), 1e-3 * std::abs(d0.y()));  // float unprojection: ~1e-4 relative
  EXPECT_LT(std::abs(d0.z()), 1e-3 * std::abs(d0.y()));
  for (const Eigen::Vector3d& o : offsets) EXPECT_LT((o - d0).norm(), 1e-5);
  auto has = [&](int k) { return std::find(moved.begin(), moved.end(), k) != moved.end(); };
  for (int k = 184; k < 192; ++k) EXPECT_TRUE(has(k)) << k;  // the last ring (z = 1.1)
  EXPECT_TRUE(has(193));                                     // its cap centre
  for (int k = 0; k < 8; ++k) EXPECT_FALSE(has(k)) << k;     // the first ring (z = -0.1) stays
  EXPECT_FALSE(has(192));

  // `exo deform` with the saved spec gives exactly the mesh the viewer showed; against the
  // original (bent) spec the arm's z = 1 end moved down and its z = 0 end barely.
  const auto e = Exo("deform --spec " + ShellQuote(dir / "saved.json") + " " + kArm + " " + ShellQuote(dir / "cli.obj"));
  ASSERT_EQ(e.exit_code, 0) << e.output;
  const auto o = Exo("deform --spec " + ShellQuote(dir / "spec.json") + " " + kArm + " " + ShellQuote(dir / "orig.obj"));
  ASSERT_EQ(o.exit_code, 0) << o.output;
  EXPECT_EQ(ReadText(dir / "viewer.obj"), ReadText(dir / "cli.obj"));
  const core::Points3f viewer = Positions(dir / "viewer.obj"), orig = Positions(dir / "orig.obj"), arm = Positions(kArm);
  ASSERT_EQ(viewer.rows(), orig.rows());
  double top = 0.0, bottom = 0.0;
  for (Eigen::Index v = 0; v < arm.rows(); ++v) {
    if (arm(v, 2) == 1.0f) top = std::min(top, static_cast<double>(viewer(v, 1) - orig(v, 1)));
    if (arm(v, 2) == 0.0f) bottom = std::max(bottom, static_cast<double>(std::abs(viewer(v, 1) - orig(v, 1))));
  }
  EXPECT_LT(top, -0.02);
  EXPECT_LT(bottom, 0.5 * std::abs(top));

  const Image sel = ReadPng(dir / "selected.png"), dragged = ReadPng(dir / "dragged.png"), undone = ReadPng(dir / "undone.png");
  EXPECT_GT(DifferentPixels(sel, dragged), 1000);  // the cage and the arm moved in the picture
  EXPECT_EQ(DifferentPixels(sel, undone), 0);      // undo restores the picture exactly (selection kept)
}

}  // namespace
}  // namespace exo::test
