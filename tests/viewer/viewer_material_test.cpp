// exo-viewer draws every glTF primitive with its own material, frames the whole animation and
// shows a load error in the picture, on files made here (tests/gltf_builder.h). Every run goes
// through `xvfb-run -a`; the checks sample the pixels where each primitive projects.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "gltf_builder.h"
#include "viewer_test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

/// A 0.8 by 0.8 square in the plane z = z0 centred at (cx, cy): four vertices (uv (0, 0) top
/// left), two triangles counter-clockwise seen from +z, or from −z when `back`.
json Square(GltfWriter& w, float cx, float cy, bool back, int material, float z0 = 0.0f, float half = 0.4f) {
  const std::vector<float> pos = {cx - half, cy - half, z0, cx + half, cy - half, z0,
                                  cx + half, cy + half, z0, cx - half, cy + half, z0};
  const float nz = back ? -1.0f : 1.0f;
  const std::vector<float> nrm = {0, 0, nz, 0, 0, nz, 0, 0, nz, 0, 0, nz};
  const std::vector<float> uv = {0, 1, 1, 1, 1, 0, 0, 0};
  const std::vector<std::uint32_t> tri = back ? std::vector<std::uint32_t>{0, 2, 1, 0, 3, 2}
                                              : std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3};
  json attrs = {{"POSITION", w.Floats(pos, "VEC3", 3, true, true)},
                {"NORMAL", w.Floats(nrm, "VEC3", 3, true)},
                {"TEXCOORD_0", w.Floats(uv, "VEC2", 2, true)}};
  return {{"attributes", attrs},
          {"indices", w.Accessor(tri, kGlUnsignedInt, "SCALAR", 1, false, false, false, true)},
          {"material", material},
          {"mode", 4}};
}

json Material(std::array<double, 4> factor) {
  return {{"pbrMetallicRoughness", {{"baseColorFactor", factor}, {"metallicFactor", 0.0}}}};
}

/// Twelve squares on a 3 by 4 grid (centres x in {−1, 0, 1}, y in {1, 0, −1, −2}), each its own
/// primitive and material:
///   red (OPAQUE with alpha 0.3: drawn opaque) | green             | 2×2 texture (red green / blue white), nearest, clamped
///   vertex colours (magenta)                  | MASK (alpha 0 → 1 left to right, cutoff 0.5) | BLEND white, alpha 0.5
///   double-sided cyan, facing away            | single-sided yellow, facing away | blue
///   the texture through TEXCOORD_1 (TEXCOORD_0 is (3, 3) everywhere) and KHR_texture_transform
///   (scale 0.5, offset (0, 0.5): its blue quarter) | the texture repeated, rotated by π/2 and scaled
///   by 2 (KHR_texture_transform, sampler REPEAT) | no material (glTF's default: white)
constexpr float kRepeatRotation = 1.5707963f, kRepeatScale = 2.0f;

