// Pose files: parsing, errors that name the JSON path, and applying over a pose.
#include <gtest/gtest.h>

#include <cmath>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/pose_file.h"
#include "rig/rig_test_util.h"

namespace exo::rig {
namespace {

std::string ErrorOf(const std::string& text) {
  try {
    (void)ParsePoseFile(text, "bend.pose.json");
  } catch (const core::InputError& e) {
    return e.what();
  }
  return "";
}

TEST(PoseFile, ReplacesTheGivenPartsOfTheLocalTransforms) {
  const Scene scene = test::MakeTubeArmScene();
  const double s = std::sin(0.3), c = std::cos(0.3);
  const PoseFile pose = ParsePoseFile(R"({"joints": {"elbow": {"rotation": [0, 0, )" + std::to_string(s) + ", " + std::to_string(c) +
                                          R"(]}, "wrist": {"translation": [3, 1, 0], "scale": [1, 2, 1]}}})",
                                      "bend.pose.json");
  ASSERT_EQ(pose.joints.size(), 2u);
  std::vector<Transform> locals = scene.skeleton.rest;
  // Over an animated pose: the shoulder's sampled rotation stays, the elbow's is replaced.
  locals[0].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(0.1f, Eigen::Vector3f::UnitY()));
  locals[1].translation = Eigen::Vector3f(4.5f, 0, 0);
  const std::vector<Transform> before = locals;
  ApplyPose(pose, scene, locals);
  EXPECT_TRUE(locals[0].rotation.isApprox(before[0].rotation, 0.0f));
  EXPECT_TRUE(locals[1].rotation.isApprox(Eigen::Quaternionf(Eigen::AngleAxisf(0.6f, Eigen::Vector3f::UnitZ())), 1e-5f));
  EXPECT_EQ(locals[1].translation, before[1].translation);  // not given: kept
  EXPECT_EQ(locals[2].translation, Eigen::Vector3f(3, 1, 0));
  EXPECT_EQ(locals[2].scale, Eigen::Vector3f(1, 2, 1));
  EXPECT_TRUE(locals[2].rotation.isApprox(before[2].rotation, 0.0f));
  EXPECT_EQ(locals[3].translation, before[3].translation);
  // Written and read back: the same pose.
  const PoseFile back = ParsePoseFile(PoseFileToJson(pose), "again");
  ASSERT_EQ(back.joints.size(), 2u);
  EXPECT_EQ(back.joints[0].joint, "elbow");
  EXPECT_TRUE(back.joints[0].rotation->isApprox(*pose.joints[0].rotation, 1e-7f));
  EXPECT_EQ(back.joints[1].scale, pose.joints[1].scale);
  EXPECT_FALSE(back.joints[0].translation.has_value());
}

TEST(PoseFile, ErrorsNameTheFileAndTheJsonPath) {
  EXPECT_EQ(ErrorOf(R"({"joints": {}})"), "");
  EXPECT_EQ(ErrorOf(R"({"joints": {"forearm_L": {"rotation": [0, 0, 1]}}})"),
            "bend.pose.json: joints.forearm_L.rotation: expected an array of 4 numbers, got 3 elements");
  EXPECT_EQ(ErrorOf(R"({"joints": {"forearm_L": {"rotation": [0, 0, 2, 0]}}})").find("bend.pose.json: joints.forearm_L.rotation: expected a unit quaternion"), 0u);
  EXPECT_EQ(ErrorOf(R"({"joints": {"a": {"translation": [0, "1", 0]}}})"), "bend.pose.json: joints.a.translation[1]: expected a number, got a string");
  EXPECT_EQ(ErrorOf(R"({"joints": {"a": {"scales": [1, 1, 1]}}})"), "bend.pose.json: joints.a.scales: unknown field");
  EXPECT_EQ(ErrorOf(R"({"joints": {"a": [1, 1, 1]}})"), "bend.pose.json: joints.a: expected an object, got an array");
  EXPECT_EQ(ErrorOf(R"({"pose": {}})"), "bend.pose.json: joints: missing (required)");
  EXPECT_EQ(ErrorOf(R"({"joints": {}, "time": 1})"), "bend.pose.json: time: unknown field");
  const Scene scene = test::MakeTubeArmScene();
  const PoseFile pose = ParsePoseFile(R"({"joints": {"elbow": {}, "forearm_L": {"scale": [1, 1, 1]}}})", "bend.pose.json");
  std::vector<Transform> locals = scene.skeleton.rest;
  try {
    ApplyPose(pose, scene, locals);
    ADD_FAILURE() << "no error";
  } catch (const core::InputError& e) {
    EXPECT_STREQ(e.what(), "bend.pose.json: joints.forearm_L: no node named \"forearm_L\"");
  }
}

TEST(PoseFile, JointsAreReferredToByNameOrByGltfNodeIndex) {
  Scene scene = test::MakeTubeArmScene();
  scene.skeleton.names[2].clear();  // the wrist has no name: nodes[2]
  const std::string q = "[0, 0, 0.25881905, 0.96592583]";
  const PoseFile by_name = ParsePoseFile(R"({"joints": {"elbow": {"rotation": )" + q + "}}}", "a.pose.json");
  const PoseFile by_index = ParsePoseFile(R"({"joints": {"nodes[1]": {"rotation": )" + q + R"(}, "nodes[2]": {"scale": [2, 2, 2]}}})",
                                          "b.pose.json");
  std::vector<Transform> a = scene.skeleton.rest, b = scene.skeleton.rest;
  ApplyPose(by_name, scene, a);
  ApplyPose(by_index, scene, b);
  EXPECT_TRUE(b[1].rotation.isApprox(a[1].rotation, 0.0f));
  EXPECT_FALSE(b[1].rotation.isApprox(scene.skeleton.rest[1].rotation, 1e-3f));
  EXPECT_EQ(b[2].scale, Eigen::Vector3f(2, 2, 2));
  EXPECT_EQ(CheckPoseJoints(by_index, scene), (std::vector<std::int32_t>{1, 2}));
  const PoseFile bad = ParsePoseFile(R"({"joints": {"nodes[999]": {"scale": [1, 1, 1]}}})", "bad.pose.json");
  try {
    ApplyPose(bad, scene, b);
    ADD_FAILURE() << "no error";
  } catch (const core::InputError& e) {
    EXPECT_STREQ(e.what(), "bad.pose.json: joints.nodes[999]: no node nodes[999] (the character has 4 nodes)");
  }
}

}  // namespace
}  // namespace exo::rig
