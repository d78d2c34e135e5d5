// exo/core/offline/cage_deformer.h — what a bound "cage" spec entry deforms with.
//
// A cage entry (docs/deform-spec.md, "cage") is a coarse closed polygon cage (rest positions from
// its "cage" OBJ), deformed coarse points (from its "deformed" OBJ, or the rest points plus its
// "displacements"), refined by Catmull-Clark to "level" (RefineCage: Q = S·P). Tools that draw or
// edit the cage (exo-viewer) read them here instead of re-reading the files and re-refining.
#pragma once

#include <Eigen/Core>

#include <filesystem>
#include <optional>
#include <span>
#include <vector>

#include "exo/core/mesh.h"
#include "exo/core/offline/deformer.h"

namespace exo::core {

struct BoundCage {
  Mesh rest_cage;                          ///< the coarse cage: #C by 3 rest positions (world), its polygon faces
  std::vector<Vec3f> deformed_points;      ///< #C coarse points the deformer applies, P' (world)
  int level = 0;                           ///< Catmull-Clark refinement level
  Points3f refined_rest;                   ///< #R by 3: Q = S·P, the refined rest cage (world)
  Points3f refined_deformed;               ///< #R by 3: Q' = S·P', the refined deformed cage (world)
  std::vector<Eigen::Vector3i> refined_triangles;  ///< #T triangles of the refined cage (indices into #R)
  bool has_displacements = false;          ///< the entry gives "displacements" (relative to the rest cage)
  std::filesystem::path deformed_file;     ///< the entry's "deformed" OBJ (absolute positions), when it has one
};

/// The cage of `d` when it is a bound cage entry; std::nullopt for other deformers or before Bind.
std::optional<BoundCage> BoundCageOf(const Deformer& d);

/// The coarse points a bound cage entry applies, P' = rest + displacement (float, the same sum as
/// the entry's own "displacements" reading), without binding again (the binding depends on the
/// rest cage only). False (nothing changed) for other deformers, before Bind, or when the count
/// is not #C or a value is not finite. Then DeformStack::Run(rest, runner, nullptr, i + 1) for an
/// entry i applies it.
/// @param displacements #C displacements from the rest cage, world
bool SetCageDeformedPoints(Deformer& d, std::span<const Eigen::Vector3d> displacements);

struct Cage;
/// Reads the `"creases": [[a, b, sharpness], ...]` and `"corners": [[v, sharpness], ...]` of
/// `node` (a cage entry or its `NAME.cage.json` sidecar) into `cage`, checking every vertex
/// against cage.mesh and every crease against its edges, every sharpness >= 0.
/// @throws InputError naming the JSON path.
void ReadCageTags(const SpecNode& node, Cage& cage);

}  // namespace exo::core
