#include "exo/rig/scene.h"

#include <algorithm>
#include <cstdlib>

#include "exo/core/job.h"
#include "exo/rig/morph.h"

namespace exo::rig {

std::int32_t Scene::skin_matrix_count() const {
  std::int32_t n = 0;
  for (const Skin& s : skins) n += static_cast<std::int32_t>(s.joints.size());
  return n;
}

std::int32_t Scene::FindAnimation(const std::string& key) const {
  for (std::size_t a = 0; a < animations.size(); ++a)
    if (animations[a].name == key) return static_cast<std::int32_t>(a);
  if (!key.empty() && std::all_of(key.begin(), key.end(), [](char c) { return c >= '0' && c <= '9'; }) &&
      key.size() < 9) {
    const long i = std::strtol(key.c_str(), nullptr, 10);
    if (i < static_cast<long>(animations.size())) return static_cast<std::int32_t>(i);
  }
  return -1;
}

void ScenePose::Resize(const Scene& scene) {
  const std::size_t j = static_cast<std::size_t>(scene.skeleton.joint_count());
  locals.resize(j);
  world_from_joint.resize(j);
  weights.resize(scene.rest_weights.size());
  skin_matrices.resize(static_cast<std::size_t>(scene.skin_matrix_count()));
  skin_dual_quats.resize(skin_matrices.size());
  cursor_animation = nullptr;
  cursor.keys.clear();
}

void ScenePose::SetRest(const Scene& scene) {
  std::copy(scene.skeleton.rest.begin(), scene.skeleton.rest.end(), locals.begin());
  std::copy(scene.rest_weights.begin(), scene.rest_weights.end(), weights.begin());
}

void UpdatePose(const Scene& scene, ScenePose& pose) {
  LocalToModelJob{&scene.skeleton, pose.locals, pose.world_from_joint}.Run();
  for (const Skin& skin : scene.skins) {
    for (std::size_t i = 0; i < skin.joints.size(); ++i)
      pose.skin_matrices[static_cast<std::size_t>(skin.matrix_offset) + i] =
          pose.world_from_joint[static_cast<std::size_t>(skin.joints[i])] * skin.joint_from_bind[i];
  }
  ToDualQuatJoints(pose.skin_matrices, pose.skin_dual_quats);
}

void EvaluatePose(const Scene& scene, const Animation* animation, float time, ScenePose& pose) {
  if (pose.locals.size() != static_cast<std::size_t>(scene.skeleton.joint_count())) pose.Resize(scene);
  pose.SetRest(scene);
  if (animation) {
    if (pose.cursor_animation != animation) {
      pose.cursor.Resize(*animation);
      pose.cursor_animation = animation;
    }
    SamplingJob{animation, time, &pose.cursor, pose.locals, pose.weights}.Run();
  }
  UpdatePose(scene, pose);
}

void DeformPrimitive(const Scene& scene, const ScenePose& pose, std::int32_t instance,
                     std::int32_t primitive, SkinningMethod method, core::Points3f& out_positions,
                     core::Points3f* out_normals, core::TaskRunner& runner, DeformScratch* scratch) {
  const MeshInstance& inst = scene.instances[static_cast<std::size_t>(instance)];
  const Primitive& prim = scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives[static_cast<std::size_t>(primitive)];
  const std::size_t n = static_cast<std::size_t>(prim.vertex_count());
  const bool normals = out_normals && prim.normals.rows() == prim.positions.rows() && n > 0;
  out_positions.resize(static_cast<Eigen::Index>(n), 3);
  if (normals) out_normals->resize(static_cast<Eigen::Index>(n), 3);
  else if (out_normals) out_normals->resize(0, 3);

  // 1. Morph targets, in the mesh's frame.
  DeformScratch local_scratch;
  DeformScratch& s = scratch ? *scratch : local_scratch;
  const core::Points3f* src_p = &prim.positions;
  const core::Points3f* src_n = &prim.normals;
  const std::size_t t = static_cast<std::size_t>(std::min(prim.target_count, inst.weight_count));
  const std::span<const float> w =
      std::span<const float>(pose.weights).subspan(static_cast<std::size_t>(inst.weights_offset), t);
  if (std::any_of(w.begin(), w.end(), [](float x) { return x != 0.0f; })) {
    s.positions.resize(static_cast<Eigen::Index>(n), 3);
    if (normals) s.normals.resize(static_cast<Eigen::Index>(n), 3);
    MorphJob job;
    job.weights = w;
    job.position_deltas = core::AsSpan(prim.morph_positions).first(t * n);
    if (normals && prim.morph_normals.rows() > 0) job.normal_deltas = core::AsSpan(prim.morph_normals).first(t * n);
    job.in_positions = core::AsSpan(prim.positions);
    job.out_positions = core::AsSpan(s.positions);
    if (normals) {
      job.in_normals = core::AsSpan(prim.normals);
      job.out_normals = core::AsSpan(s.normals);
    }
    core::RunParallel(job, runner);
    src_p = &s.positions;
    src_n = &s.normals;
  }

  // 2. Skin, or the node's world transform.
  if (inst.skin >= 0 && prim.influences > 0) {
    const Skin& skin = scene.skins[static_cast<std::size_t>(inst.skin)];
    const std::size_t off = static_cast<std::size_t>(skin.matrix_offset), cnt = skin.joints.size();
    SkinningJob job;
    job.method = method;
    job.world_from_bind = std::span<const Eigen::Matrix4f>(pose.skin_matrices).subspan(off, cnt);
    job.dual_quats = std::span<const DualQuatJoint>(pose.skin_dual_quats).subspan(off, cnt);
    job.influences = prim.influences;
    job.joints = prim.joints;
    job.weights = prim.weights;
    job.in_positions = core::AsSpan(*src_p);
    job.out_positions = core::AsSpan(out_positions);
    if (normals) {
      job.in_normals = core::AsSpan(*src_n);
      job.out_normals = core::AsSpan(*out_normals);
    }
    core::RunParallel(job, runner);
  } else {
    const Eigen::Matrix4f& m = pose.world_from_joint[static_cast<std::size_t>(inst.joint)];
    const Eigen::Matrix3f a = m.topLeftCorner<3, 3>();
    const Eigen::Vector3f tr = m.topRightCorner<3, 1>();
    const Eigen::Matrix3f cof = core::Cofactor(a);
    for (std::size_t v = 0; v < n; ++v) {
      const Eigen::Index r = static_cast<Eigen::Index>(v);
      out_positions.row(r) = (a * src_p->row(r).transpose() + tr).transpose();
      if (normals) out_normals->row(r) = core::SafeNormalized(cof * src_n->row(r).transpose()).transpose();
    }
  }
}

core::Mesh PosedMesh(const Scene& scene, const ScenePose& pose, SkinningMethod method, core::TaskRunner& runner) {
  core::Mesh mesh;
  std::size_t total = 0;
  bool all_normals = true;
  for (const MeshInstance& inst : scene.instances)
    for (const Primitive& p : scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives) {
      total += static_cast<std::size_t>(p.vertex_count());
      all_normals = all_normals && p.normals.rows() == p.positions.rows();
    }
  mesh.positions.resize(static_cast<Eigen::Index>(total), 3);
  if (all_normals && total > 0) mesh.normals.resize(static_cast<Eigen::Index>(total), 3);
  core::Points3f pos, nrm;
  DeformScratch scratch;
  Eigen::Index base = 0;
  for (std::size_t i = 0; i < scene.instances.size(); ++i) {
    const MeshInstance& inst = scene.instances[i];
    const SceneMesh& sm = scene.meshes[static_cast<std::size_t>(inst.mesh)];
    for (std::size_t p = 0; p < sm.primitives.size(); ++p) {
      const Primitive& prim = sm.primitives[p];
      DeformPrimitive(scene, pose, static_cast<std::int32_t>(i), static_cast<std::int32_t>(p), method, pos,
                      all_normals ? &nrm : nullptr, runner, &scratch);
      mesh.groups.push_back({'o', inst.name + "_p" + std::to_string(p), mesh.face_count()});
      const Eigen::Index nv = pos.rows();
      if (nv > 0) {
        mesh.positions.middleRows(base, nv) = pos;
        if (all_normals) mesh.normals.middleRows(base, nv) = nrm;
      }
      for (std::size_t f = 0; f + 2 < prim.triangles.size(); f += 3) {
        const std::int32_t c[3] = {static_cast<std::int32_t>(base + prim.triangles[f]),
                                   static_cast<std::int32_t>(base + prim.triangles[f + 1]),
                                   static_cast<std::int32_t>(base + prim.triangles[f + 2])};
        mesh.AddFace(c);
      }
      base += nv;
    }
  }
  return mesh;
}

}  // namespace exo::rig
