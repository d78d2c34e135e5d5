// exo-viewer end to end on the repository's own glTF characters (assets/gltf/, made by
// exo-gen-assets), so these run on any checkout with xvfb-run; viewer_gltf_test.cpp does the same
// on the Khronos samples. Every run goes through `xvfb-run -a`.
#include <gtest/gtest.h>

#include "viewer_test_util.h"

namespace exo::test {
namespace {

TEST(ViewerGenerated, TheArmIsFramedAndItsAnimationMovesIt) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_generated_arm");
  Image shots[2];
  for (int k = 0; k < 2; ++k) {
    const auto png = dir / (std::string("t") + std::to_string(k) + ".png");
    const auto r = Viewer(ShellQuote(GltfAsset("arm.glb")) + " --animation bend --time " + (k == 0 ? "0" : "1") +
                          " --camera front --no-grid --no-overlays --size 320x240 --screenshot " + ShellQuote(png));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    shots[k] = ReadPng(png);
    ASSERT_EQ(shots[k].width, 320);
    // Framed on load (on the rest pose): the straight arm lies inside the picture; bent, it
    // reaches up out of the frame the rest pose chose.
    const Coverage c = Foreground(shots[k], 0.02, 0.02, 0.98, 0.98);
    EXPECT_GT(c.total, 320 * 240 / 60) << k;
    if (k == 0) {
      EXPECT_EQ(c.inside, c.total);
    }
  }
  EXPECT_GT(DifferentPixels(shots[0], shots[1]), 300);  // the elbow bent 90°
}

// An --animation the model does not have is a bad command line, as for exo: exit 2 with a message
// naming the file and listing the animations, and no screenshot; a name or an index it has works.
TEST(ViewerGenerated, AnUnknownAnimationExitsTwoListingTheAnimations) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_generated_animation");
  const std::string arm = ShellQuote(GltfAsset("arm.glb"));
  const std::string shot = " --size 64x48 --screenshot " + ShellQuote(dir / "x.png");
  const struct {
    std::string args, expected;
  } cases[] = {
      {arm + " --animation dance" + shot,
       "arm.glb: no animation \"dance\" (animations: 0 \"bend\", 1 \"step\", 2 \"cubic\")"},
      {arm + " --animation 3" + shot, "arm.glb: no animation \"3\""},
      {ShellQuote(AssetsDir() / "arm.obj") + " --animation bend" + shot, "arm.obj: --animation \"bend\": this model has no animations"},
      {"--animation bend" + shot, "--animation \"bend\": no model given"},
      {arm + " --animation bend --time nan" + shot, "--time: expected a finite number, got nan"},
  };
  for (const auto& c : cases) {
    const auto r = Viewer(c.args);
    EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_FALSE(std::filesystem::exists(dir / "x.png")) << c.args;
  }
  // Checked before a window opens: no display needed.
  const auto nd = ::exo::test::Run(ViewerEnv() + "env -u DISPLAY -u WAYLAND_DISPLAY " + ShellQuote(BinDir() / "exo-viewer") + " " + arm +
                      " --animation dance" + shot);
  EXPECT_EQ(nd.exit_code, 2) << nd.output;
  EXPECT_NE(nd.output.find("arm.glb: no animation \"dance\""), std::string::npos) << nd.output;
  EXPECT_EQ(nd.output.find("display"), std::string::npos) << nd.output;
  for (const char* good : {"step", "1"}) {
    const auto r = Viewer(arm + " --animation " + good + shot);
    EXPECT_EQ(r.exit_code, 0) << good << "\n" << r.output;
    EXPECT_TRUE(std::filesystem::exists(dir / "x.png")) << good;
    std::filesystem::remove(dir / "x.png");
  }
}

TEST(ViewerGenerated, LbsAndDqsDifferAtTheTwistedWristAndUndoRestoresThePicture) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_generated_dqs");
  // The wrist twisted 150° about the forearm: LBS pinches the wrist blend, DQS keeps its radius.
  WriteText(dir / "script.json", R"([
    {"action": "camera", "view": "front"},
    {"action": "screenshot", "path": "rest.png"},
    {"action": "set_rotation", "joint": "wrist", "euler_degrees": [150, 0, 0]},
    {"action": "screenshot", "path": "lbs.png"},
    {"action": "undo"},
    {"action": "screenshot", "path": "undone.png"},
    {"action": "redo"},
    {"action": "skinning", "mode": "dqs"},
    {"action": "screenshot", "path": "dqs.png"},
    {"action": "skinning", "mode": "lbs"},
    {"action": "screenshot", "path": "lbs2.png"}
  ])");
  const auto r = Viewer(ShellQuote(GltfAsset("arm.glb")) + " --no-grid --no-overlays --size 400x300 --script " +
                        ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Image rest = ReadPng(dir / "rest.png"), lbs = ReadPng(dir / "lbs.png"), dqs = ReadPng(dir / "dqs.png"),
              lbs2 = ReadPng(dir / "lbs2.png"), undone = ReadPng(dir / "undone.png");
  ASSERT_FALSE(rest.empty());
  EXPECT_GT(DifferentPixels(rest, lbs), 20);   // the twist shows
  EXPECT_EQ(DifferentPixels(rest, undone), 0);  // undo: exactly the first picture
  EXPECT_GT(DifferentPixels(lbs, dqs), 20);     // DQS keeps the wrist's radius
  EXPECT_EQ(DifferentPixels(lbs, lbs2), 0);     // back to LBS: exactly the LBS picture
}

TEST(ViewerGenerated, AMalformedFileShowsAnErrorAndTheTwoSkinsOpenAfterIt) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_generated_bad");
  const std::string glb = ReadText(GltfAsset("two_skins.glb"));
  WriteText(dir / "cut.glb", glb.substr(0, glb.size() / 2));
  WriteText(dir / "script.json", R"([
    {"action": "open", "path": "cut.glb", "expect_error": "cut.glb"},
    {"action": "open", "path": ")" + GltfAsset("two_skins.glb").string() + R"("},
    {"action": "time", "animation": "walk", "seconds": 1.0},
    {"action": "screenshot", "path": "after.png"}
  ])");
  const auto r = Viewer("--no-grid --no-overlays --size 200x150 --script " + ShellQuote(dir / "script.json"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_GT(Foreground(ReadPng(dir / "after.png"), 0, 0, 1, 1).total, 200 * 150 / 60);
}

}  // namespace
}  // namespace exo::test
