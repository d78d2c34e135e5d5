// End-to-end tests of `exo rig info` and `exo pose --rig/--pose` on the tube character of the glTF
// tests: exit codes, messages naming the file and the JSON path, outputs that keep the old file on
// error, and the rig's result against the plain skinning of `exo pose`.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>

#include "exo/core/offline/obj.h"
#include "exo/rig/offline/rig_file.h"
#include "gltf_builder.h"
#include "test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct Tube {
  fs::path dir, glb;
};

Tube MakeTube(const std::string& name) {
  Tube t;
  t.dir = TempDir(name);
  t.glb = t.dir / "tube.glb";
  TubeOptions o;
  o.rings = 41;
  o.around = 16;
  TubeCharacter(o).Write(t.glb);
  return t;
}

json Box(double y0, double y1, std::vector<int> divisions) {
  return {{"origin", {-0.25, y0, -0.25}}, {"axes", {{0, 0, 0.5}, {0.5, 0, 0}, {0, y1 - y0, 0}}}, {"divisions", divisions}};
}

// A rig of the tube written by hand: a joint lattice at joint2 with a creasing muscle, a bone
// lattice on joint1.
json TubeRig(const Tube& t) {
  return {{"schema_version", 1},
          {"character", "tube.glb"},
          {"character_sha256", rig::Sha256FileHex(t.glb)},
          {"layers",
           {{{"name", "knee"},
             {"kind", "joint_lattice"},
             {"joint", "joint2"},
             {"lattice", Box(0.75, 1.25, {2, 2, 8})},
             {"muscles", {{{"name", "creasing"}, {"value", 0.3}}}}},
            {{"name", "shin"}, {"kind", "bone_lattice"}, {"joint", "joint1"}, {"lattice", Box(0.55, 0.95, {2, 2, 5})}}}}};
}

fs::path Write(const fs::path& p, const json& j) {
  WriteText(p, j.dump(2));
  return p;
}

core::ObjMesh Obj(const fs::path& p) { return core::ReadObj(p); }

float MaxDistance(const core::Mesh& a, const core::Mesh& b) {
  EXPECT_EQ(a.vertex_count(), b.vertex_count());
  if (a.vertex_count() != b.vertex_count()) return 1e30f;
  return (a.positions - b.positions).rowwise().norm().maxCoeff();
}

TEST(RigCli, InfoReportsTheLayers) {
  const Tube t = MakeTube("rig_cli_info");
  const fs::path rig = Write(t.dir / "tube.rig.json", TubeRig(t));
  const auto text = Exo("rig info " + ShellQuote(rig));
  ASSERT_EQ(text.exit_code, 0) << text.output;
  EXPECT_NE(text.output.find("knee  joint_lattice  81 points"), std::string::npos) << text.output;
  EXPECT_NE(text.output.find("shin  bone_lattice  54 points"), std::string::npos) << text.output;
  EXPECT_NE(text.output.find("bind time: "), std::string::npos) << text.output;
  const auto r = Exo("rig info --json " + ShellQuote(rig));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json j = json::parse(r.output);
  ASSERT_EQ(j["layers"].size(), 2u);
  EXPECT_EQ(j["control_points"].get<int>(), 81 + 54);
  EXPECT_EQ(j["layers"][0]["control_points"].get<int>(), 81);
  EXPECT_GT(j["layers"][0]["vertices"].get<int>(), 0);
  EXPECT_GT(j["layers"][0]["table_bytes"].get<int>(), 0);
  EXPECT_EQ(j["layers"][0]["table"]["layout"], "ffd");
  EXPECT_EQ(j["layers"][0]["table"]["bytes"], j["layers"][0]["table_bytes"]);
  // The layers' tables are part of the rig, counted the same way everywhere.
  EXPECT_EQ(j["table_bytes"].get<long>(), j["layers"][0]["table_bytes"].get<long>() + j["layers"][1]["table_bytes"].get<long>());
  EXPECT_LT(j["table_bytes"].get<long>(), j["rig_bytes"].get<long>());
  EXPECT_EQ(j["vertices"].get<int>(), 41 * 16 + 16);  // the two primitives share a ring
  EXPECT_LT(j["skin_only"].get<int>(), j["vertices"].get<int>());
}

