// exo/core/offline/ffd_deformer.h — what a bound "ffd" spec entry deforms with.
//
// An ffd entry's lattice takes its origin and axes from the mesh as it reaches the entry when the
// spec leaves them out, and its control points from "control_points" or "displacements" then the
// least-norm solve of its "constraints". Tools that draw or edit the lattice (exo-viewer) read the
// result here instead of re-deriving those rules.
#pragma once

#include <optional>
#include <vector>

#include "exo/core/ffd.h"
#include "exo/core/offline/deformer.h"

namespace exo::core {

struct BoundFfdLattice {
  FfdLattice lattice;                      ///< origin, axes, divisions, basis, degree (world), defaults resolved
  std::vector<Vec3f> rest_control_points;  ///< ControlPointCount() rest control points, world
  std::vector<Vec3f> control_points;       ///< ControlPointCount() control points the deformer applies
  bool absolute = false;                   ///< the entry gives "control_points" (else "displacements")
};

/// The lattice of `d` when it is a bound ffd entry; std::nullopt for other deformers or before Bind.
std::optional<BoundFfdLattice> BoundLatticeOf(const Deformer& d);

}  // namespace exo::core
