// exo/rig/scene.h — a loaded character: node hierarchy, meshes, skins, morph targets, animations,
// and the caller-owned pose that evaluates it at a time.
//
// This is the runtime form of a glTF file (exo/rig/offline/gltf.h loads it). Every glTF node is a
// joint of `skeleton`; meshes hang from joints through instances. World space is glTF's.
// Skinned primitives are deformed in world space as glTF requires,
//   v_world = Σ_i w_i (world_from_joint_i · joint_from_bind_i) v,
// ignoring the transform of the node the mesh hangs from; unskinned primitives take their node's
// world transform. Morph targets apply first, in the mesh's own frame.
//
// Typical use (a viewer's frame):
//   rig::ScenePose pose;  pose.Resize(scene);                  // once
//   rig::EvaluatePose(scene, &scene.animations[0], t, pose);   // per frame: sample + world + skins
//   rig::DeformPrimitive(scene, pose, instance, p, rig::SkinningMethod::kLinear, positions, &normals, pool);
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "exo/core/mesh.h"
#include "exo/core/parallel.h"
#include "exo/rig/animation.h"
#include "exo/rig/skeleton.h"
#include "exo/rig/skinning.h"

namespace exo::rig {

/// One glTF primitive, triangulated.
struct Primitive {
  core::Points3f positions;  ///< #V by 3 bind positions (the mesh's frame)
  core::Points3f normals;    ///< #V by 3 unit normals, or 0 rows
  Eigen::Matrix<float, Eigen::Dynamic, 4, Eigen::RowMajor> tangents;   ///< #V by 4, or 0 rows
  Eigen::Matrix<float, Eigen::Dynamic, 2, Eigen::RowMajor> texcoords;   ///< #V by 2 TEXCOORD_0, or 0 rows
  Eigen::Matrix<float, Eigen::Dynamic, 2, Eigen::RowMajor> texcoords1;  ///< #V by 2 TEXCOORD_1, or 0 rows
  /// #V by 4 COLOR_0 as linear RGBA in [0, 1] (VEC3 colours get alpha 1, normalised integers are
  /// converted), or 0 rows.
  Eigen::Matrix<float, Eigen::Dynamic, 4, Eigen::RowMajor> colors;
  std::vector<std::uint32_t> triangles;  ///< #F·3 vertex indices (strips and fans converted)
  std::int32_t mode = 4;                 ///< the glTF mode read (4 triangles, 5 strip, 6 fan; others: no triangles)
  std::int32_t influences = 0;           ///< K: 0 unskinned, 4 or 8
  std::vector<std::uint16_t> joints;     ///< #V by K indices into the skin's joints
  std::vector<float> weights;            ///< #V by K, rows sum to 1 (normalised by the loader)
  std::int32_t target_count = 0;         ///< #T morph targets
  /// #T·#V by 3 POSITION deltas, target-major: target t, vertex v at row t·#V + v (zeros when a
  /// target has no POSITION). The layout MorphJob takes.
  core::Points3f morph_positions;
  core::Points3f morph_normals;          ///< #T·#V by 3 NORMAL deltas, or 0 rows
  std::int32_t material = -1;            ///< glTF material index, or -1

  std::int32_t vertex_count() const { return static_cast<std::int32_t>(positions.rows()); }
  std::int32_t triangle_count() const { return static_cast<std::int32_t>(triangles.size() / 3); }
};

struct SceneMesh {
  std::string name;
  std::vector<Primitive> primitives;
  std::vector<float> default_weights;  ///< glTF mesh.weights (may be empty)
  std::int32_t target_count() const {
    return primitives.empty() ? 0 : primitives[0].target_count;
  }
};

struct Skin {
  std::string name;
  std::vector<std::int32_t> joints;              ///< #S skeleton joint indices
  std::vector<Eigen::Matrix4f> joint_from_bind;  ///< #S inverse bind matrices (identity when absent)
  std::int32_t skeleton = -1;                    ///< glTF skin.skeleton as a joint index, or -1
  std::int32_t matrix_offset = 0;                ///< where its matrices start in ScenePose::skin_matrices
};

/// A node of the default scene that carries a mesh.
struct MeshInstance {
  std::string name;             ///< the node's name, or "node_N" (N = glTF node index)
  std::int32_t joint = 0;       ///< the node, as a skeleton joint
  std::int32_t mesh = 0;        ///< index into Scene::meshes
  std::int32_t skin = -1;       ///< index into Scene::skins, or -1
  std::int32_t weights_offset = 0;  ///< its morph weights in ScenePose::weights
  std::int32_t weight_count = 0;    ///< = meshes[mesh].target_count()
};

struct SceneInfo {
  std::string name;
  std::vector<std::int32_t> roots;  ///< glTF node indices
};

struct Scene {
  Skeleton skeleton;            ///< every glTF node, parents first (default scene's nodes first)
  std::vector<std::int32_t> joint_of_node;  ///< #nodes: glTF node index → joint
  std::vector<std::int32_t> node_of_joint;  ///< #J: joint → glTF node index
  std::vector<std::int32_t> node_mesh;      ///< #nodes: glTF mesh index or -1
  std::vector<std::int32_t> node_skin;      ///< #nodes: glTF skin index or -1
  std::vector<SceneMesh> meshes;            ///< all glTF meshes, in file order
  std::vector<Skin> skins;                  ///< all glTF skins, in file order
  std::vector<Animation> animations;        ///< all glTF animations, in file order
  std::vector<MeshInstance> instances;      ///< mesh nodes of the default scene, depth-first order
  std::vector<SceneInfo> scenes;            ///< glTF scenes
  std::int32_t default_scene = -1;          ///< glTF `scene` (0 when absent and scenes exist)
  /// Morph weights of all instances at rest, in glTF's precedence: node.weights, else
  /// mesh.weights, else 0 (animations override them per frame).
  std::vector<float> rest_weights;