TEST(RigCli, PoseWithARigIsTheRestMeshAtRestAndDiffersFromSkinningWhenBent) {
  const Tube t = MakeTube("rig_cli_pose");
  const fs::path rig = Write(t.dir / "tube.rig.json", TubeRig(t));
  const fs::path plain_rest = t.dir / "plain_rest.obj", rig_rest = t.dir / "rig_rest.obj";
  const fs::path plain_bent = t.dir / "plain_bent.obj", rig_bent = t.dir / "rig_bent.obj";
  ASSERT_EQ(Exo("pose " + ShellQuote(t.glb) + " -o " + ShellQuote(plain_rest)).exit_code, 0);
  auto r = Exo("pose " + ShellQuote(t.glb) + " --rig " + ShellQuote(rig) + " -o " + ShellQuote(rig_rest));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const core::ObjMesh a = Obj(plain_rest), b = Obj(rig_rest);
  EXPECT_LT(MaxDistance(a, b), 1e-5f);
  // The same OBJ layout: groups, faces.
  ASSERT_EQ(a.groups.size(), b.groups.size());
  for (std::size_t g = 0; g < a.groups.size(); ++g) {
    EXPECT_EQ(a.groups[g].name, b.groups[g].name);
    EXPECT_EQ(a.groups[g].first_face, b.groups[g].first_face);
  }
  EXPECT_EQ(a.face_vertices, b.face_vertices);
  EXPECT_TRUE(b.has_normals());
  // At a bent frame the lattices change the skin (the crease muscle, the chain correction).
  ASSERT_EQ(Exo("pose " + ShellQuote(t.glb) + " --time 0.25 -o " + ShellQuote(plain_bent)).exit_code, 0);
  r = Exo("pose " + ShellQuote(t.glb) + " --rig " + ShellQuote(rig) + " --animation bend --time 0.25 -o " + ShellQuote(rig_bent));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const float d = MaxDistance(Obj(plain_bent), Obj(rig_bent));
  EXPECT_GT(d, 1e-3f);
  EXPECT_LT(d, 0.2f);  // and stay near it: no explosion
}

TEST(RigCli, PoseFilesWorkWithAndWithoutARig) {
  const Tube t = MakeTube("rig_cli_posefile");
  const fs::path rig = Write(t.dir / "tube.rig.json", TubeRig(t));
  const double s = std::sin(0.25), c = std::cos(0.25);
  const fs::path pose = Write(t.dir / "bend.pose.json", {{"joints", {{"joint2", {{"rotation", {0, 0, s, c}}}}}}});
  const fs::path rest = t.dir / "rest.obj", posed = t.dir / "posed.obj", rigged = t.dir / "rigged.obj";
  ASSERT_EQ(Exo("pose " + ShellQuote(t.glb) + " -o " + ShellQuote(rest)).exit_code, 0);
  auto r = Exo("pose " + ShellQuote(t.glb) + " --pose " + ShellQuote(pose) + " -o " + ShellQuote(posed));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const core::Mesh a = Obj(rest), b = Obj(posed);
  // Rotating joint2 (y = 1) by 0.5 rad about Z moves the tip (y = 2) by about 2·sin(0.25); the
  // vertices below joint1 stay.
  EXPECT_NEAR(MaxDistance(a, b), 2.0 * std::sin(0.25), 0.05);
  for (Eigen::Index v = 0; v < a.positions.rows(); ++v)
    if (a.positions(v, 1) < 0.45f) {
      EXPECT_EQ((a.positions.row(v) - b.positions.row(v)).norm(), 0.0f) << v;
    }
  r = Exo("pose " + ShellQuote(t.glb) + " --rig " + ShellQuote(rig) + " --pose " + ShellQuote(pose) + " -o " + ShellQuote(rigged));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const float d = MaxDistance(b, Obj(rigged));
  EXPECT_GT(d, 1e-4f);
  EXPECT_LT(d, 0.2f);
  // The same joint as nodes[N], its glTF node index (node 3: the mesh is node 0, joint0 node 1).
  const fs::path by_index = Write(t.dir / "index.pose.json", {{"joints", {{"nodes[3]", {{"rotation", {0, 0, s, c}}}}}}});
  const fs::path posed_index = t.dir / "posed_index.obj";
  r = Exo("pose " + ShellQuote(t.glb) + " --pose " + ShellQuote(by_index) + " -o " + ShellQuote(posed_index));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(MaxDistance(b, Obj(posed_index)), 0.0f);
}

