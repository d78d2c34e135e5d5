// exo/rig/offline/gltf_export.h — baking an animation into a glTF any viewer plays.
//
// The output (kDense, kSparse; kSkin below) has one node per mesh instance of the default scene (named as in `exo pose`, world
// transform baked into the vertices, no skin) whose mesh keeps the primitives' indices, materials
// and every vertex attribute but the skin's (TEXCOORD_n, COLOR_n, TANGENT, _NAME; as floats) and carries one morph target per frame: target k holds
// frame_k − base for POSITION and NORMAL, base being frame 0. A STEP `weights` channel sets
// weight k to 1 and the others to 0 at t_k = k / fps (the last frame at the duration), so frame k
// is base + Δ_k = the pose at t_k, exactly what `exo pose --time t_k` writes.
//
// With a rig (BakeOptions::rig) every frame is the rig's result instead of the character's own
// skinning. Secondary motion is simulated at its own step, independent of the frame rate: from a
// reset at t = 0 the animation is sampled at every multiple of kRigSecondaryStep, its driven control
// points posed (PoseRigPoints) and stepped (StepRigSecondary); frame k takes the driven shape at
// t_k plus the secondary offsets e = P − P_driven interpolated linearly between the steps at or
// around t_k (exactly the step's state when t_k is a multiple of the step), then DeformRigSkin.
// So 30 and 60 fps give the same frames at shared times, and a rig without secondary motion gives
// at t_k exactly what `exo pose --rig --time t_k` writes.
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>

#include "exo/core/parallel.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/rig.h"

namespace exo::rig {

/// How frames are stored (docs/gltf.md, "Baking"):
///  - kDense: one morph target per frame holding every vertex (frame_k − base, float);
///  - kSparse: one morph target per frame holding only the vertices that moved more than the
///    tolerance (or whose normal turned more than the normal tolerance) from the base (glTF sparse accessors), POSITION deltas quantised to normalized
///    int16 (KHR_mesh_quantization) with a per-target scale carried by the animated weight:
///    target k stores round(Δ / s_k · 32767), weight k at frame k is s_k (s_k: the largest delta
///    component of the mesh instance's vertices at frame k), NORMAL deltas as floats Δn / s_k.
///    A vertex left out is off by at most the tolerance; a kept one by the rounding, at most
///    √3 · s_k / 65534.
///  - kSkin: the skin is kept (the default scene's node hierarchy with its rest transforms, the
///    skins' joints and inverse binds, JOINTS_n / WEIGHTS_n, bind-space positions and normals)
///    and the animation is the joints' sampled translation, rotation and scale at every frame
///    (LINEAR: at t_k exactly the sampled pose), so any glTF player's linear blend skinning
///    plays it. The source's morph targets stay morph targets 0 … T − 1 (floats, bind space) with
///    their weights sampled at every frame into the mesh node's LINEAR `weights` channel. Where
///    the baked deformation is not LBS of the morphed rest mesh (DQS, a rig) each frame k whose
///    result moves a vertex more than the
///    tolerance away from LBS, or turns its normal more than the normal tolerance from LBS's,
///    gets one corrective morph target, stored as kSparse's are: the
///    bind-space δ with L_v (p_v + δ) + t_v = x_v (p_v: the morphed bind position, x_v: the frame's result, L_v, t_v: the
///    vertex's blended skin matrix; the node's world matrix for an unskinned mesh), and
///    NORMAL δ such that cof(L_v)(n_v + δn) points along the result's normal; its LINEAR
///    weight is s_k at t_k, 0 at the other frames. A plain LBS bake has no correctives at all.
///    A skinned mesh's node becomes a root of the scene when nothing hangs from it and it is
///    no joint (glTF ignores its parents' transforms), so validators do not warn.
enum class BakeMode : std::uint8_t { kDense, kSparse, kSkin };

struct BakeOptions {
  std::int32_t animation = 0;  ///< index into Scene::animations (-1: rest pose, one frame)
  double fps = 30.0;           ///< frames per second, > 0
  SkinningMethod skinning = SkinningMethod::kLinear;
  /// When set, frames are this rig's result (bound to this character; `skinning` is unused) with
  /// its secondary motion simulated from the start of the bake (see above).
  const Rig* rig = nullptr;
  BakeMode mode = BakeMode::kDense;
  /// kSparse: a vertex whose position moved at most this far from the base (world units) stores
  /// no delta; kSkin: a vertex whose result is at most this far from LBS stores no corrective.
  /// Negative: 1e-4 of the diagonal of the first frame's bounding box.
  double tolerance = -1.0;
  /// kSparse, kSkin: a vertex is also kept when its unit normal is farther than this (the chord
  /// between unit normals, about the angle in radians) from the base's normal (kSparse) or from
  /// LBS's normal (kSkin; when the source primitive has normals), so shading follows the result
  /// too. 2 keeps vertices by position only.
  double normal_tolerance = 0.01;
  /// Encode the buffer's views (not images) with EXT_meshopt_compression (meshoptimizer's vertex
  /// codec, ATTRIBUTES mode, lossless) where that makes them smaller; the extension is then
  /// required, the decoded bytes living in a fallback buffer without data.
  bool meshopt = false;
  /// Called after each frame with (frames done, total frames). May be empty.
  std::function<void(int, int)> progress;

  bool IsValid(std::string* error) const;
};

struct BakeSummary {
  int frames = 0;                    ///< frames baked (= morph targets per primitive)
  int primitives = 0;                ///< primitives written
  double duration_in_seconds = 0.0;  ///< the animation's duration
  std::size_t bytes = 0;             ///< size of the written file
  double tolerance = 0.0;            ///< kSparse, kSkin: the tolerance used (world units)
  std::size_t deltas = 0;            ///< vertex deltas stored over all targets
  int targets = 0;                   ///< morph targets written, over all meshes
  int channels = 0;                  ///< kSkin: joint channels (translation, rotation, scale) written
  int morph_targets = 0;             ///< kSkin: the source's morph targets kept, over all meshes
};

/// Bakes `options.animation` of `character.scene` into `out` (.glb: binary; .gltf: JSON with an
/// embedded buffer; any other name is refused before any work), written atomically. Materials,
/// textures and images are copied from character.file when it can be read again, with their
/// extensions; extensionsUsed lists every extension the output carries and extensionsRequired
/// those of them the source required. @throws core::InputError.
BakeSummary BakeGltf(const LoadedCharacter& character, const BakeOptions& options, const std::filesystem::path& out,
                     core::TaskRunner& runner);

/// True when `out` ends in .glb or .gltf (in any case): the names BakeGltf writes.
bool IsBakeOutputName(const std::filesystem::path& out);

/// The time of frame k of a bake: min(k / fps, duration), and the number of frames:
/// ⌈duration·fps⌉ + 1 (1 for a zero duration).
int BakeFrameCount(double duration, double fps);
float BakeFrameTime(int frame, double duration, double fps);

}  // namespace exo::rig
