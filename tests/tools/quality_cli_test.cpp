// `exo quality` end to end on the bundled arm (assets/gltf/arm.glb): LBS and DQS blocks in text
// and JSON, the 90° elbow bend of "bend" at t = 1 (LBS collapses the inside of the bend more
// than DQS), the rest pose at the animation's end (every ratio 1), a pose file giving the same
// pose, a rig file adding a third block, and bad input (exit 2, the file named).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <fstream>

#include "exo/rig/offline/rig_file.h"

#include "test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

nlohmann::json QualityJson(const std::string& args, const fs::path& file = GltfAsset("arm.glb")) {
  const auto r = Exo("quality " + ShellQuote(file) + " " + args + " --json");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  const auto brace = r.output.find('{');
  return brace == std::string::npos ? nlohmann::json() : nlohmann::json::parse(r.output.substr(brace));
}

TEST(QualityCli, TheBentArmCollapsesMoreUnderLbsThanUnderDqs) {
  const nlohmann::json q = QualityJson("--animation bend --time 1");
  ASSERT_TRUE(q.contains("lbs") && q.contains("dqs")) << q.dump();
  EXPECT_EQ(q["animation"], "bend");
  EXPECT_EQ(q["vertices"], 41 * 16 + 2);
  EXPECT_EQ(q["triangles"], 40 * 16 * 2 + 2 * 16);
  for (const char* m : {"lbs", "dqs"}) {
    EXPECT_EQ(q[m]["volume"]["closed_components"], 1) << m;
    ASSERT_EQ(q[m]["distance"]["joints"].size(), 2u) << m;
    EXPECT_EQ(q[m]["distance"]["joints"][0]["joint"], "elbow") << m;
    EXPECT_EQ(q[m]["distance"]["joints"][1]["joint"], "wrist") << m;
    EXPECT_LT(q[m]["volume"]["min_ratio"].get<double>(), 1.0) << m;
  }
  const double lbs_min = q["lbs"]["distance"]["min_ratio"].get<double>(), dqs_min = q["dqs"]["distance"]["min_ratio"].get<double>();
  EXPECT_LT(lbs_min, 0.6);
  EXPECT_NEAR(lbs_min, 0.48, 0.04);
  EXPECT_NEAR(dqs_min, 0.70, 0.04);
  EXPECT_NEAR(q["dqs"]["distance"]["max_ratio"].get<double>(), 1.09, 0.04);
  EXPECT_LT(q["lbs"]["volume"]["min_ratio"].get<double>(), q["dqs"]["volume"]["min_ratio"].get<double>());
  // The text form has the same blocks.
  const auto text = Exo("quality " + ShellQuote(GltfAsset("arm.glb")) + " --animation bend --time 1");
  ASSERT_EQ(text.exit_code, 0) << text.output;
  EXPECT_NE(text.output.find("\nLBS\n"), std::string::npos) << text.output;
  EXPECT_NE(text.output.find("\nDQS\n"), std::string::npos) << text.output;
  EXPECT_NE(text.output.find("joint elbow: 240 vertices"), std::string::npos) << text.output;
}

TEST(QualityCli, TheEndOfBendIsTheRestPoseWithEveryRatioOne) {
  const nlohmann::json q = QualityJson("--animation bend --time 2");
  for (const char* m : {"lbs", "dqs"}) {
    EXPECT_NEAR(q[m]["volume"]["min_ratio"].get<double>(), 1.0, 1e-6) << m;
    EXPECT_NEAR(q[m]["distance"]["min_ratio"].get<double>(), 1.0, 1e-5) << m;
    EXPECT_NEAR(q[m]["distance"]["max_ratio"].get<double>(), 1.0, 1e-5) << m;
    EXPECT_EQ(q[m]["self_intersections"]["pairs"], 0) << m;
    EXPECT_LT(q[m]["dihedral"]["max_change_degrees"].get<double>(), 1e-3) << m;
  }
  // --time alone takes the first animation ("bend").
  EXPECT_EQ(QualityJson("--time 2")["animation"], "bend");
}

