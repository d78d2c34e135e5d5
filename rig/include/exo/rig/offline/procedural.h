// exo/rig/offline/procedural.h — skinned characters made in code: a tube figure (pelvis, spine,
// neck and head, two arms, two legs, a tail) at any vertex count, for benchmarks and tests that
// must not depend on a file.
//
// Every limb is a closed tube (capped cylinder) along a straight chain of joints, in glTF's rest
// space (+Y up, metres, the figure facing +Z). Joints have identity rest rotations, so a joint's
// frame is its rest position. Skin weights ramp linearly across each interior joint of a chain
// over ±blend·radius (the tube arm of the rig's tests, on every limb), at most two influences per
// vertex stored in four slots.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include "exo/rig/scene.h"

namespace exo::rig {

struct TubeFigureOptions {
  /// About how many vertices (rings spaced as the circumference is divided: square quads).
  std::size_t vertices = 20000;
  double blend = 1.0;  ///< the weight ramp across a joint: ±blend·radius of the tube there
};

/// A limb of the figure: its chain of joints (root to end joint) and its radius at the root and at
/// the end (linear between).
struct TubeFigureLimb {
  std::string name;
  std::vector<std::string> chain;
  double radius_root = 0.0, radius_end = 0.0;
};

/// The figure's limbs, in the order of their vertices in the mesh: torso (pelvis → head_end),
/// arm_L, arm_R (shoulder → elbow → wrist → hand_end), leg_L, leg_R (hip → knee → ankle →
/// foot_end), tail (tail_0 → … → tail_end). Joint names end in _L / _R for the sides.
std::vector<TubeFigureLimb> TubeFigureLimbs();

/// The figure as a one-mesh, one-skin scene (node i = joint i; the mesh on the root node).
Scene MakeTubeFigure(const TubeFigureOptions& options = {});

}  // namespace exo::rig