fs::path WriteMaterialGrid(const fs::path& dir) {
  GltfWriter w;
  json prims = json::array();
  auto at = [](int k) { return std::pair<float, float>(static_cast<float>(k % 3 - 1), static_cast<float>(1 - k / 3)); };
  for (int k = 0; k < 12; ++k) {
    const auto [cx, cy] = at(k);
    json p = Square(w, cx, cy, k == 6 || k == 7, k);
    if (k == 3)  // float VEC3 colours
      p["attributes"]["COLOR_0"] = w.Floats({1, 0, 1, 1, 0, 1, 1, 0, 1, 1, 0, 1}, "VEC3", 3, true);
    if (k == 4)  // normalised unsigned byte VEC4: alpha 0 on the left edge, 1 on the right
      p["attributes"]["COLOR_0"] = w.Accessor(std::vector<std::uint8_t>{255, 255, 255, 0, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 0},
                                              kGlUnsignedByte, "VEC4", 4, true, true);
    if (k == 9) {  // the square's uvs as set 1; set 0 would sample the white corner (clamped)
      p["attributes"]["TEXCOORD_1"] = p["attributes"]["TEXCOORD_0"];
      p["attributes"]["TEXCOORD_0"] = w.Floats({3, 3, 3, 3, 3, 3, 3, 3}, "VEC2", 2, true);
    }
    if (k == 11) p.erase("material");
    prims.push_back(p);
  }
  w.doc["meshes"] = json::array({json{{"name", "grid"}, {"primitives", prims}}});
  w.doc["nodes"] = json::array({json{{"name", "grid"}, {"mesh", 0}}});
  w.doc["scenes"] = json::array({json{{"nodes", {0}}}});
  w.doc["scene"] = 0;
  const std::vector<unsigned char> png = TinyPng();
  w.doc["images"] = json::array({json{{"bufferView", w.View(png.data(), png.size(), 1)}, {"mimeType", "image/png"}}});
  w.doc["samplers"] = json::array({json{{"magFilter", 9728}, {"minFilter", 9728}, {"wrapS", 33071}, {"wrapT", 33071}},
                                   json{{"magFilter", 9728}, {"minFilter", 9728}}});  // wraps: REPEAT
  w.doc["textures"] = json::array({json{{"source", 0}, {"sampler", 0}}, json{{"source", 0}, {"sampler", 1}}});
  json materials = json::array({Material({0.8, 0.1, 0.1, 0.3}), Material({0.1, 0.8, 0.1, 1.0}), Material({1, 1, 1, 1}),
                                Material({1, 1, 1, 1}), Material({0.1, 0.2, 0.9, 1.0}), Material({1, 1, 1, 0.5}),
                                Material({0.1, 0.8, 0.8, 1.0}), Material({0.9, 0.9, 0.1, 1.0}), Material({0.1, 0.1, 0.9, 1.0}),
                                Material({1, 1, 1, 1}), Material({1, 1, 1, 1})});
  materials[2]["pbrMetallicRoughness"]["baseColorTexture"] = {{"index", 0}};
  materials[4]["alphaMode"] = "MASK";
  materials[4]["alphaCutoff"] = 0.5;
  materials[5]["alphaMode"] = "BLEND";
  materials[6]["doubleSided"] = true;
  materials[9]["pbrMetallicRoughness"]["baseColorTexture"] = {
      {"index", 0}, {"texCoord", 1},
      {"extensions", {{"KHR_texture_transform", {{"scale", {0.5, 0.5}}, {"offset", {0.0, 0.5}}}}}}};
  materials[10]["pbrMetallicRoughness"]["baseColorTexture"] = {
      {"index", 1},
      {"extensions", {{"KHR_texture_transform", {{"scale", {kRepeatScale, kRepeatScale}}, {"rotation", kRepeatRotation}}}}}};
  w.doc["materials"] = materials;
  w.doc["extensionsUsed"] = {"KHR_texture_transform"};
  const fs::path file = dir / "grid.glb";
  w.Write(file);
  return file;
}

/// The box of the foreground pixels.
struct Box {
  int x0 = 1 << 30, y0 = 1 << 30, x1 = -1, y1 = -1;
};
Box ForegroundBox(const Image& im) {
  Box b;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x)
      if (IsForeground(im.at(x, y))) {
        b.x0 = std::min(b.x0, x);
        b.y0 = std::min(b.y0, y);
        b.x1 = std::max(b.x1, x);
        b.y1 = std::max(b.y1, y);
      }
  return b;
}

/// Channel c exceeds both others by `by`.
bool Dominant(const std::uint8_t* p, int c, int by = 50) {
  return p[c] > p[(c + 1) % 3] + by && p[c] > p[(c + 2) % 3] + by;
}
bool White(const std::uint8_t* p) { return p[0] > 190 && p[1] > 190 && p[2] > 190; }

std::string Rgb(const std::uint8_t* p) {
  char s[32];
  std::snprintf(s, sizeof s, "(%d, %d, %d)", p[0], p[1], p[2]);
  return s;
}

