// End-to-end tests of the compiled rig: `exo rig compile`, `exo pose CHAR.exo` and `exo rig info
// CHAR.exo`. A compiled rig and its JSON + glTF source give byte-identical OBJs (arm.glb and the
// Fox with `exo rig init`'s rig, every animation, a pose file); bad files exit 2 with a reason.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <map>
#include <span>

#include "exo/core/cage.h"
#include "exo/rig/rig.h"
#include "exo/rig/rig_asset.h"
#include "test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// `exo pose` of the source (glTF + rig JSON, or the glTF alone) and of the compiled rig, with the
// same arguments, must write the same bytes.
void ExpectSamePose(const fs::path& dir, const fs::path& glb, const fs::path& rig, const fs::path& exo, const std::string& args,
                    const std::string& tag) {
  const fs::path a = dir / (tag + "-source.obj"), b = dir / (tag + "-compiled.obj");
  const std::string source = "pose " + ShellQuote(glb) + (rig.empty() ? std::string() : " --rig " + ShellQuote(rig));
  auto r = Exo(source + " " + args + " -o " + ShellQuote(a));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = Exo("pose " + ShellQuote(exo) + " " + args + " -o " + ShellQuote(b));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string ta = ReadText(a), tb = ReadText(b);
  ASSERT_GT(ta.size(), 1000u) << tag;
  EXPECT_TRUE(ta == tb) << tag << " (" << args << "): the compiled rig's OBJ differs from its source's";
}

TEST(RigAssetCli, TheCompiledArmPosesByteForByteLikeItsSource) {
  const fs::path dir = TempDir("rig_asset_cli_arm");
  const fs::path glb = dir / "arm.glb", rig = dir / "arm.rig.json", exo = dir / "arm.exo";
  fs::copy_file(GltfAsset("arm.glb"), glb);
  ASSERT_EQ(Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(rig)).exit_code, 0);
  auto r = Exo("rig compile " + ShellQuote(rig) + " -o " + ShellQuote(exo));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  WriteText(dir / "bend.pose.json", json{{"joints", {{"nodes[2]", {{"rotation", {0, 0, std::sin(0.6), std::cos(0.6)}}}}}}}.dump());
  ExpectSamePose(dir, glb, rig, exo, "", "rest");
  for (const std::string anim : {"bend", "step", "cubic"})
    for (const double t : {0.25, 0.5, 0.9}) ExpectSamePose(dir, glb, rig, exo, "--animation " + anim + " --time " + std::to_string(t), anim);
  ExpectSamePose(dir, glb, rig, exo, "--pose " + ShellQuote(dir / "bend.pose.json"), "pose");
  ExpectSamePose(dir, glb, rig, exo, "--animation 0 --time 1.5 --pose " + ShellQuote(dir / "bend.pose.json"), "anim-pose");
  // exo rig info reads it.
  r = Exo("rig info " + ShellQuote(exo));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("compiled rig, format version 5"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("animations: 3 (\"bend\", \"step\", \"cubic\")"), std::string::npos) << r.output;
  r = Exo("rig info --json " + ShellQuote(exo));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json j = json::parse(r.output);
  EXPECT_EQ(j["vertices"], 658);
  EXPECT_EQ(j["layers"].size(), 4u);
  // Counts in the summary lines are in words: "1 layer", "4 layers".
  r = Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(dir / "again.rig.json"));
  EXPECT_NE(r.output.find("again.rig.json: 4 layers for "), std::string::npos) << r.output;
  json one = json::parse(ReadText(rig));
  one["layers"] = json::array({one["layers"][0]});
  WriteText(dir / "one.rig.json", one.dump());
  r = Exo("rig compile " + ShellQuote(dir / "one.rig.json") + " -o " + ShellQuote(dir / "one.exo"));
  EXPECT_NE(r.output.find("one.exo: 4 joints, 658 vertices, 1 layer, 3 animations, "), std::string::npos) << r.output;
  // A character with no rig: skeleton, skin and animations; poses like `exo pose CHAR.glb`.
  const fs::path plain = dir / "arm-plain.exo";
  r = Exo("rig compile " + ShellQuote(glb) + " -o " + ShellQuote(plain));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExpectSamePose(dir, glb, "", plain, "--animation bend --time 0.7", "plain");
}

