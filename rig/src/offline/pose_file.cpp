#include "exo/rig/offline/pose_file.h"

#include <nlohmann/json.hpp>

#include <cmath>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/spec_node.h"
#include "exo/rig/offline/node_names.h"

namespace exo::rig {

PoseFile ParsePoseFile(std::string_view text, const std::string& source) {
  const core::SpecNode root = core::ParseSpecText(text, source);
  root.ExpectObject();
  PoseFile pose;
  pose.source = source;
  const core::SpecNode joints = root["joints"];
  joints.ExpectObject();
  for (auto it = joints.json().begin(); it != joints.json().end(); ++it) {
    const core::SpecNode j = joints[it.key()];
    j.ExpectObject();
    JointPose p;
    p.joint = it.key();
    if (auto r = j.Find("rotation")) {
      const auto q = r->Numbers(4);
      const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
      if (std::abs(norm - 1.0) > 1e-3) r->Fail("expected a unit quaternion [x, y, z, w], its length is " + std::to_string(norm));
      p.rotation = Eigen::Quaternionf(static_cast<float>(q[3] / norm), static_cast<float>(q[0] / norm),
                                      static_cast<float>(q[1] / norm), static_cast<float>(q[2] / norm));
    }
    if (auto t = j.Find("translation")) p.translation = t->Vec3().cast<float>();
    if (auto s = j.Find("scale")) p.scale = s->Vec3().cast<float>();
    j.Finish();
    pose.joints.push_back(std::move(p));
  }
  root.Finish();
  return pose;
}

PoseFile ReadPoseFile(const std::filesystem::path& file) { return ParsePoseFile(core::ReadFile(file), file.string()); }

std::string PoseFileToJson(const PoseFile& pose) {
  nlohmann::ordered_json joints = nlohmann::ordered_json::object();
  for (const JointPose& p : pose.joints) {
    nlohmann::ordered_json j = nlohmann::ordered_json::object();
    if (p.rotation) j["rotation"] = {p.rotation->x(), p.rotation->y(), p.rotation->z(), p.rotation->w()};
    if (p.translation) j["translation"] = {p.translation->x(), p.translation->y(), p.translation->z()};
    if (p.scale) j["scale"] = {p.scale->x(), p.scale->y(), p.scale->z()};
    joints[p.joint] = j;
  }
  return nlohmann::ordered_json{{"joints", joints}}.dump(2) + "\n";
}

std::vector<std::int32_t> CheckPoseJoints(const PoseFile& pose, const Scene& scene) {
  const NodeNames nodes(scene);
  std::vector<std::int32_t> joints;
  for (const JointPose& p : pose.joints) {
    std::string why;
    const std::int32_t j = nodes.Find(p.joint, &why);
    if (j < 0) throw core::InputError(pose.source + ": joints." + p.joint + ": " + why);
    joints.push_back(j);
  }
  return joints;
}

void ApplyPose(const PoseFile& pose, const Scene& scene, std::vector<Transform>& locals) {
  const std::vector<std::int32_t> joints = CheckPoseJoints(pose, scene);
  for (std::size_t i = 0; i < pose.joints.size(); ++i) {
    const JointPose& p = pose.joints[i];
    Transform& t = locals[static_cast<std::size_t>(joints[i])];
    if (p.rotation) t.rotation = *p.rotation;
    if (p.translation) t.translation = *p.translation;
    if (p.scale) t.scale = *p.scale;
  }
}

}  // namespace exo::rig