TEST(ViewerMaterials, EveryPrimitiveShowsItsOwnMaterial) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_materials");
  const fs::path glb = WriteMaterialGrid(dir);
  const auto r = Viewer(ShellQuote(glb) + " --camera front --no-grid --no-overlays --size 480x600 --screenshot " +
                        ShellQuote(dir / "grid.png"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("warning"), std::string::npos) << r.output;
  const Image im = ReadPng(dir / "grid.png");
  ASSERT_EQ(im.width, 480);
  // The grid spans [−1.4, 1.4] by [−2.4, 1.4] and faces the camera: its corner squares (all
  // drawn) give the picture of the plane, a uniform scale about the centre.
  const Box b = ForegroundBox(im);
  ASSERT_GT(b.x1 - b.x0, 200);
  ASSERT_GT(b.y1 - b.y0, 250);
  auto pixel = [&](float x, float y) {
    const int px = static_cast<int>(std::lround(b.x0 + (x + 1.4f) / 2.8f * static_cast<float>(b.x1 - b.x0)));
    const int py = static_cast<int>(std::lround(b.y0 + (1.4f - y) / 3.8f * static_cast<float>(b.y1 - b.y0)));
    return im.at(px, py);
  };
  const std::uint8_t* p = pixel(-1, 1);
  EXPECT_TRUE(Dominant(p, 0)) << "red, opaque though its alpha is 0.3: " << Rgb(p);
  p = pixel(0, 1);
  EXPECT_TRUE(Dominant(p, 1)) << "green: " << Rgb(p);
  // The texture, sampled nearest: red, green / blue, white; next to the middle too (u = 0.45),
  // where a linear filter would mix red and green.
  p = pixel(0.8f, 1.2f);
  EXPECT_TRUE(Dominant(p, 0)) << "texture top left: " << Rgb(p);
  p = pixel(0.96f, 1.2f);
  EXPECT_TRUE(Dominant(p, 0, 120)) << "texture top left, nearest: " << Rgb(p);
  p = pixel(1.2f, 1.2f);
  EXPECT_TRUE(Dominant(p, 1)) << "texture top right: " << Rgb(p);
  p = pixel(0.8f, 0.8f);
  EXPECT_TRUE(Dominant(p, 2)) << "texture bottom left: " << Rgb(p);
  p = pixel(1.2f, 0.8f);
  EXPECT_TRUE(White(p)) << "texture bottom right: " << Rgb(p);
  p = pixel(-1, 0);
  EXPECT_TRUE(p[0] > p[1] + 50 && p[2] > p[1] + 50) << "vertex colours, magenta: " << Rgb(p);
  p = pixel(-0.25f, 0);
  EXPECT_FALSE(IsForeground(p)) << "MASK, alpha 0.25 < cutoff: " << Rgb(p);
  p = pixel(0.25f, 0);
  EXPECT_TRUE(Dominant(p, 2)) << "MASK, alpha 0.75: " << Rgb(p);
  p = pixel(1, 0);
  for (int c = 0; c < 3; ++c)  // half white, half the background
    EXPECT_TRUE(p[c] > kBackgroundRgb[c] + 40 && p[c] < 220) << "BLEND: " << Rgb(p);
  p = pixel(-1, -1);
  EXPECT_TRUE(p[1] > p[0] + 50 && p[2] > p[0] + 50) << "double-sided, seen from behind: " << Rgb(p);
  p = pixel(0, -1);
  EXPECT_FALSE(IsForeground(p)) << "single-sided, seen from behind: " << Rgb(p);
  p = pixel(1, -1);
  EXPECT_TRUE(Dominant(p, 2)) << "blue: " << Rgb(p);
  for (float dx : {-0.3f, 0.0f, 0.3f})
    for (float dy : {-0.3f, 0.0f, 0.3f}) {
      p = pixel(-1 + dx, -2 + dy);
      EXPECT_TRUE(Dominant(p, 2)) << "TEXCOORD_1 through the transform, the blue quarter: " << Rgb(p);
      p = pixel(1 + dx, -2 + dy);
      EXPECT_TRUE(White(p)) << "no material: " << Rgb(p);
    }
  // The repeated texture: uv' = R(r) · (s · uv) (KHR_texture_transform), wrapped, nearest.
  const float c = std::cos(kRepeatRotation), s = std::sin(kRepeatRotation);
  int checked = 0;
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) {
      const float u = (static_cast<float>(i) + 0.5f) / 8.0f, v = (static_cast<float>(j) + 0.5f) / 8.0f;
      float tu = c * kRepeatScale * u + s * kRepeatScale * v, tv = -s * kRepeatScale * u + c * kRepeatScale * v;
      tu -= std::floor(tu);
      tv -= std::floor(tv);
      if (std::abs(tu - 0.5f) < 0.1f || std::abs(tv - 0.5f) < 0.1f || tu < 0.1f || tu > 0.9f || tv < 0.1f || tv > 0.9f)
        continue;  // near a texel edge
      const int texel = (tu > 0.5f ? 1 : 0) + (tv > 0.5f ? 2 : 0);  // red, green, blue, white
      p = pixel(-0.4f + 0.8f * u, -2.0f + 0.4f - 0.8f * v);
      ++checked;
      if (texel == 3) EXPECT_TRUE(White(p)) << "repeat at uv (" << u << ", " << v << "): white? " << Rgb(p);
      else EXPECT_TRUE(Dominant(p, texel)) << "repeat at uv (" << u << ", " << v << "): channel " << texel << "? " << Rgb(p);
    }
  EXPECT_GT(checked, 16);
}

