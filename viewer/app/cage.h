// viewer/app/cage.h — the Catmull-Clark cages of a spec, for drawing, picking and dragging.
//
// The `cage` spec entry (docs/deform-spec.md, "cage") is a coarse closed polygon cage, deformed by
// a `deformed` OBJ or by `displacements`, refined with OpenSubdiv (Q = S·P) and bound with mean
// value coordinates. The viewer takes the coarse cage, its deformed points and the refined
// deformed surface from the bound deformer (core::BoundCageOf): the control points are the coarse
// cage vertices, the control net its polygon edges, and drawn with it the refined surface.
// Edits are written back as `displacements` from the rest cage (ControlPointSet::Edit).
#pragma once

#include <Eigen/Core>

#include <vector>

#include "app/control_points.h"
#include "exo/core/offline/cage_deformer.h"

namespace exo::viewer {

struct CageView : ControlPointSet {
  int level = 0;                                   ///< refinement level
  core::Points3f refined_points;                   ///< #R by 3: the refined deformed cage Q' = S·P', world
  std::vector<Eigen::Vector3i> refined_triangles;  ///< #T triangles of the refined cage
};

/// The view of a bound cage for spec entry `deformer`: points, the coarse polygon edges (each once).
CageView MakeCageView(int deformer, core::BoundCage bound);

}  // namespace exo::viewer
