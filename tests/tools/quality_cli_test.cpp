// `exo quality` end to end on the bundled arm (assets/gltf/arm.glb): LBS and DQS blocks in text
// and JSON, the 90° elbow bend of "bend" at t = 1 (LBS collapses the inside of the bend more
// than DQS), the rest pose at the animation's end (every ratio 1), and bad input (exit 2, the
// file named).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <fstream>

#include "test_util.h"

namespace exo::test {
namespace {

nlohmann::json QualityJson(const std::string& args) {
  const auto r = Exo("quality " + ShellQuote(GltfAsset("arm.glb")) + " " + args + " --json");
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
    ASSERT_EQ(q[m]["distance"]["joints"].size(), 1u) << m;
    EXPECT_EQ(q[m]["distance"]["joints"][0]["joint"], "elbow") << m;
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

}  // namespace
}  // namespace exo::test
