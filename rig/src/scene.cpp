#include "exo/rig/scene.h"

#include <algorithm>
#include <cstdlib>
#include <span>
#include <utility>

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

namespace {

/// DeformPrimitive into caller-sized outputs: #V positions, and #V normals or none.
void DeformPrimitiveInto(const Scene& scene, const ScenePose& pose, const MeshInstance& inst, const Primitive& prim,
                         SkinningMethod method, std::span<Vec3f> out_positions, std::span<Vec3f> out_normals,
                         core::TaskRunner& runner, DeformScratch& s) {
  const std::size_t n = out_positions.size();
  const bool normals = !out_normals.empty();

  // 1. Morph targets, in the mesh's frame.
  std::span<const Vec3f> src_p = core::AsSpan(prim.positions);
  std::span<const Vec3f> src_n = core::AsSpan(prim.normals);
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
    src_p = core::AsSpan(std::as_const(s.positions));
    src_n = core::AsSpan(std::as_const(s.normals));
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
    job.in_positions = src_p;
    job.out_positions = out_positions;
    if (normals) {
      job.in_normals = src_n;
      job.out_normals = out_normals;
    }
    core::RunParallel(job, runner);
  } else {
    const Eigen::Matrix4f& m = pose.world_from_joint[static_cast<std::size_t>(inst.joint)];
    const Eigen::Matrix3f a = m.topLeftCorner<3, 3>();
    const Eigen::Vector3f tr = m.topRightCorner<3, 1>();
    const Eigen::Matrix3f cof = core::Cofactor(a);
    for (std::size_t v = 0; v < n; ++v) {
      out_positions[v] = a * src_p[v] + tr;
      if (normals) out_normals[v] = core::SafeNormalized(Vec3f(cof * src_n[v]));
    }
  }
}

}  // namespace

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
  DeformScratch local_scratch;
  DeformPrimitiveInto(scene, pose, inst, prim, method, core::AsSpan(out_positions),
                      normals ? core::AsSpan(*out_normals) : std::span<Vec3f>(), runner,
                      scratch ? *scratch : local_scratch);
}

std::int32_t PosedMeshLayout::first_material() const {
  for (const PosedMeshPart& p : parts)
    if (p.material >= 0) return p.material;
  return -1;
}

PosedMeshLayout LayOutPosedMesh(const Scene& scene) {
  PosedMeshLayout layout;
  core::Mesh& mesh = layout.mesh;
  std::size_t total = 0;
  bool all_normals = true, any_texcoords = false;
  for (const MeshInstance& inst : scene.instances)
    for (const Primitive& p : scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives) {
      total += static_cast<std::size_t>(p.vertex_count());
      all_normals = all_normals && p.normals.rows() == p.positions.rows();
      any_texcoords = any_texcoords || (p.texcoords.rows() == p.positions.rows() && p.vertex_count() > 0);
    }
  const Eigen::Index nv = static_cast<Eigen::Index>(total);
  mesh.positions.setZero(nv, 3);
  if (all_normals && total > 0) mesh.normals.setZero(nv, 3);
  if (any_texcoords) layout.texcoords.setZero(nv, 2);
  std::int32_t base = 0;
  for (std::size_t i = 0; i < scene.instances.size(); ++i) {
    const MeshInstance& inst = scene.instances[i];
    const SceneMesh& sm = scene.meshes[static_cast<std::size_t>(inst.mesh)];
    for (std::size_t p = 0; p < sm.primitives.size(); ++p) {
      const Primitive& prim = sm.primitives[p];
      PosedMeshPart part;
      part.instance = static_cast<std::int32_t>(i);
      part.primitive = static_cast<std::int32_t>(p);
      part.first_vertex = base;
      part.vertex_count = prim.vertex_count();
      part.first_face = mesh.face_count();
      part.material = prim.material;
      for (std::size_t f = 0; f + 2 < prim.triangles.size(); f += 3) {
        const std::int32_t c[3] = {base + static_cast<std::int32_t>(prim.triangles[f]),
                                   base + static_cast<std::int32_t>(prim.triangles[f + 1]),
                                   base + static_cast<std::int32_t>(prim.triangles[f + 2])};
        mesh.AddFace(c);
      }
      if (any_texcoords && prim.texcoords.rows() == prim.positions.rows())
        layout.texcoords.middleRows(base, prim.vertex_count()) = prim.texcoords;
      part.face_count = mesh.face_count() - part.first_face;
      layout.parts.push_back(part);
      base += prim.vertex_count();
    }
  }
  return layout;
}

void PoseMesh(const Scene& scene, const ScenePose& pose, SkinningMethod method, core::TaskRunner& runner,
              PosedMeshLayout& layout) {
  std::span<Vec3f> positions = core::AsSpan(layout.mesh.positions);
  std::span<Vec3f> normals = layout.mesh.has_normals() ? core::AsSpan(layout.mesh.normals) : std::span<Vec3f>();
  for (const PosedMeshPart& part : layout.parts) {
    if (part.vertex_count == 0) continue;
    const MeshInstance& inst = scene.instances[static_cast<std::size_t>(part.instance)];
    const Primitive& prim =
        scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives[static_cast<std::size_t>(part.primitive)];
    const std::size_t first = static_cast<std::size_t>(part.first_vertex), n = static_cast<std::size_t>(part.vertex_count);
    DeformPrimitiveInto(scene, pose, inst, prim, method, positions.subspan(first, n),
                        normals.empty() ? std::span<Vec3f>() : normals.subspan(first, n), runner, layout.scratch);
  }
}

core::Mesh PosedMesh(const Scene& scene, const ScenePose& pose, SkinningMethod method, core::TaskRunner& runner) {
  PosedMeshLayout layout = LayOutPosedMesh(scene);
  PoseMesh(scene, pose, method, runner, layout);
  return std::move(layout.mesh);
}

}  // namespace exo::rig