TEST(QualityCli, BadInputExitsTwoNamingTheFile) {
  const auto dir = TempDir("quality");
  const auto missing = dir / "missing.glb";
  auto r = Exo("quality " + ShellQuote(missing) + " --time 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("missing.glb"), std::string::npos) << r.output;
  const auto garbage = dir / "garbage.glb";
  std::ofstream(garbage) << "not a glb at all";
  r = Exo("quality " + ShellQuote(garbage) + " --time 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("garbage.glb"), std::string::npos) << r.output;
  r = Exo("quality " + ShellQuote(GltfAsset("arm.glb")) + " --animation wave --time 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("arm.glb: no animation \"wave\""), std::string::npos) << r.output;
  r = Exo("quality " + ShellQuote(GltfAsset("arm.glb")));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("arm.glb: no pose given"), std::string::npos) << r.output;
}

fs::path Write(const fs::path& p, const json& j) {
  WriteText(p, j.dump(2));
  return p;
}

// "bend" at t = 1 is a key: the elbow turned 90° about +z, the wrist 120° about +x.
json BendPose() {
  const double s45 = std::sin(M_PI / 4), c45 = std::cos(M_PI / 4), s60 = std::sin(M_PI / 3), c60 = std::cos(M_PI / 3);
  return {{"joints", {{"elbow", {{"rotation", {0, 0, s45, c45}}}}, {"wrist", {{"rotation", {s60, 0, 0, c60}}}}}}};
}

TEST(QualityCli, APoseFileMeasuresAsTheAnimationAtThatPose) {
  const fs::path dir = TempDir("quality_pose");
  const fs::path pose = Write(dir / "bend.pose.json", BendPose());
  const json by_file = QualityJson("--pose " + ShellQuote(pose)), by_animation = QualityJson("--animation bend --time 1");
  EXPECT_FALSE(by_file.contains("animation"));
  EXPECT_EQ(by_file["pose"], pose.string());
  for (const char* m : {"lbs", "dqs"}) {
    ASSERT_TRUE(by_file.contains(m)) << by_file.dump();
    EXPECT_NEAR(by_file[m]["distance"]["min_ratio"].get<double>(), by_animation[m]["distance"]["min_ratio"].get<double>(), 1e-5) << m;
    EXPECT_NEAR(by_file[m]["distance"]["max_ratio"].get<double>(), by_animation[m]["distance"]["max_ratio"].get<double>(), 1e-5) << m;
    EXPECT_NEAR(by_file[m]["volume"]["min_ratio"].get<double>(), by_animation[m]["volume"]["min_ratio"].get<double>(), 1e-6) << m;
    // The two paths' joint matrices differ in their last bits, and a pair of triangles that just
    // touch may count in one and not the other: the counts agree within two pairs (the rest pose,
    // a pose file not applied, has none of the bent arm's dozens).
    const int file_pairs = by_file[m]["self_intersections"]["pairs"].get<int>();
    const int animation_pairs = by_animation[m]["self_intersections"]["pairs"].get<int>();
    EXPECT_GT(animation_pairs, 10) << m;
    EXPECT_LE(std::abs(file_pairs - animation_pairs), 2) << m;
  }
  // Over the animation: the pose file replaces the rotations it gives (here the same as t = 1's).
  const json over = QualityJson("--animation bend --time 0.5 --pose " + ShellQuote(pose));
  EXPECT_NEAR(over["lbs"]["distance"]["min_ratio"].get<double>(), by_animation["lbs"]["distance"]["min_ratio"].get<double>(), 1e-5);
}

