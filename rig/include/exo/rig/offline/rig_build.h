// exo/rig/offline/rig_build.h — binding a rig definition to a character, once, at its rest pose.
//
// BuildRig gathers the character's skin (every primitive of every mesh instance of the default
// scene, in exo pose's order), binds each enabled layer of the definition to the rest skin (FFD
// lattices with BindFfd, cages through OpenSubdiv and mean value coordinates, polylines), derives
// control point attachments and muscle bases, and the blend weights of every vertex. The result is
// the immutable runtime exo::rig::Rig (rig.h).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "exo/core/parallel.h"
#include "exo/rig/offline/rig_definition.h"
#include "exo/rig/rig.h"
#include "exo/rig/scene.h"

namespace exo::rig {

struct RigBuildOptions {
  /// Called with (layer index, layer count) as layers are bound (from the calling thread).
  std::function<void(std::size_t, std::size_t)> progress;
  /// Reuse the bindings of `previous` (a rig BuildRig made for the same character: its
  /// Rig::build_cache) for layers whose binding inputs did not change: a resolution or extent edit
  /// of one layer rebinds that layer only. A layer's binding inputs are its rig file entry without
  /// what only moves or drives its control points (name, enabled, muscles, secondary,
  /// point_offsets, attachments, correction, contact, preserve_volume, volume_tolerance,
  /// blend_start, blend_end, displacements), and the character's rest skin, skin weights and
  /// rest skeleton. A reused layer has the same β and the same table (cages and polylines: the
  /// same shared table; lattices: the same FFD parameters and cells, sent to the slots of this
  /// build). May be null.
  const Rig* previous = nullptr;
  /// Not read (the previous rig's build cache holds what is compared); kept for callers that set it.
  const RigDefinition* previous_definition = nullptr;
};

/// What the build did, per layer (`exo rig info`).
struct RigLayerSummary {
  std::string name;
  std::string kind;
  std::size_t control_points = 0;
  std::size_t vertices = 0;          ///< skin vertices the layer reaches (β > 0)
  std::size_t vertices_full = 0;     ///< of them, those with β = 1
  std::size_t table_bytes = 0;
  double bind_seconds = 0.0;
  bool reused = false;               ///< binding taken from RigBuildOptions::previous
};
struct RigBuildSummary {
  std::vector<RigLayerSummary> layers;
  std::size_t vertices = 0;          ///< #V of the character
  std::size_t skin_only = 0;         ///< vertices no layer reaches
  std::size_t blended = 0;           ///< vertices the blend stage writes
  std::size_t bytes = 0;             ///< Rig::bytes()
  double seconds = 0.0;
};

/// Binds `definition` to `scene` at its rest pose.
/// @throws core::InputError naming definition.source and the JSON path of the offending field
///   (`rig.json: layers[3].joint: no node named "forearm_L"`, `layers[1]: no skin vertex inside the
///   lattice`, cages that are not closed, attachments that do not sum to 1, ...).
Rig BuildRig(const Scene& scene, const RigDefinition& definition, const RigBuildOptions& options,
             core::TaskRunner& runner, RigBuildSummary* summary = nullptr);

/// The character's skin as the rig sees it (every primitive of every instance, world rest
/// positions): what BuildRig binds, and what tools measure against.
struct RigSkinInput {
  std::vector<core::Vec3f> rest_positions;   ///< #V
  std::vector<std::uint32_t> triangles;      ///< #F·3
  std::vector<RigPrimitive> primitives;
};
RigSkinInput GatherRigSkin(const Scene& scene);

}  // namespace exo::rig