// A closed box cage [lo, hi] of n[0]·n[1]·n[2] cells' boundary points, quads outward, as rig JSON.
json GridBoxCage(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, const std::array<int, 3>& n) {
  std::map<std::array<int, 3>, int> index;
  json positions = json::array(), faces = json::array();
  auto point = [&](std::array<int, 3> g) {
    auto [it, added] = index.try_emplace(g, static_cast<int>(index.size()));
    if (added) {
      json p = json::array();
      for (int d = 0; d < 3; ++d) p.push_back(lo[d] + (hi[d] - lo[d]) * g[static_cast<std::size_t>(d)] / n[static_cast<std::size_t>(d)]);
      positions.push_back(p);
    }
    return it->second;
  };
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    for (int side = 0; side < 2; ++side)
      for (int i = 0; i < n[static_cast<std::size_t>(b)]; ++i)
        for (int j = 0; j < n[static_cast<std::size_t>(c)]; ++j) {
          std::array<int, 4> q;
          const int corner[4][2] = {{i, j}, {i + 1, j}, {i + 1, j + 1}, {i, j + 1}};
          for (int k = 0; k < 4; ++k) {
            std::array<int, 3> g{};
            g[static_cast<std::size_t>(a)] = side ? n[static_cast<std::size_t>(a)] : 0;
            g[static_cast<std::size_t>(b)] = corner[k][0];
            g[static_cast<std::size_t>(c)] = corner[k][1];
            q[static_cast<std::size_t>(k)] = point(g);
          }
          if (!side) std::swap(q[1], q[3]);  // b × c is +a: reversed on the low side
          faces.push_back(q);
        }
  }
  return {{"positions", positions}, {"faces", faces}};
}

// A cage layer bound compressed ("tolerance" > 0) goes into the compiled rig as it is, and the
// compiled rig poses byte for byte like its JSON source.
TEST(RigAssetCli, ACompressedCageLayerPosesByteForByteCompiled) {
  const fs::path dir = TempDir("rig_asset_cli_cage");
  const fs::path glb = dir / "arm.glb", rig = dir / "arm.rig.json", exo = dir / "arm.exo";
  fs::copy_file(GltfAsset("arm.glb"), glb);
  ASSERT_EQ(Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(rig)).exit_code, 0);
  json def = json::parse(ReadText(rig));
  // 74 cage points around the elbow (the arm runs along x, radius ~0.1). The cage holds a few
  // hundred of the arm's 658 vertices, too few for the compressed layout to pay below a coarse
  // budget (its Vᵀ is 74 floats a rank): 0.2 of the cage's size.
  def["layers"].push_back({{"name", "elbow_cage"}, {"kind", "cage"}, {"joint", "elbow"}, {"level", 1}, {"tolerance", 0.2},
                           {"cage", GridBoxCage({0.3, -0.14, -0.14}, {0.8, 0.14, 0.14}, {8, 2, 2})}});
  WriteText(rig, def.dump(1));
  auto r = Exo("rig compile " + ShellQuote(rig) + " -o " + ShellQuote(exo));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string bytes = ReadText(exo);
  rig::RigAsset asset;
  std::string why;
  ASSERT_TRUE(rig::ReadRigAsset(std::as_bytes(std::span<const char>(bytes.data(), bytes.size())), &asset, &why)) << why;
  const core::CageTable* cage = nullptr;
  for (const rig::RigLayer& l : asset.rig.layers)
    if (l.cage) cage = l.cage.get();
  ASSERT_NE(cage, nullptr);
  EXPECT_EQ(cage->cage_point_count(), 74u);
  ASSERT_TRUE(cage->compressed());
  std::size_t low_rank = 0;
  for (int rank : cage->region_rank) low_rank += rank >= 0;
  EXPECT_GT(low_rank, 0u) << ::testing::PrintToString(cage->region_rank);
  // exo rig info reports the layout, of the compiled rig and of its source alike.
  for (const fs::path& file : {exo, rig}) {
    SCOPED_TRACE(file.filename().string());
    r = Exo("rig info --json " + ShellQuote(file));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const json info = json::parse(r.output);
    const json& table = info["layers"].back()["table"];
    EXPECT_EQ(info["layers"].back()["name"], "elbow_cage");
    EXPECT_EQ(table["layout"], "compressed") << table.dump();
    EXPECT_EQ(table["bytes"].get<std::size_t>(), cage->bytes());
    EXPECT_EQ(table["regions"].get<std::size_t>(), cage->region_rank.size());
    EXPECT_EQ(table["exact_regions"].get<std::size_t>(), cage->region_rank.size() - low_rank);
    int max_rank = 0;
    for (int rank : cage->region_rank) max_rank = std::max(max_rank, rank);
    EXPECT_EQ(table["max_rank"].get<int>(), max_rank);
    EXPECT_EQ(info["layers"][0]["table"]["layout"], "ffd");
    r = Exo("rig info " + ShellQuote(file));
    EXPECT_NE(r.output.find("compressed table "), std::string::npos) << r.output;
  }
  WriteText(dir / "bend.pose.json", json{{"joints", {{"nodes[2]", {{"rotation", {0, 0, std::sin(0.6), std::cos(0.6)}}}}}}}.dump());
  ExpectSamePose(dir, glb, rig, exo, "", "rest");
  for (const double t : {0.25, 0.9}) ExpectSamePose(dir, glb, rig, exo, "--animation bend --time " + std::to_string(t), "bend");
  ExpectSamePose(dir, glb, rig, exo, "--pose " + ShellQuote(dir / "bend.pose.json"), "pose");
}

