// exo/core/offline/polyline_bind.h — binding polyline deformation (exo/core/polyline.h): the
// closest rest segment of each vertex, its t and offset, or its wedge weight at a joint.
#pragma once

#include <span>
#include <string>

#include "exo/core/mesh.h"
#include "exo/core/polyline.h"

namespace exo::core {

/// True when `rest` (#P by 3) is a usable polyline (≥ 2 points, no zero-length segment, finite);
/// else false with a reason naming the first bad point or segment (`segment 2 (points 2, 3) has
/// zero length`).
bool IsValidPolyline(std::span<const Vec3f> rest, std::string* error);

/// Binds positions to a checked rest polyline (O(#V·#P), in double precision): the closest
/// segment (the first on ties), t and o = p − (A + t(B − A)); where the closest point is a joint J
/// and p lies beyond segment a and before segment b (the outer side of the bend), the wedge
/// weight w = θa/(θa + θb) and e = p − J (polyline.h).
/// @param[in] positions #V by 3, world
PolylineBinding BindPolyline(std::span<const Vec3f> positions, std::span<const Vec3f> rest);

}  // namespace exo::core
