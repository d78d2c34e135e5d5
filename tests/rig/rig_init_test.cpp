// The automatic rig (`exo rig init`): on the tube arm and on every skinned character of the shared
// assets it loads, builds, gives the rest mesh at the bind pose and moves rigidly with the skeleton.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <map>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/node_names.h"
#include "exo/rig/offline/procedural.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"
#include "exo/rig/rig.h"
#include "rig/rig_test_util.h"
#include "test_util.h"

namespace exo::rig {
namespace {

using core::Vec3f;

float Size(const std::vector<Vec3f>& p) {
  Vec3f lo = p[0], hi = p[0];
  for (const Vec3f& x : p) {
    lo = lo.cwiseMin(x);
    hi = hi.cwiseMax(x);
  }
  return (hi - lo).norm();
}

std::vector<Vec3f> Evaluate(const Rig& rig, const std::vector<Transform>& locals) {
  RigInstance in;
  in.Resize(rig);
  in.locals = locals;
  core::SerialRunner serial;
  EXPECT_TRUE(EvaluateRig(rig, in, 0.0, serial));
  return {in.positions().begin(), in.positions().end()};
}

// Checks the rig of `scene`: the bind pose gives the rest mesh, a rigid motion of the whole skeleton
// (every root premultiplied) moves the skin rigidly. Returns the number of layers.
std::size_t CheckInitRig(const Scene& scene, const std::string& name, const RigInitOptions& options = {},
                         std::vector<std::string>* cages = nullptr) {
  SCOPED_TRACE(name);
  core::SerialRunner serial;
  std::vector<std::string> report;
  RigDefinition def = InitRig(scene, options, &report, serial);
  for (const LayerDef& l : def.layers)
    if (l.kind == LayerDefKind::kCage && cages) cages->push_back(l.joint);
  for (const auto& line : report) EXPECT_EQ(line.find("left out"), std::string::npos) << line;
  def.character = name + ".glb";
  def.character_sha256 = std::string(64, '0');
  // Written and read back, it still builds (joints by name, every field in range).
  const RigDefinition back = ParseRigDefinition(RigDefinitionToJson(def), name + ".rig.json");
  const Rig rig = BuildRig(scene, back, {}, serial);
  const std::vector<Vec3f> rest = rig.rest_positions;
  const float size = Size(rest);
  const std::vector<Vec3f> at_rest = Evaluate(rig, scene.skeleton.rest);
  float worst = 0.0f;
  for (std::size_t v = 0; v < rest.size(); ++v) worst = std::max(worst, (at_rest[v] - rest[v]).norm());
  EXPECT_LE(worst, 1e-6f * size) << "at the bind pose";
  // A rigid motion: a rotation of 50° about an oblique axis and a translation of half the size.
  const Eigen::Quaternionf q(Eigen::AngleAxisf(0.87f, Eigen::Vector3f(1, 2, 3).normalized()));
  const Eigen::Vector3f t = Eigen::Vector3f(0.3f, -0.2f, 0.4f) * size;
  std::vector<Transform> moved = scene.skeleton.rest;
  for (std::size_t j = 0; j < moved.size(); ++j)
    if (scene.skeleton.parents[j] < 0) {
      moved[j].rotation = q * moved[j].rotation;
      moved[j].translation = q * moved[j].translation + t;
    }
  const std::vector<Vec3f> out = Evaluate(rig, moved);
  worst = 0.0f;
  for (std::size_t v = 0; v < rest.size(); ++v) worst = std::max(worst, (out[v] - (q * rest[v] + t)).norm());
  EXPECT_LE(worst, 1e-5f * size) << "under a rigid motion";
  return def.layers.size();
}

TEST(RigInit, TheTubeArmGetsJointAndBoneLatticesThatKeepItsShape) {
  const test::TubeArm arm;
  const Scene scene = test::MakeTubeArmScene(arm);
  core::SerialRunner serial;
  std::vector<std::string> report;
  const RigDefinition def = InitRig(scene, {}, &report, serial);
  std::set<std::string> names;
  for (const LayerDef& l : def.layers) names.insert(l.name);
  EXPECT_TRUE(names.count("elbow_joint")) << ::testing::PrintToString(report);
  EXPECT_TRUE(names.count("wrist_joint")) << ::testing::PrintToString(report);
  EXPECT_TRUE(names.count("shoulder_bone")) << ::testing::PrintToString(report);
  EXPECT_TRUE(names.count("elbow_bone")) << ::testing::PrintToString(report);
  // The elbow lattice is centred on the elbow, along the bone, around the tube.
  for (const LayerDef& l : def.layers)
    if (l.name == "elbow_joint") {
      const Eigen::Vector3d centre = l.lattice.origin + 0.5 * l.lattice.axes.rowwise().sum();
      EXPECT_NEAR(centre.x(), arm.elbow, 1e-6);
      EXPECT_NEAR(std::abs(l.lattice.axes.col(2).normalized().x()), 1.0, 1e-9);
      EXPECT_GE(l.lattice.axes.col(0).norm(), 2 * arm.radius);
      EXPECT_GE(l.lattice.divisions[2], 3);
    }
  EXPECT_EQ(CheckInitRig(scene, "arm"), def.layers.size());
  // --joints: only the elbow.
  RigInitOptions only;
  only.joints = {"elbow"};
  const RigDefinition elbow = InitRig(scene, only, nullptr, serial);
  for (const LayerDef& l : elbow.layers) EXPECT_EQ(l.joint, "elbow");
  EXPECT_FALSE(elbow.layers.empty());
  only.joints = {"forearm_L"};
  EXPECT_THROW((void)InitRig(scene, only, nullptr, serial), core::InputError);
}

TEST(RigInit, EverySkinnedSharedCharacterLoadsBuildsAndKeepsItsShape) {
  EXO_NEED_SHARED();
  const auto manifest = nlohmann::json::parse(::exo::test::ReadText(::exo::test::SharedDir() / "assets/manifest.json"));
  int characters = 0;
  for (const auto& entry : manifest) {
    if (entry["stats"]["skins"].get<int>() == 0) continue;
    std::string file;
    for (const auto& f : entry["files"])
      if (file.empty() && (f["path"].get<std::string>().ends_with(".glb") || f["path"].get<std::string>().ends_with(".gltf")))
        file = f["path"];
    const LoadedCharacter character = LoadGltf(::exo::test::SharedDir() / "assets" / file);
    const std::string name = entry["name"];
    std::vector<std::string> cages, none;
    const std::size_t layers = CheckInitRig(character.scene, name, {}, &cages);
    // A cage at every joint with several children that carry skin; --no-cages: none, and the
    // lattices keep the invariants alone.
    RigInitOptions no_cages;
    no_cages.cages = false;
    const std::size_t without = CheckInitRig(character.scene, name + " without cages", no_cages, &none);
    EXPECT_TRUE(none.empty()) << name;
    EXPECT_EQ(layers, without + cages.size()) << name;
    const std::map<std::string, std::vector<std::string>> expected = {
        {"Fox", {"b_Hip_01", "b_Spine02_03"}},
        {"CesiumMan", {"nodes[2]", "nodes[12]"}},
        {"RiggedFigure", {"torso_joint_1", "torso_joint_3"}},
        {"RiggedSimple", {}}};
    if (auto it = expected.find(name); it != expected.end()) {
      EXPECT_EQ(cages, it->second) << name;
    }
    // Every character with limbs gets layers, CesiumMan too (its nodes have no names: nodes[N]).
    if (name == "RiggedSimple") {
      EXPECT_GE(layers, 1u);
    }
    if (name == "RiggedFigure" || name == "Fox" || name == "CesiumMan") {
      EXPECT_GE(layers, 10u) << name;
    }
    ++characters;
  }
  EXPECT_GE(characters, 5);
}

TEST(RigInit, TheTubeFigureGetsCagesAtThePelvisAndTheChest) {
  TubeFigureOptions o;
  o.vertices = 6000;
  const Scene scene = MakeTubeFigure(o);
  core::SerialRunner serial;
  std::vector<std::string> report;
  const RigDefinition def = InitRig(scene, {}, &report, serial);
  std::vector<std::string> cages;
  for (const LayerDef& l : def.layers)
    if (l.kind == LayerDefKind::kCage) {
      cages.push_back(l.joint);
      EXPECT_EQ(l.name, l.joint + "_cage");
      EXPECT_GE(l.cage_level, 1);
      EXPECT_LE(l.cage_level, 2);
      EXPECT_EQ(l.attachments.size(), static_cast<std::size_t>(l.cage.mesh.vertex_count()));
    }
  // The pelvis (into the spine, the legs and the tail) and the chest (the neck and the arms).
  ASSERT_EQ(cages.size(), 2u) << ::testing::PrintToString(report);
  for (const std::string& c : cages) {
    const std::int32_t j = scene.skeleton.Find(c);
    ASSERT_GE(j, 0) << c;
    std::size_t kids = 0;
    for (std::int32_t k = 0; k < scene.skeleton.joint_count(); ++k) kids += scene.skeleton.parents[static_cast<std::size_t>(k)] == j;
    EXPECT_GE(kids, 3u) << c;
  }
  std::vector<std::string> again;
  CheckInitRig(scene, "figure", {}, &again);
  EXPECT_EQ(again, cages);
}

TEST(RigInit, CesiumMansUnnamedJointsAreReferredToByNodeIndex) {
  EXO_NEED_SHARED();
  const LoadedCharacter character = LoadGltf(::exo::test::SharedDir() / "assets/CesiumMan/glTF-Binary/CesiumMan.glb");
  const Scene& scene = character.scene;
  core::SerialRunner serial;
  std::vector<std::string> report;
  RigDefinition def = InitRig(scene, {}, &report, serial);
  ASSERT_GE(def.layers.size(), 10u) << ::testing::PrintToString(report);
  std::size_t joint_lattices = 0, bone_lattices = 0;
  const NodeNames nodes(scene);
  for (const LayerDef& l : def.layers) {
    if (l.kind == LayerDefKind::kJointLattice) ++joint_lattices;
    if (l.kind == LayerDefKind::kBoneLattice) ++bone_lattices;
    if (l.kind == LayerDefKind::kCage) continue;
    // Each joint is nodes[N] with N its glTF node index, and reads back to the same joint.
    ASSERT_EQ(l.joint.rfind("nodes[", 0), 0u) << l.joint;
    const std::int32_t j = nodes.Find(l.joint);
    ASSERT_GE(j, 0) << l.joint;
    EXPECT_EQ(l.joint, "nodes[" + std::to_string(scene.node_of_joint[static_cast<std::size_t>(j)]) + "]");
  }
  EXPECT_GE(joint_lattices, 6u);
  EXPECT_GE(bone_lattices, 4u);
  // Through the rig file's text and the joint check a loaded rig goes through.
  def.character = "CesiumMan.glb";
  def.character_sha256 = std::string(64, '0');
  const RigDefinition back = ParseRigDefinition(RigDefinitionToJson(def), "CesiumMan.rig.json");
  EXPECT_NO_THROW(CheckRigJoints(back, scene));
  ASSERT_EQ(back.layers.size(), def.layers.size());
  for (std::size_t i = 0; i < def.layers.size(); ++i) EXPECT_EQ(back.layers[i].joint, def.layers[i].joint);
  // --joints takes the same references.
  RigInitOptions only;
  only.joints = {def.layers[0].joint};
  const RigDefinition one = InitRig(scene, only, nullptr, serial);
  ASSERT_FALSE(one.layers.empty());
  for (const LayerDef& l : one.layers) {
    if (l.kind != LayerDefKind::kCage) {
      EXPECT_EQ(l.joint, def.layers[0].joint);
    }
  }
  only.joints = {"nodes[999]"};
  try {
    (void)InitRig(scene, only, nullptr, serial);
    ADD_FAILURE() << "no error";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--joints: no node nodes[999]"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace exo::rig