// KHR_materials_unlit: the base colour as is. Two squares of factor 0.5 grey facing the camera:
// the lit one is 0.5 · (0.18 + 0.82 n·v) plus the specular, brighter than 0.5 near its middle
// (n·v ≈ 1), the unlit one 0.5 (sRGB 188) everywhere.
TEST(ViewerMaterials, AnUnlitMaterialShowsItsBaseColourUnshaded) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_materials_unlit");
  GltfWriter w;
  w.doc["meshes"] = json::array({json{{"primitives", {Square(w, -0.5f, 0, false, 0), Square(w, 0.5f, 0, false, 1)}}}});
  w.doc["nodes"] = json::array({json{{"mesh", 0}}});
  w.doc["scenes"] = json::array({json{{"nodes", {0}}}});
  w.doc["scene"] = 0;
  json unlit = Material({0.5, 0.5, 0.5, 1.0});
  unlit["extensions"] = {{"KHR_materials_unlit", json::object()}};
  w.doc["materials"] = json::array({Material({0.5, 0.5, 0.5, 1.0}), unlit});
  w.doc["extensionsUsed"] = {"KHR_materials_unlit"};
  const fs::path glb = dir / "unlit.glb";
  w.Write(glb);
  const auto r = Viewer(ShellQuote(glb) + " --camera front --no-grid --no-overlays --size 320x160 --screenshot " +
                        ShellQuote(dir / "unlit.png"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Image im = ReadPng(dir / "unlit.png");
  ASSERT_EQ(im.width, 320);
  const Box b = ForegroundBox(im);  // [−0.9, 0.9] by [−0.4, 0.4]
  ASSERT_GT(b.x1 - b.x0, 100);
  auto pixel = [&](float x, float y) {
    return im.at(static_cast<int>(std::lround(b.x0 + (x + 0.9f) / 1.8f * static_cast<float>(b.x1 - b.x0))),
                 static_cast<int>(std::lround(b.y0 + (0.4f - y) / 0.8f * static_cast<float>(b.y1 - b.y0))));
  };
  const std::uint8_t* lit = pixel(-0.5f, 0);
  EXPECT_GT(lit[0], 188 + 6) << Rgb(lit);
  for (float x : {0.2f, 0.5f, 0.8f})
    for (float y : {-0.3f, 0.0f, 0.3f}) {
      const std::uint8_t* p = pixel(x, y);
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(p[c], 188, 2) << "unlit at (" << x << ", " << y << "): " << Rgb(p);
    }
}

// InterpolationTest (glTF-Sample-Models): nine cubes of one grey material and a plane whose other
// material's texture (a JPEG) spells the interpolation of each column. With one material for
// everything the plane would be grey like the cubes; drawn with its own, it shows dark letters.
TEST(ViewerMaterials, ARealFileDrawsEachPrimitiveWithItsOwnMaterial) {
  EXO_NEED_XVFB();
  EXO_NEED_SHARED();
  const auto dir = TempDir("viewer_materials_interpolation");
  const fs::path file = SharedDir() / "assets" / "InterpolationTest" / "glTF" / "InterpolationTest.gltf";
  const auto r = Viewer(ShellQuote(file) + " --camera front --no-grid --no-overlays --size 480x480 --screenshot " +
                        ShellQuote(dir / "interpolation.png"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Image im = ReadPng(dir / "interpolation.png");
  ASSERT_EQ(im.width, 480);
  // The plane: the rows where the foreground is one run across most of the model and mostly
  // white (not the plane's thin front edge). Letters: dark pixels inside it, 4 pixels clear of
  // its ends (whose pixels mix with the background).
  const Box b = ForegroundBox(im);
  long plane_rows = 0, letters = 0, paper = 0, coloured = 0;
  for (int y = b.y0; y <= b.y1; ++y) {
    int run = 0, longest = 0, first = -1, last = -1;
    for (int x = b.x0; x <= b.x1; ++x) {
      const auto* p = im.at(x, y);
      if (std::max({p[0], p[1], p[2]}) - std::min({p[0], p[1], p[2]}) > 12) ++coloured;  // everything is grey
      run = IsForeground(p) ? run + 1 : 0;
      longest = std::max(longest, run);
      if (IsForeground(p)) {
        if (first < 0) first = x;
        last = x;
      }
    }
    if (longest < (b.x1 - b.x0) * 8 / 10) continue;
    long dark = 0, white = 0;
    for (int x = first + 4; x <= last - 4; ++x) {
      dark += im.at(x, y)[0] < 150 ? 1 : 0;
      white += im.at(x, y)[0] > 220 ? 1 : 0;
    }
    if (2 * white < last - first) continue;
    ++plane_rows;
    letters += dark;
    paper += white;
  }
  EXPECT_GT(plane_rows, 8);
  EXPECT_GT(letters, 30) << "the texture's letters on the plane (" << paper << " white pixels)";
  EXPECT_GT(paper, 10 * letters) << "the texture's white paper around them (" << letters << " letter pixels)";
  EXPECT_EQ(coloured, 0);
}

/// A red square at the origin and a small blue one above it that an animation moves 8 units
/// along +x over a second (node translation, LINEAR).
fs::path WriteMovingPart(const fs::path& dir) {
  GltfWriter w;
  json still = Square(w, 0, 0, false, 0);
  json moving = Square(w, 0, 1, false, 1, 0.0f, 0.2f);
  w.doc["meshes"] = json::array({json{{"primitives", {still}}}, json{{"primitives", {moving}}}});
  w.doc["nodes"] = json::array({json{{"name", "still"}, {"mesh", 0}}, json{{"name", "moving"}, {"mesh", 1}}});
  w.doc["scenes"] = json::array({json{{"nodes", {0, 1}}}});
  w.doc["scene"] = 0;
  w.doc["materials"] = json::array({Material({0.9, 0.1, 0.1, 1.0}), Material({0.1, 0.1, 0.9, 1.0})});
  const int input = w.Floats({0.0f, 1.0f}, "SCALAR", 1, false, true);
  const int output = w.Floats({0, 0, 0, 8, 0, 0}, "VEC3", 3, false);
  w.doc["animations"] = json::array({json{
      {"name", "away"},
      {"samplers", json::array({json{{"input", input}, {"output", output}, {"interpolation", "LINEAR"}}})},
      {"channels", json::array({json{{"sampler", 0}, {"target", {{"node", 1}, {"path", "translation"}}}}})}}});
  const fs::path file = dir / "moving.glb";
  w.Write(file);
  return file;
}

TEST(ViewerMaterials, FramingCoversTheWholeAnimation) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_framing");
  const fs::path glb = WriteMovingPart(dir);
  for (const char* t : {"0", "0.5", "1"}) {
    SCOPED_TRACE(std::string("t = ") + t);
    const fs::path png = dir / (std::string("t") + t + ".png");
    const auto r = Viewer(ShellQuote(glb) + " --time " + t + " --camera front --no-grid --no-overlays --size 320x240 --screenshot " +
                          ShellQuote(png));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const Image im = ReadPng(png);
    ASSERT_EQ(im.width, 320);
    // Everything drawn lies inside the picture, and both squares are in it.
    const Coverage c = Foreground(im, 0.01, 0.01, 0.99, 0.99);
    EXPECT_EQ(c.inside, c.total);
    long red = 0, blue = 0;
    for (int y = 0; y < im.height; ++y)
      for (int x = 0; x < im.width; ++x) {
        red += Dominant(im.at(x, y), 0) ? 1 : 0;
        blue += Dominant(im.at(x, y), 2) ? 1 : 0;
      }
    EXPECT_GT(red, 50);
    EXPECT_GT(blue, 4);
  }
}

// A skinned character (tests/gltf_builder.h's tube: red lower half, blue upper half) whose top
// joint an added channel moves 6 units along +x and back, its peak at mid-animation: no end of
// the animation shows the far part, so only sampling in between frames it.
TEST(ViewerMaterials, FramingCoversASkinnedPartThatLeavesItsRestBoxMidAnimation) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_framing_skinned");
  TubeOptions o;
  GltfWriter w = TubeCharacter(o);
  const float seg = 2.0f / static_cast<float>(o.joints);
  const int input = w.Floats({0.0f, 0.5f * o.duration, o.duration}, "SCALAR", 1, false, true);
  const int output = w.Floats({0, seg, 0, 6, seg, 0, 0, seg, 0}, "VEC3", 3, false);
  json& anim = w.doc["animations"][0];
  anim["samplers"].push_back({{"input", input}, {"output", output}, {"interpolation", "LINEAR"}});
  anim["channels"].push_back({{"sampler", anim["samplers"].size() - 1}, {"target", {{"node", o.joints}, {"path", "translation"}}}});
  const fs::path glb = dir / "tube.glb";
  w.Write(glb);
  const fs::path png = dir / "mid.png";
  const auto r = Viewer(ShellQuote(glb) + " --time 0.5 --camera front --no-grid --no-overlays --size 320x240 --screenshot " +
                        ShellQuote(png));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const Image im = ReadPng(png);
  ASSERT_EQ(im.width, 320);
  const Coverage c = Foreground(im, 0.01, 0.01, 0.99, 0.99);
  EXPECT_GT(c.total, 300);
  EXPECT_EQ(c.inside, c.total) << "the far part leaves the picture";
  // This pose spans x in [−0.2, 6.2], y in [0, 2]: in the picture too it is over 2.5 times as
  // wide as tall (cut by the picture's edge, it would be less).
  const Box b = ForegroundBox(im);
  EXPECT_GT(b.x1 - b.x0, 2.5 * (b.y1 - b.y0)) << b.x0 << ".." << b.x1 << " by " << b.y0 << ".." << b.y1;
  // The blue top, pulled far to the right of the red bottom, is in the picture. (The framed box
  // is larger than this pose: the bends and twists of the other times swing the far part about.)
  double red_x = 0;
  long red = 0, blue = 0;
  int blue_right = -1;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      if (Dominant(im.at(x, y), 0)) red_x += x, ++red;
      if (Dominant(im.at(x, y), 2)) blue_right = std::max(blue_right, x), ++blue;
    }
  ASSERT_GT(red, 20);
  ASSERT_GT(blue, 20);
  EXPECT_GT(blue_right, red_x / static_cast<double>(red) + 0.2 * im.width);
}