// A joint lattice around the elbow: a third block, at rest the rest mesh (every ratio 1).
TEST(QualityCli, ARigFileAddsARigBlock) {
  const fs::path dir = TempDir("quality_rig");
  const fs::path glb = dir / "arm.glb";
  fs::copy_file(GltfAsset("arm.glb"), glb);
  const json lattice = {{"origin", {0.35, -0.15, -0.15}}, {"axes", {{0, 0.3, 0}, {0, 0, 0.3}, {0.3, 0, 0}}}, {"divisions", {2, 2, 6}}};
  const fs::path rig = Write(dir / "arm.rig.json", {{"schema_version", 1},
                                                    {"character", "arm.glb"},
                                                    {"character_sha256", rig::Sha256FileHex(glb)},
                                                    {"layers", {{{"name", "elbow"}, {"kind", "joint_lattice"}, {"joint", "elbow"}, {"lattice", lattice}}}}});
  const json rest = QualityJson("--rig " + ShellQuote(rig) + " --animation bend --time 2", glb);
  ASSERT_TRUE(rest.contains("rig")) << rest.dump();
  EXPECT_EQ(rest["rig_file"], rig.string());
  EXPECT_NEAR(rest["rig"]["volume"]["min_ratio"].get<double>(), 1.0, 1e-5);
  EXPECT_NEAR(rest["rig"]["distance"]["min_ratio"].get<double>(), 1.0, 1e-4);
  EXPECT_NEAR(rest["rig"]["distance"]["max_ratio"].get<double>(), 1.0, 1e-4);
  EXPECT_EQ(rest["rig"]["self_intersections"]["pairs"], 0);
  const json bent = QualityJson("--rig " + ShellQuote(rig) + " --animation bend --time 1", glb);
  ASSERT_TRUE(bent.contains("rig")) << bent.dump();
  EXPECT_EQ(bent["rig"]["volume"]["closed_components"], 1);
  EXPECT_LT(bent["rig"]["distance"]["min_ratio"].get<double>(), 1.0);  // bent: no longer the rest
  const auto text = Exo("quality " + ShellQuote(glb) + " --rig " + ShellQuote(rig) + " --time 1");
  ASSERT_EQ(text.exit_code, 0) << text.output;
  EXPECT_NE(text.output.find("\nrig\n"), std::string::npos) << text.output;
  // Bad rig and pose files: exit 2 naming them.
  const fs::path bad_rig = Write(dir / "bad.rig.json", {{"schema_version", 1}, {"character", "arm.glb"}, {"layers", 3}});
  auto r = Exo("quality " + ShellQuote(glb) + " --rig " + ShellQuote(bad_rig) + " --time 1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("bad.rig.json"), std::string::npos) << r.output;
  const fs::path bad_pose = Write(dir / "bad.pose.json", {{"joints", {{"elbow", {{"rotation", {0, 0, 1}}}}}}});
  r = Exo("quality " + ShellQuote(glb) + " --pose " + ShellQuote(bad_pose));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("bad.pose.json"), std::string::npos) << r.output;
  const fs::path unknown = Write(dir / "unknown.pose.json", {{"joints", {{"forearm_L", {{"scale", {1, 1, 1}}}}}}});
  r = Exo("quality " + ShellQuote(glb) + " --pose " + ShellQuote(unknown));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("forearm_L"), std::string::npos) << r.output;
}

// A half turn of the wrist about the forearm: the wrist (a leaf joint) is measured along its bone
// carried by its own motion. LBS collapses the section to nothing (candy wrapper), DQS keeps it,
// and the automatic rig keeps at least 0.9 of it.
TEST(QualityCli, AWristTwistCollapsesUnderLbsAndNotUnderTheRig) {
  const fs::path dir = TempDir("quality_twist");
  const fs::path glb = dir / "arm.glb";
  fs::copy_file(GltfAsset("arm.glb"), glb);
  const fs::path rig = dir / "arm.rig.json";
  const auto init = Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(rig));
  ASSERT_EQ(init.exit_code, 0) << init.output;
  const fs::path pose = Write(dir / "twist.pose.json", json{{"joints", {{"wrist", {{"rotation", {1, 0, 0, 0}}}}}}});
  const json q = QualityJson("--rig " + ShellQuote(rig) + " --pose " + ShellQuote(pose), glb);
  auto wrist = [&](const char* m) {
    for (const json& j : q[m]["distance"]["joints"])
      if (j["joint"] == "wrist") return j;
    ADD_FAILURE() << m << ": no wrist in " << q.dump();
    return json();
  };
  EXPECT_LT(wrist("lbs")["min"].get<double>(), 0.1);
  EXPECT_GT(wrist("dqs")["min"].get<double>(), 0.99);
  EXPECT_GE(wrist("rig")["min"].get<double>(), 0.9);
  EXPECT_LE(wrist("rig")["max"].get<double>(), 1.1);
  EXPECT_NEAR(q["rig"]["volume"]["min_ratio"].get<double>(), 1.0, 0.02);
}