TEST(RigCli, BadInputExitsTwoNamingTheFileAndPlaceAndKeepsTheOldOutput) {
  const Tube t = MakeTube("rig_cli_errors");
  const fs::path out = t.dir / "out.obj";
  struct Case {
    const char* what;
    std::string args;
    std::string expected;
  };
  json unknown_joint = TubeRig(t);
  unknown_joint["layers"][1]["joint"] = "forearm_L";
  const fs::path bad_joint = Write(t.dir / "joint.rig.json", unknown_joint);
  json bad_margin = TubeRig(t);
  bad_margin["layers"][0]["margin"] = 0.9;
  const fs::path bad_range = Write(t.dir / "range.rig.json", bad_margin);
  json changed = TubeRig(t);
  changed["character_sha256"] = std::string(64, '0');
  const fs::path changed_rig = Write(t.dir / "changed.rig.json", changed);
  const fs::path short_rotation = Write(t.dir / "short.pose.json", {{"joints", {{"joint1", {{"rotation", {0, 0, 1}}}}}}});
  const fs::path unknown_pose_joint = Write(t.dir / "unknown.pose.json", {{"joints", {{"forearm_L", {{"scale", {1, 1, 1}}}}}}});
  const fs::path bad_index_pose = Write(t.dir / "index.pose.json", {{"joints", {{"nodes[999]", {{"scale", {1, 1, 1}}}}}}});
  json bad_index = TubeRig(t);
  bad_index["layers"][0]["joint"] = "nodes[999]";
  const fs::path bad_index_rig = Write(t.dir / "index.rig.json", bad_index);
  const fs::path pose_field = Write(t.dir / "field.pose.json", {{"joints", {{"joint1", {{"rotate", {0, 0, 0, 1}}}}}}});
  const fs::path good_rig = Write(t.dir / "good.rig.json", TubeRig(t));
  const std::string glb = ShellQuote(t.glb), o = " -o " + ShellQuote(out);
  const std::vector<Case> cases = {
      {"unknown joint", "pose " + glb + " --rig " + ShellQuote(bad_joint) + o,
       bad_joint.string() + ": layers[1].joint: no node named \"forearm_L\""},
      {"out of range", "pose " + glb + " --rig " + ShellQuote(bad_range) + o, bad_range.string() + ": layers[0].margin: must be in (0, 0.5]"},
      {"changed character", "pose " + glb + " --rig " + ShellQuote(changed_rig) + o,
       changed_rig.string() + ": character_sha256: "},
      {"missing rig", "pose " + glb + " --rig " + ShellQuote(t.dir / "none.rig.json") + o, "none.rig.json"},
      {"short rotation", "pose " + glb + " --pose " + ShellQuote(short_rotation) + o,
       short_rotation.string() + ": joints.joint1.rotation: expected an array of 4 numbers"},
      {"unknown pose joint", "pose " + glb + " --pose " + ShellQuote(unknown_pose_joint) + o,
       unknown_pose_joint.string() + ": joints.forearm_L: no node named \"forearm_L\""},
      {"no such node index in a pose", "pose " + glb + " --pose " + ShellQuote(bad_index_pose) + o,
       bad_index_pose.string() + ": joints.nodes[999]: no node nodes[999] (the character has 5 nodes)"},
      {"no such node index in a rig", "pose " + glb + " --rig " + ShellQuote(bad_index_rig) + o,
       bad_index_rig.string() + ": layers[0].joint: no node nodes[999]"},
      {"unknown pose field", "pose " + glb + " --rig " + ShellQuote(good_rig) + " --pose " + ShellQuote(pose_field) + o,
       pose_field.string() + ": joints.joint1.rotate: unknown field"},
      {"skinning with a rig", "pose " + glb + " --rig " + ShellQuote(good_rig) + " --skinning dqs" + o, "excludes"},
      {"rig info of a bad rig", "rig info " + ShellQuote(bad_joint), bad_joint.string() + ": layers[1].joint: no node named"},
      {"rig info of no file", "rig info " + ShellQuote(t.dir / "none.rig.json"), "none.rig.json"},
  };
  for (const Case& c : cases) {
    WriteText(out, "old");
    const auto r = Exo(c.args);
    EXPECT_EQ(r.exit_code, 2) << c.what << ": " << r.output;
    EXPECT_NE(r.output.find(c.expected), std::string::npos) << c.what << ": " << r.output;
    EXPECT_EQ(ReadText(out), "old") << c.what;
  }
  // --allow-changed-character binds anyway, with a warning.
  const auto r = Exo("pose " + glb + " --rig " + ShellQuote(changed_rig) + " --allow-changed-character" + o);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("warning"), std::string::npos) << r.output;
  EXPECT_NE(ReadText(out), "old");
  EXPECT_EQ(Exo("rig info --allow-changed-character " + ShellQuote(changed_rig)).exit_code, 0);
}

