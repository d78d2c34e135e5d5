// exo-viewer end to end on the Khronos characters of ../shared/assets: animated screenshots,
// scripted joint rotations with exact undo, LBS/DQS. Every run goes through `xvfb-run -a`.
#include <gtest/gtest.h>

#include "viewer_app/app_test_gltf.h"
#include "viewer_test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;

fs::path Asset(const std::string& model, const std::string& variant) {
  const std::string ext = variant == "glTF-Binary" ? ".glb" : ".gltf";
  return SharedDir() / "assets" / model / variant / (model + ext);
}

struct Character {
  const char* model;
  const char* variant;
  const char* animation;  ///< name or index
  double t0, t1;
};

class ViewerCharacter : public ::testing::TestWithParam<Character> {};

TEST_P(ViewerCharacter, ScreenshotsAtTwoTimesDifferAndShowTheCharacter) {
  EXO_NEED_SHARED();
  EXO_NEED_XVFB();
  const Character c = GetParam();
  const auto dir = TempDir(std::string("viewer_character_") + c.model + "_" + c.variant);  // unique: ctest -j
  Image shots[2];
  for (int k = 0; k < 2; ++k) {
    const fs::path png = dir / std::string("t").append(std::to_string(k)).append(".png");
    const auto r = Viewer(ShellQuote(Asset(c.model, c.variant)) + " --animation " + c.animation + " --time " +
                          std::to_string(k == 0 ? c.t0 : c.t1) +
                          " --camera three-quarter --no-grid --no-overlays --size 320x240 --screenshot " + ShellQuote(png));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    shots[k] = ReadPng(png);
    ASSERT_EQ(shots[k].width, 320);
    ASSERT_EQ(shots[k].height, 240);
    // Framed on load: the character covers a good part of the picture, all inside the central box.
    const Coverage cov = Foreground(shots[k], 0.05, 0.02, 0.95, 0.98);
    EXPECT_GT(cov.total, 320 * 240 / 25) << c.model << " t" << k;
    EXPECT_GE(cov.inside, cov.total * 99 / 100) << c.model << " t" << k;
  }
  // The animation moved the character: many pixels changed.
  EXPECT_GT(DifferentPixels(shots[0], shots[1]), 300) << c.model;
}

INSTANTIATE_TEST_SUITE_P(Characters, ViewerCharacter,
                         ::testing::Values(Character{"CesiumMan", "glTF-Binary", "0", 0.3, 1.1},
                                           Character{"Fox", "glTF-Binary", "Walk", 0.1, 0.5},
                                           Character{"Fox", "glTF", "Run", 0.0, 0.3}),
                         [](const auto& info) {
                           return std::string(info.param.model) + "_" +
                                  (std::string(info.param.variant) == "glTF" ? "gltf" : "glb");
                         });