TEST(RigAssetCli, TheCompiledFoxPosesByteForByteLikeItsSource) {
  EXO_NEED_SHARED();
  const fs::path dir = TempDir("rig_asset_cli_fox");
  const fs::path glb = dir / "Fox.glb", rig = dir / "Fox.rig.json", exo = dir / "Fox.exo";
  fs::copy_file(SharedDir() / "assets/Fox/glTF-Binary/Fox.glb", glb);
  ASSERT_EQ(Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(rig)).exit_code, 0);
  auto r = Exo("rig compile " + ShellQuote(rig) + " -o " + ShellQuote(exo));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExpectSamePose(dir, glb, rig, exo, "", "rest");
  for (const std::string anim : {"Survey", "Walk", "Run"}) ExpectSamePose(dir, glb, rig, exo, "--animation " + anim + " --time 0.45", anim);
  const fs::path plain = dir / "Fox-plain.exo";
  ASSERT_EQ(Exo("rig compile " + ShellQuote(glb) + " -o " + ShellQuote(plain)).exit_code, 0);
  ExpectSamePose(dir, glb, "", plain, "--animation Walk --time 0.3", "plain");
}

TEST(RigAssetCli, BadCompiledRigsExitTwoWithAReasonAndCompileKeepsTheOldFile) {
  const fs::path dir = TempDir("rig_asset_cli_bad");
  const fs::path glb = dir / "arm.glb", exo = dir / "arm.exo", out = dir / "out.obj";
  fs::copy_file(GltfAsset("arm.glb"), glb);
  ASSERT_EQ(Exo("rig compile " + ShellQuote(glb) + " -o " + ShellQuote(exo)).exit_code, 0);
  const std::string good = ReadText(exo);
  // A corrupt byte.
  std::string bytes = good;
  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x20);
  WriteText(dir / "corrupt.exo", bytes);
  auto r = Exo("pose " + ShellQuote(dir / "corrupt.exo") + " -o " + ShellQuote(out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("corrupt.exo: header: checksum mismatch"), std::string::npos) << r.output;
  // Truncated.
  WriteText(dir / "short.exo", good.substr(0, good.size() - 9));
  r = Exo("rig info " + ShellQuote(dir / "short.exo"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("short.exo: header: truncated"), std::string::npos) << r.output;
  // Another format version (resealed so that only the version differs) names both versions.
  bytes = good;
  const std::uint32_t v = 7;
  std::memcpy(bytes.data() + 8, &v, 4);
  const std::uint64_t sum = rig::RigAssetChecksum(std::as_bytes(std::span<const char>(bytes.data(), bytes.size())));
  std::memcpy(bytes.data() + 56, &sum, 8);
  WriteText(dir / "v7.exo", bytes);
  r = Exo("pose " + ShellQuote(dir / "v7.exo") + " -o " + ShellQuote(out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("v7.exo: header: format version 7, this build reads version 5"), std::string::npos) << r.output;
  // Not a compiled rig at all.
  r = Exo("pose " + ShellQuote(dir / "missing.exo") + " -o " + ShellQuote(out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_FALSE(fs::exists(out));
  // --rig and --skinning belong to glTF files.
  r = Exo("pose " + ShellQuote(exo) + " --skinning dqs -o " + ShellQuote(out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("a compiled rig holds its skinning"), std::string::npos) << r.output;
  r = Exo("pose " + ShellQuote(exo) + " --rig " + ShellQuote(dir / "x.rig.json") + " -o " + ShellQuote(out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("a compiled rig holds its rig"), std::string::npos) << r.output;
  // An unknown animation lists the compiled rig's.
  r = Exo("pose " + ShellQuote(exo) + " --animation dance -o " + ShellQuote(out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("no animation \"dance\" (animations: 0 \"bend\", 1 \"step\", 2 \"cubic\")"), std::string::npos) << r.output;
  // A failed compile (a rig file naming a joint the character lacks) keeps the old output.
  WriteText(dir / "bad.rig.json", json{{"schema_version", 1},
                                       {"character", "arm.glb"},
                                       {"character_sha256", std::string(64, '0')},
                                       {"layers", json::array()}}
                                      .dump());
  r = Exo("rig compile " + ShellQuote(dir / "bad.rig.json") + " -o " + ShellQuote(exo));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("character_sha256"), std::string::npos) << r.output;
  EXPECT_EQ(ReadText(exo), good);
}

}  // namespace
}  // namespace exo::test