TEST(ViewerLoadError, AFileThatFailsToLoadShowsItsErrorInTheScreenshotWithoutTheUi) {
  EXO_NEED_XVFB();
  const auto dir = TempDir("viewer_load_error");
  WriteText(dir / "bad.gltf", R"({"asset": {"version": "2.0"}, "nodes": [{"children": [0]}]})");
  const auto r = Viewer(ShellQuote(dir / "bad.gltf") + " --size 480x320 --screenshot " + ShellQuote(dir / "error.png"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("bad.gltf: nodes[0]"), std::string::npos) << r.output;
  const Image im = ReadPng(dir / "error.png");
  ASSERT_FALSE(im.empty());
  // The Errors window: its red title bar (0.55, 0.15, 0.12) and light text in its body, near the middle.
  long red = 0, text = 0;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) {
      const auto* p = im.at(x, y);
      if (std::abs(p[0] - 140) <= 3 && std::abs(p[1] - 38) <= 3 && std::abs(p[2] - 31) <= 3) ++red;
      if (y > im.height / 4 && y < 3 * im.height / 4 && p[0] > 180 && p[1] > 180 && p[2] > 180) ++text;
    }
  EXPECT_GT(red, 1000);
  EXPECT_GT(text, 100);
  // A file that loads: no error window.
  const fs::path good = WriteMovingPart(dir);
  const auto g = Viewer(ShellQuote(good) + " --size 480x320 --screenshot " + ShellQuote(dir / "good.png"));
  ASSERT_EQ(g.exit_code, 0) << g.output;
  const Image gi = ReadPng(dir / "good.png");
  long red_good = 0;
  for (int y = 0; y < gi.height; ++y)
    for (int x = 0; x < gi.width; ++x) {
      const auto* p = gi.at(x, y);
      if (std::abs(p[0] - 140) <= 3 && std::abs(p[1] - 38) <= 3 && std::abs(p[2] - 31) <= 3) ++red_good;
    }
  EXPECT_EQ(red_good, 0);
}

}  // namespace
}  // namespace exo::test
