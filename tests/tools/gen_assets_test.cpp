// exo-gen-assets: a fresh run writes exactly the committed files of assets/ (byte for byte), so the
// bundled meshes and glTF characters cannot drift from their recipe in tools/gen/.
#include <gtest/gtest.h>

#include <set>

#include "test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;

TEST(GenAssets, ARunReproducesTheCommittedFilesByteForByte) {
  const fs::path dir = TempDir("gen_assets");
  const RunResult r = ::exo::test::Run(ShellQuote(BinDir() / "exo-gen-assets") + " " + ShellQuote(dir / "out"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::set<std::string> written;
  for (const auto& e : fs::recursive_directory_iterator(dir / "out"))
    if (e.is_regular_file()) written.insert(fs::relative(e.path(), dir / "out").generic_string());
  // Every bundled asset the recipe makes, glTF characters included.
  for (const char* f : {"arm.obj", "sphere.obj", "arm_cage.obj", "arm_cage.cage.json", "arm_cage_bent.obj", "gltf/arm.glb",
                        "gltf/morph_blob.gltf", "gltf/two_skins.glb", "gltf/figure.glb"})
    EXPECT_EQ(written.count(f), 1u) << f << " was not written";
  for (const std::string& f : written) {
    SCOPED_TRACE(f);
    const fs::path committed = AssetsDir() / f;
    ASSERT_TRUE(fs::exists(committed)) << "exo-gen-assets writes " << f << " but assets/ has no such file";
    const std::string a = ReadText(dir / "out" / f), b = ReadText(committed);
    ASSERT_EQ(a.size(), b.size()) << "re-run exo-gen-assets assets and commit the result";
    std::size_t first = 0;
    while (first < a.size() && a[first] == b[first]) ++first;
    EXPECT_EQ(first, a.size()) << "first differing byte at offset " << first << " (re-run exo-gen-assets assets)";
  }
  // And every file of assets/gltf/ comes from the recipe.
  for (const auto& e : fs::directory_iterator(AssetsDir() / "gltf"))
    EXPECT_EQ(written.count("gltf/" + e.path().filename().string()), 1u) << e.path() << " is not made by exo-gen-assets";
}

// The generator refuses bad usage with exit 2.
TEST(GenAssets, UsageErrorsExitTwo) {
  const RunResult r = ::exo::test::Run(ShellQuote(BinDir() / "exo-gen-assets"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("usage: exo-gen-assets OUT_DIR"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace exo::test
