// End-to-end tests of `exo deform`: exit codes, messages naming the place, atomic output.
#include <gtest/gtest.h>

#include "exo/core/offline/obj.h"
#include "test_util.h"

namespace exo::test {
namespace {

const char* kTri = "v 0 0 0\nv 1 0 1\nv 0 1 2\nf 1 2 3\n";

TEST(DeformCli, HelpAndVersion) {
  auto r = Exo("--help");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("deform"), std::string::npos);
  r = Exo("--version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("exo 0."), std::string::npos);
  r = Exo("no-such-command");
  EXPECT_EQ(r.exit_code, 2);
}

TEST(DeformCli, TaperMatchesTheFormula) {
  const auto dir = TempDir("deform_taper");
  WriteText(dir / "in.obj", kTri);
  WriteText(dir / "spec.json", R"({"deformers": [{"type": "taper"}]})");
  const auto r = Exo("deform --spec " + (dir / "spec.json").string() + " " + (dir / "in.obj").string() +
                     " " + (dir / "out.obj").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto m = core::ReadObj(dir / "out.obj");
  // Range defaults to the bounds [0, 2], scale [1, 0]: s = (2 − z)/2.
  EXPECT_FLOAT_EQ(m.positions(0, 0), 0.0f);
  EXPECT_FLOAT_EQ(m.positions(1, 0), 0.5f);
  EXPECT_FLOAT_EQ(m.positions(2, 1), 0.0f);
  EXPECT_FLOAT_EQ(m.positions(1, 2), 1.0f);
}

TEST(DeformCli, KeepsTheObjTextureCoordinatesAndGroups) {
  const auto dir = TempDir("deform_attributes");
  WriteText(dir / "in.obj",
            "mtllib skin.mtl\no body\nv 0 0 0\nv 1 0 1\nv 0 1 2\nv 1 1 2\nvt 0.25 0.5\nvt 0.75 0.5\nvt 0.5 1\n"
            "usemtl red\nf 1/1 2/2 3/3\ng back\nf 2 4 3\n");
  WriteText(dir / "spec.json", R"({"deformers": [{"type": "taper"}]})");
  const auto r = Exo("deform --spec " + (dir / "spec.json").string() + " " + (dir / "in.obj").string() + " " +
                     (dir / "out.obj").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const core::ObjMesh in = core::ReadObj(dir / "in.obj"), out = core::ReadObj(dir / "out.obj");
  EXPECT_EQ(out.texcoords, in.texcoords);
  EXPECT_EQ(out.face_texcoords, in.face_texcoords);
  ASSERT_EQ(out.groups.size(), in.groups.size());
  for (std::size_t g = 0; g < in.groups.size(); ++g) {
    EXPECT_EQ(out.groups[g].kind, in.groups[g].kind);
    EXPECT_EQ(out.groups[g].name, in.groups[g].name);
    EXPECT_EQ(out.groups[g].first_face, in.groups[g].first_face);
  }
  EXPECT_EQ(in.groups.size(), 4u);  // mtllib, o, usemtl, g
  EXPECT_NE(in.positions, out.positions);  // and the taper did move it
}

struct BadCase {
  const char* spec;
  const char* expected;
};

TEST(DeformCli, BadSpecsExitTwoNamingThePlaceAndKeepTheOutput) {
  const auto dir = TempDir("deform_bad");
  WriteText(dir / "in.obj", kTri);
  const BadCase cases[] = {
      {R"({"deformers": [{"type": "taper", "range": [1, 1]}]})", "deformers[0].range: range has zero length"},
      {R"({"deformers": [{"type": "taper", "rnage": [0, 1]}]})", "deformers[0].rnage: unknown field"},
      {R"({"deformers": [{"type": "taper"}, {"type": "taper", "scale": [1, "a"]}]})", "deformers[1].scale[1]: expected a number"},
      {R"({"deformers": [{"type": "bogus"}]})", "deformers[0].type: unknown deformer type \"bogus\""},
      {R"({"deformers": [{"type": "taper", "axis": "w"}]})", "deformers[0].axis: \"w\" is not one of"},
      {R"({"deformers": [{"type": "taper", "frame": {"x": [1,0,0], "y": [1,0,0], "z": [0,0,1]}}]})", "deformers[0].frame: axes x, y, z must be orthonormal"},
      {R"({"deformers": [{"type": "taper"}], "extra": 1})", "spec.json: extra: unknown field"},
      {R"({"deformers": [{"type": "taper",}]})", "spec.json:1:"},
      {R"({"deformers": 3})", "deformers: expected an array"},
  };
  for (const auto& c : cases) {
    WriteText(dir / "spec.json", c.spec);
    WriteText(dir / "out.obj", "previous content\n");
    const auto r = Exo("deform --spec " + (dir / "spec.json").string() + " " + (dir / "in.obj").string() +
                       " " + (dir / "out.obj").string());
    EXPECT_EQ(r.exit_code, 2) << c.spec << "\n" << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.spec << "\n" << r.output;
    EXPECT_EQ(ReadText(dir / "out.obj"), "previous content\n") << c.spec;
  }
}

TEST(DeformCli, BadMeshAndMissingFiles) {
  const auto dir = TempDir("deform_badmesh");
  WriteText(dir / "spec.json", R"({"deformers": [{"type": "taper"}]})");
  WriteText(dir / "in.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 40\n");
  auto r = Exo("deform --spec " + (dir / "spec.json").string() + " " + (dir / "in.obj").string() + " " +
               (dir / "out.obj").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("in.obj:4: face index 40 out of range (3 vertices)"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir / "out.obj"));
  r = Exo("deform --spec " + (dir / "nope.json").string() + " " + (dir / "in.obj").string() + " " +
          (dir / "out.obj").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.output.find("nope.json: cannot open"), std::string::npos) << r.output;
  // Output into a folder that does not exist: error, no crash.
  WriteText(dir / "in.obj", kTri);
  r = Exo("deform --spec " + (dir / "spec.json").string() + " " + (dir / "in.obj").string() + " " +
          (dir / "no/such/out.obj").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  // No leftover temporaries beside the output.
  for (const auto& e : std::filesystem::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
}

}  // namespace
}  // namespace exo::test