TEST(RigCli, InitWritesARigThatLoadsAndIsTheRestMeshAtRest) {
  const Tube t = MakeTube("rig_cli_init");
  const fs::path rig = t.dir / "sub" / "tube.rig.json";
  fs::create_directories(rig.parent_path());
  auto r = Exo("rig init " + ShellQuote(t.glb) + " -o " + ShellQuote(rig));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("joint_lattice"), std::string::npos) << r.output;
  const json j = json::parse(ReadText(rig));
  EXPECT_EQ(j["character"], "../tube.glb");  // relative to the rig file
  EXPECT_EQ(j["character_sha256"], rig::Sha256FileHex(t.glb));
  EXPECT_GE(j["layers"].size(), 3u);
  r = Exo("rig info --json " + ShellQuote(rig));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const fs::path plain = t.dir / "plain.obj", rigged = t.dir / "rigged.obj";
  ASSERT_EQ(Exo("pose " + ShellQuote(t.glb) + " -o " + ShellQuote(plain)).exit_code, 0);
  r = Exo("pose " + ShellQuote(t.glb) + " --rig " + ShellQuote(rig) + " -o " + ShellQuote(rigged));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_LT(MaxDistance(Obj(plain), Obj(rigged)), 2e-6f * 2.0f);
  // --joints restricts the layers; an unknown joint exits 2 and keeps the old file.
  const std::string before = ReadText(rig);
  r = Exo("rig init " + ShellQuote(t.glb) + " --joints joint2,forearm_L -o " + ShellQuote(rig));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--joints: no node named \"forearm_L\""), std::string::npos) << r.output;
  EXPECT_EQ(ReadText(rig), before);
  r = Exo("rig init " + ShellQuote(t.glb) + " --joints joint2 -o " + ShellQuote(rig));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const json written = json::parse(ReadText(rig));  // (a temporary would die before the loop)
  ASSERT_FALSE(written["layers"].empty());
  for (const auto& l : written["layers"]) EXPECT_EQ(l["joint"], "joint2");
}

TEST(RigCli, InitBuildsCagesWhereAJointHasSeveralSkinnedChildrenUnlessNoCages) {
  EXO_NEED_SHARED();
  const fs::path dir = TempDir("rig_cli_init_cages");
  const fs::path glb = SharedDir() / "assets/RiggedFigure/glTF-Binary/RiggedFigure.glb";
  const fs::path with = dir / "with.rig.json", without = dir / "without.rig.json";
  auto r = Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(with));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("torso_joint_1_cage: cage of 26 vertices, 24 faces, level 1"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("torso_joint_3_cage: cage of"), std::string::npos) << r.output;
  auto cages = [](const fs::path& rig) {
    std::vector<std::string> joints;
    const json j = json::parse(ReadText(rig));  // (a temporary would die before the loop)
    for (const auto& l : j["layers"])
      if (l["kind"] == "cage") joints.push_back(l["joint"]);
    return joints;
  };
  EXPECT_EQ(cages(with), (std::vector<std::string>{"torso_joint_1", "torso_joint_3"}));
  r = Exo("rig init " + ShellQuote(glb) + " --no-cages -o " + ShellQuote(without));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find(": cage"), std::string::npos) << r.output;
  EXPECT_TRUE(cages(without).empty());
  // Both load, and at rest both are the rest mesh.
  const fs::path plain = dir / "plain.obj";
  ASSERT_EQ(Exo("pose " + ShellQuote(glb) + " -o " + ShellQuote(plain)).exit_code, 0);
  for (const fs::path& rig : {with, without}) {
    r = Exo("rig info " + ShellQuote(rig));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const fs::path rigged = dir / (rig.stem().string() + ".obj");
    r = Exo("pose " + ShellQuote(glb) + " --rig " + ShellQuote(rig) + " -o " + ShellQuote(rigged));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_LT(MaxDistance(Obj(plain), Obj(rigged)), 1e-5f) << rig;
  }
}

}  // namespace
}  // namespace exo::test