// The automatic rig of the generated arm against its quality targets: at a 90° elbow bend it
// neither collapses (min ratio ≥ 0.8; LBS keeps 0.5) nor bulges (max ≤ 1.06; DQS 1.07), at 135°
// it keeps its volume to 2 % with no triangle through another (LBS and DQS pass dozens), and
// with the volume kept exactly (volume_tolerance 0) the outside of the bend bulges more.
TEST(QualityCli, TheArmsAutomaticRigMeetsItsQualityTargetsAtTheElbow) {
  const fs::path dir = TempDir("quality_targets");
  const fs::path glb = dir / "arm.glb";
  fs::copy_file(GltfAsset("arm.glb"), glb);
  const fs::path rig = dir / "arm.rig.json";
  const auto init = Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(rig));
  ASSERT_EQ(init.exit_code, 0) << init.output;
  auto bend = [&](double degrees, const fs::path& rig_file) {
    const double h = degrees * std::acos(-1.0) / 360.0;
    const fs::path pose = Write(dir / ("bend" + std::to_string(static_cast<int>(degrees)) + ".pose.json"),
                                json{{"joints", {{"elbow", {{"rotation", {0, 0, std::sin(h), std::cos(h)}}}}}}});
    return QualityJson("--rig " + ShellQuote(rig_file) + " --pose " + ShellQuote(pose), glb);
  };
  const json q90 = bend(90, rig), q135 = bend(135, rig);
  EXPECT_GE(q90["rig"]["distance"]["min_ratio"].get<double>(), 0.8);
  EXPECT_LE(q90["rig"]["distance"]["max_ratio"].get<double>(), 1.06);
  EXPECT_LT(q90["lbs"]["distance"]["min_ratio"].get<double>(), 0.6);
  EXPECT_NEAR(q135["rig"]["volume"]["min_ratio"].get<double>(), 1.0, 0.02);
  EXPECT_EQ(q135["rig"]["self_intersections"]["pairs"], 0);
  EXPECT_GT(q135["lbs"]["self_intersections"]["pairs"].get<int>(), 10);
  EXPECT_GT(q135["dqs"]["self_intersections"]["pairs"].get<int>(), 10);
  // The same rig keeping the volume exactly: more bulge at 90°, volume to round-off.
  json exact = json::parse(std::ifstream(rig));
  for (json& l : exact["layers"])
    if (l["kind"] == "joint_lattice") l["volume_tolerance"] = 0.0;
  const fs::path exact_rig = Write(dir / "exact.rig.json", exact);
  const json e90 = bend(90, exact_rig);
  EXPECT_GT(e90["rig"]["distance"]["max_ratio"].get<double>(), q90["rig"]["distance"]["max_ratio"].get<double>());
  EXPECT_NEAR(e90["rig"]["volume"]["min_ratio"].get<double>(), 1.0, 1e-3);
  EXPECT_LT(std::abs(q90["rig"]["volume"]["min_ratio"].get<double>() - 1.0), 0.03);
}

// The generated tube figure walking (elbows at 90°, knees at 110° at t = 1): the automatic rig
// (joint and bone lattices, cages at the pelvis and the chest, the tail's chain) keeps every limb's
// volume within 1 % and passes far fewer triangles through each other than LBS.
TEST(QualityCli, TheWalkingFigureKeepsItsVolumeWithTheAutomaticRig) {
  const fs::path dir = TempDir("quality_figure");
  const fs::path glb = dir / "figure.glb";
  fs::copy_file(GltfAsset("figure.glb"), glb);
  const fs::path rig = dir / "figure.rig.json";
  const auto init = Exo("rig init " + ShellQuote(glb) + " -o " + ShellQuote(rig));
  ASSERT_EQ(init.exit_code, 0) << init.output;
  EXPECT_NE(init.output.find("cage"), std::string::npos) << init.output;
  EXPECT_NE(init.output.find("polyline"), std::string::npos) << init.output;
  const json q = QualityJson("--rig " + ShellQuote(rig) + " --animation walk --time 1", glb);
  EXPECT_EQ(q["rig"]["volume"]["closed_components"], 6);
  EXPECT_NEAR(q["rig"]["volume"]["min_ratio"].get<double>(), 1.0, 0.01);
  EXPECT_NEAR(q["rig"]["volume"]["max_ratio"].get<double>(), 1.0, 0.01);
  EXPECT_LT(q["lbs"]["volume"]["min_ratio"].get<double>(), 0.98);
  EXPECT_LT(4 * q["rig"]["self_intersections"]["pairs"].get<int>(), q["lbs"]["self_intersections"]["pairs"].get<int>());
}

}  // namespace
}  // namespace exo::test
