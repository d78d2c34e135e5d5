// viewer/app/lattice.h — the FFD lattices of a spec, for drawing, picking and dragging.
//
// The `ffd` spec entry (docs/deform-spec.md) is a lattice (origin, axes, divisions, basis,
// degree; origin and axes default to the bounding box of the mesh as it reaches the entry) with
// control points given absolutely (`control_points`) or as `displacements` from the rest lattice,
// then moved by the least-norm direct-manipulation solve of its `constraints`. The viewer takes that
// lattice from the bound deformer (core::BoundLatticeOf) to draw its control grid, and writes edits
// back as new `displacements` (or `control_points`).
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <span>
#include <string>
#include <vector>

#include "app/control_points.h"
#include "exo/core/ffd.h"
#include "exo/core/mesh.h"

namespace exo::viewer {

struct LatticeView : ControlPointSet {
  core::FfdLattice lattice;  ///< origin, axes, divisions, basis, degree (world)

  /// The spec key that sets the control points (ControlPointSet::Value of them).
  std::string Key() const { return absolute ? "control_points" : "displacements"; }
};

/// Direct manipulation (Hsu, Hughes & Kaufman 1992): the control points after the least-norm
/// move ΔP = B⁺ΔQ that takes `point` (embedded at rest) to `target`, through core::ManipulateFfd.
std::vector<core::Vec3f> ManipulatedControlPoints(const LatticeView& view, const Eigen::Vector3d& point,
                                                  const Eigen::Vector3d& target);

}  // namespace exo::viewer
