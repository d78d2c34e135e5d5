// viewer/app/control_points.h — the control points of a spec entry that the viewer draws, picks
// and drags: the control grid of an `ffd` lattice (app/lattice.h) or the coarse control mesh of a
// `cage` (app/cage.h). Selection, box selection, drags and their overlays work on this base, so
// they serve both; each kind says how an edit of its points is written back to the spec.
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <span>
#include <utility>
#include <vector>

#include "exo/core/mesh.h"

namespace exo::viewer {

struct ControlPointSet {
  enum class Kind { kLattice, kCage };
  Kind kind = Kind::kLattice;
  int deformer = -1;                        ///< index of the entry in the spec's "deformers"
  std::vector<core::Vec3f> rest_points;     ///< #P rest control points, world
  std::vector<core::Vec3f> control_points;  ///< #P control points as the deformer uses them, world
  std::vector<std::array<int, 2>> edges;    ///< #E lines of the control net (pairs of point indices)
  bool absolute = false;                    ///< the entry gives absolute points (else displacements)

  /// The spec edit that sets the control points to `points` (#P): a JSON pointer into `spec` (the
  /// whole spec document) and the value to put there.
  ///  - lattice: `/deformers/i/displacements` (points − rest), or `/deformers/i/control_points`
  ///    when the entry gives absolute points;
  ///  - cage: the whole entry `/deformers/i`, with `displacements` (points − rest cage) replacing
  ///    a `deformed` file (so a continuous drag is one pointer, one undo step, from the first move).
  std::pair<nlohmann::json::json_pointer, nlohmann::json> Edit(const nlohmann::json& spec,
                                                               std::span<const core::Vec3f> points) const;
  /// `points` as a JSON list of [x, y, z]: displacements from the rest points, or absolute.
  nlohmann::json Value(std::span<const core::Vec3f> points) const;
};

}  // namespace exo::viewer