TEST(ViewerGltf, TheFoxWearsItsTexture) {
  EXO_NEED_SHARED();
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_fox_texture");
  const auto r = Viewer(ShellQuote(Asset("Fox", "glTF-Binary")) + " --no-grid --no-overlays --size 320x240 --screenshot " +
                        ShellQuote(dir / "fox.png"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Image im = ReadPng(dir / "fox.png");
  ASSERT_FALSE(im.empty());
  // Fox texture: mostly orange fur (red > green > blue); an untextured grey fox would have none.
  long foreground = 0, orange = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      const auto* p = im.at(x, y);
      if (!IsForeground(p)) continue;
      ++foreground;
      if (p[0] > p[1] + 30 && p[1] > p[2] + 10) ++orange;
    }
  EXPECT_GT(foreground, 1000);
  EXPECT_GT(orange, foreground / 2);
}

TEST(ViewerGltf, AScriptedJointRotationMovesTheMeshAndUndoRestoresThePictureExactly) {
  EXO_NEED_SHARED();
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_joint");
  WriteText(dir / "script.json", R"([
    {"action": "time", "animation": "Survey", "seconds": 0.5},
    {"action": "camera", "view": "side"},
    {"action": "screenshot", "path": "a.png"},
    {"action": "select_joint", "joint": "b_Neck_04"},
    {"action": "check", "selected_joint": "b_Neck_04", "modified": false},
    {"action": "set_rotation", "joint": "b_Neck_04", "euler_degrees": [0, 0, 70]},
    {"action": "screenshot", "path": "b.png"},
    {"action": "undo"},
    {"action": "screenshot", "path": "c.png"},
    {"action": "redo"},
    {"action": "screenshot", "path": "d.png"},
    {"action": "reset_pose"},
    {"action": "screenshot", "path": "e.png"},
    {"action": "undo"},
    {"action": "screenshot", "path": "f.png"},
    {"action": "set_rotation", "joint": "no_such_joint", "euler_degrees": [0, 0, 0], "expect_error": "no joint named \"no_such_joint\""}
  ])");
  const auto r = Viewer(ShellQuote(Asset("Fox", "glTF-Binary")) + " --no-grid --no-overlays --size 320x240 --script " +
                        ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  Image im[6];
  for (int k = 0; k < 6; ++k) {
    im[k] = ReadPng(dir / (std::string(1, static_cast<char>('a' + k)) + ".png"));
    ASSERT_FALSE(im[k].empty()) << k;
  }
  EXPECT_GT(DifferentPixels(im[0], im[1]), 200);  // the head turned (overlays are off: the mesh moved)
  EXPECT_EQ(DifferentPixels(im[0], im[2]), 0);    // undo: exactly the first picture
  EXPECT_EQ(DifferentPixels(im[1], im[3]), 0);    // redo: exactly the posed one
  EXPECT_EQ(DifferentPixels(im[0], im[4]), 0);    // reset pose: back to the animation
  EXPECT_EQ(DifferentPixels(im[1], im[5]), 0);    // undo the reset: posed again
}

TEST(ViewerGltf, SkinningSwitchesBetweenLbsAndDqsLive) {
  EXO_NEED_SHARED();
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_dqs");
  // A 150° twist about the neck's bone axis: LBS collapses the skin around it, DQS keeps its volume.
  WriteText(dir / "script.json", R"([
    {"action": "time", "animation": "Survey", "seconds": 0.0},
    {"action": "set_rotation", "joint": "b_Neck_04", "euler_degrees": [150, 0, 0]},
    {"action": "screenshot", "path": "lbs.png"},
    {"action": "skinning", "mode": "dqs"},
    {"action": "screenshot", "path": "dqs.png"},
    {"action": "skinning", "mode": "lbs"},
    {"action": "screenshot", "path": "lbs2.png"}
  ])");
  const auto r = Viewer(ShellQuote(Asset("Fox", "glTF-Binary")) + " --no-grid --no-overlays --size 320x240 --script " +
                        ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Image lbs = ReadPng(dir / "lbs.png"), dqs = ReadPng(dir / "dqs.png"), lbs2 = ReadPng(dir / "lbs2.png");
  EXPECT_GT(DifferentPixels(lbs, dqs), 50);
  EXPECT_EQ(DifferentPixels(lbs, lbs2), 0);
}

TEST(ViewerGltf, AMalformedGltfShowsAnErrorAndTheViewerKeepsRunning) {
  EXO_NEED_SHARED();
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_bad_gltf");
  WriteText(dir / "bad.gltf", R"({"asset": {"version": "2.0"}, "nodes": [{"children": [0]}]})");
  WriteText(dir / "script.json", R"([
    {"action": "open", "path": "bad.gltf", "expect_error": "bad.gltf"},
    {"action": "open", "path": ")" + Asset("CesiumMan", "glTF-Embedded").string() + R"("},
    {"action": "screenshot", "path": "after.png"}
  ])");
  const auto r = Viewer("--no-grid --no-overlays --size 200x150 --script " + ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_GT(Foreground(ReadPng(dir / "after.png"), 0, 0, 1, 1).total, 200 * 150 / 40);
}

TEST(ViewerGltf, ABindThatFailsOnEveryFrameIsShownOnceAsAWarning) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_warning");
  const fs::path gltf = WriteColumnGltf(dir);
  // A taper without "range" binds to the column's extent along z, which "squash" flattens from
  // t = 0.5 on: every frame after that fails to bind (and shows the pose undeformed).
  WriteText(dir / "taper.json", R"({"deformers": [{"type": "taper", "axis": "z", "scale": [1, 0.5]}]})");
  WriteText(dir / "script.json", R"([
    {"action": "check", "warnings": 0},
    {"action": "time", "seconds": 0.5},
    {"action": "frames", "count": 40, "step": 0.01},
    {"action": "check", "warnings": 1},
    {"action": "screenshot", "path": "warning.png", "ui": true},
    {"action": "screenshot", "path": "plain.png"}
  ])");
  const std::string args = ShellQuote(gltf) + " --spec " + ShellQuote(dir / "taper.json") + " --size 640x400 --no-grid";
  const auto r = Viewer(args + " --script " + ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // Printed once, not once a frame.
  std::size_t printed = 0;
  for (std::size_t at = r.output.find("warning:"); at != std::string::npos; at = r.output.find("warning:", at + 1))
    ++printed;
  EXPECT_EQ(printed, 1u) << r.output;
  EXPECT_NE(r.output.find("the mesh is flat along the taper axis"), std::string::npos) << r.output;
  // On screen: the amber title bar of the Warnings window (0.60, 0.42, 0.08) with the UI only.
  auto amber = [](const Image& im) {
    long n = 0;
    for (int y = 0; y < im.height; ++y)
      for (int x = 0; x < im.width; ++x) {
        const auto* p = im.at(x, y);
        if (std::abs(p[0] - 153) <= 3 && std::abs(p[1] - 107) <= 3 && std::abs(p[2] - 20) <= 3) ++n;
      }
    return n;
  };
  const Image with_ui = ReadPng(dir / "warning.png"), plain = ReadPng(dir / "plain.png");
  ASSERT_FALSE(with_ui.empty());
  ASSERT_FALSE(plain.empty());
  EXPECT_GT(amber(with_ui), 1000);
  EXPECT_EQ(amber(plain), 0);
  // The check can fail: two warnings expected, one there.
  WriteText(dir / "wrong.json", R"([
    {"action": "time", "seconds": 0.6},
    {"action": "time", "seconds": 0.7},
    {"action": "check", "warnings": 2}
  ])");
  const auto w = Viewer(args + " --script " + ShellQuote(dir / "wrong.json"));
  EXPECT_EQ(w.exit_code, 1) << w.output;
  EXPECT_NE(w.output.find("check failed: 1 warnings;"), std::string::npos) << w.output;
}

}  // namespace
}  // namespace exo::test
