// exo/rig/offline/pose_file.h — pose files: joint transforms set by hand (docs/rig.md).
//
//   {"joints": {"forearm_L": {"rotation": [x, y, z, w], "translation": [x, y, z], "scale": [x, y, z]}}}
//
// glTF conventions: each transform is local to the joint's parent node, rotation a unit quaternion
// (x, y, z, w). Every field is optional; a given field replaces that part of the joint's local
// transform in the pose it is applied to (the rest pose or the sampled animation), the others stay.
// Joints are referred to as in rig files (node_names.h): by glTF node name, or as `nodes[N]`.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "exo/rig/scene.h"
#include "exo/rig/skeleton.h"
#include "exo/rig/transform.h"

namespace exo::rig {

struct JointPose {
  std::string joint;  ///< the joint's reference: its glTF node name, or nodes[N] (node_names.h)
  std::optional<Eigen::Quaternionf> rotation;
  std::optional<Eigen::Vector3f> translation;
  std::optional<Eigen::Vector3f> scale;
};

struct PoseFile {
  std::vector<JointPose> joints;  ///< in file order
  std::string source;             ///< names the file in errors
};

/// Parses and checks a pose file's text (types, counts, finite numbers, unit quaternions).
/// @throws core::InputError "source: joints.forearm_L.rotation: expected an array of 4 numbers, ...".
PoseFile ParsePoseFile(std::string_view text, const std::string& source);
PoseFile ReadPoseFile(const std::filesystem::path& file);
/// The pose file's JSON text.
std::string PoseFileToJson(const PoseFile& pose);

/// Resolves every joint reference against the scene (node_names.h: a glTF node name, or nodes[N]):
/// the skeleton joint of each entry, in file order.
/// @throws core::InputError `joints.forearm_L: no node named "forearm_L"`, `joints.nodes[999]: no node
/// nodes[999] (the character has 19 nodes)`.
std::vector<std::int32_t> CheckPoseJoints(const PoseFile& pose, const Scene& scene);
/// Replaces the given parts of the referred joints' local transforms (#J, parent_from_joint).
/// @throws core::InputError for a joint the scene does not have.
void ApplyPose(const PoseFile& pose, const Scene& scene, std::vector<Transform>& locals);

}  // namespace exo::rig
