// Fitting targets that are not OBJ files: a glTF morph target of the character by name
// (exo/rig/offline/fit.h). No Ceres here.
#include <set>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/fit.h"
#include "gltf_model.h"

namespace exo::rig {

std::vector<std::vector<std::string>> ReadMorphTargetNames(const std::filesystem::path& gltf) {
  std::vector<std::string> warnings;
  const gltf::Document doc = gltf::ReadDocument(gltf, false, &warnings);
  std::vector<std::vector<std::string>> out;
  for (const gltf::Mesh& m : doc.meshes) out.push_back(m.target_names);
  return out;
}

std::vector<Eigen::Vector3d> MorphTargetShape(const Scene& scene, std::span<const std::vector<std::string>> target_names,
                                              std::span<const Transform> locals, const std::string& name, double weight,
                                              SkinningMethod method, core::TaskRunner& runner, const std::string& where) {
  if (locals.size() != static_cast<std::size_t>(scene.skeleton.joint_count()))
    throw core::InputError(where + ": the pose does not fit the character's skeleton");
  ScenePose pose;
  pose.Resize(scene);
  pose.locals.assign(locals.begin(), locals.end());
  std::fill(pose.weights.begin(), pose.weights.end(), 0.0f);
  bool found = false;
  std::set<std::string> known;
  for (const MeshInstance& inst : scene.instances) {
    const auto m = static_cast<std::size_t>(inst.mesh);
    if (m >= target_names.size()) continue;
    const std::vector<std::string>& names = target_names[m];
    for (std::size_t t = 0; t < names.size() && t < static_cast<std::size_t>(inst.weight_count); ++t) {
      known.insert(names[t]);
      if (names[t] != name) continue;
      pose.weights[static_cast<std::size_t>(inst.weights_offset) + t] = static_cast<float>(weight);
      found = true;
    }
  }
  if (!found) {
    std::string list;
    for (const std::string& n : known) list += (list.empty() ? "\"" : ", \"") + n + "\"";
    throw core::InputError(where + ": the character has no morph target named \"" + name + "\" (" +
                           (list.empty() ? std::string("it has no named morph targets: mesh.extras.targetNames") : "it has " + list) + ")");
  }
  UpdatePose(scene, pose);
  PosedMeshLayout layout = LayOutPosedMesh(scene);
  PoseMesh(scene, pose, method, runner, layout);
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(layout.mesh.positions.rows()));
  for (std::size_t v = 0; v < out.size(); ++v) out[v] = layout.mesh.positions.row(static_cast<Eigen::Index>(v)).transpose().cast<double>();
  return out;
}

}  // namespace exo::rig