  std::int32_t skin_matrix_count() const;
  /// Index of the animation named `name_or_index` (a name, or a decimal index); -1 if none.
  std::int32_t FindAnimation(const std::string& name_or_index) const;
};

/// Caller-owned evaluation state of a scene. Resize once; evaluation then allocates nothing.
struct ScenePose {
  std::vector<Transform> locals;                  ///< #J parent_from_joint
  std::vector<Eigen::Matrix4f> world_from_joint;  ///< #J
  std::vector<float> weights;                     ///< morph weights (Scene::rest_weights layout)
  std::vector<Eigen::Matrix4f> skin_matrices;     ///< Σ#S world_from_bind, per skin at Skin::matrix_offset
  std::vector<DualQuatJoint> skin_dual_quats;     ///< Σ#S, the same as dual quaternions
  SamplingCursor cursor;
  const Animation* cursor_animation = nullptr;

  void Resize(const Scene& scene);
  /// Sets locals to the rest pose and weights to the rest weights.
  void SetRest(const Scene& scene);
};

/// The rest pose, then `animation` (may be null: rest pose) sampled at `time`, then UpdatePose.
void EvaluatePose(const Scene& scene, const Animation* animation, float time, ScenePose& pose);
/// Recomputes world_from_joint, skin_matrices and skin_dual_quats from pose.locals (after editing
/// them by hand).
void UpdatePose(const Scene& scene, ScenePose& pose);

/// Scratch space for DeformPrimitive, reused between calls.
struct DeformScratch {
  core::Points3f positions, normals;
};

/// World-space positions (and normals when out_normals is not null and the primitive has normals)
/// of primitive `primitive` of instance `instance` at `pose`: morph, then skin or node transform.
/// Outputs are resized to #V by 3 (no allocation when already that size).
void DeformPrimitive(const Scene& scene, const ScenePose& pose, std::int32_t instance,
                     std::int32_t primitive, SkinningMethod method, core::Points3f& out_positions,
                     core::Points3f* out_normals, core::TaskRunner& runner,
                     DeformScratch* scratch = nullptr);

/// Where one primitive of one instance lies in the PosedMesh layout.
struct PosedMeshPart {
  std::int32_t instance = 0;      ///< index into Scene::instances
  std::int32_t primitive = 0;     ///< index into the instance's mesh's primitives
  std::int32_t first_vertex = 0;  ///< its vertices are [first_vertex, first_vertex + vertex_count)
  std::int32_t vertex_count = 0;
  std::int32_t first_face = 0;    ///< its triangles are faces [first_face, first_face + face_count)
  std::int32_t face_count = 0;
  std::int32_t material = -1;     ///< glTF material index, or -1
};

/// A scene laid out once as one mesh (PosedMesh's layout), then posed again and again into the
/// same buffers: a viewer's frame re-poses without rebuilding topology or allocating.
struct PosedMeshLayout {
  /// Faces; positions #V by 3 and, when every primitive has normals, normals #V by 3 (their
  /// values are PoseMesh's). The OBJ groups of the parts: rig::SceneObjMesh (offline).
  core::Mesh mesh;
  std::vector<PosedMeshPart> parts;  ///< one per primitive, in layout order
  /// #V by 2 TEXCOORD_0 (zeros for the vertices of primitives without), or 0 rows when no primitive has them.
  Eigen::Matrix<float, Eigen::Dynamic, 2, Eigen::RowMajor> texcoords;
  DeformScratch scratch;  ///< PoseMesh's morph scratch

  /// The first part's material that is not -1, or -1.
  std::int32_t first_material() const;
};

/// The layout of every primitive of every instance: instances in depth-first scene order,
/// primitives in order, one after the other.
PosedMeshLayout LayOutPosedMesh(const Scene& scene);
/// Writes layout.mesh positions (and normals when it has them) at `pose`: each primitive through
/// DeformPrimitive's morph and skin, straight into its rows. Allocates nothing once the scratch
/// has grown to the largest morphed primitive.
void PoseMesh(const Scene& scene, const ScenePose& pose, SkinningMethod method, core::TaskRunner& runner,
              PosedMeshLayout& layout);

/// Every primitive of every instance at `pose` as one mesh: an `o <instance name>_p<k>` group per
/// primitive, instances in depth-first scene order, primitives in order; normals when all have them.
/// (LayOutPosedMesh + PoseMesh, the mesh only.)
core::Mesh PosedMesh(const Scene& scene, const ScenePose& pose, SkinningMethod method,
                     core::TaskRunner& runner);

}  // namespace exo::rig
