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

/// Binds positions to a checked rest polyline (in double precision): the closest segment (the
/// first on ties), t and o = p − (A + t(B − A)); where the closest point is a joint J and p lies
/// beyond segment a and before segment b (the outer side of the bend), the wedge weight
/// w = θa/(θa + θb) and e = p − J (polyline.h). From 16 segments on, the closest segment is found
/// through a bounding volume hierarchy over the segments (O(#V log #S) for a mesh around the
/// polyline), bit for bit the binding of the scan over every segment (BindPolylineReference).
/// @param[in] positions #V by 3, world
PolylineBinding BindPolyline(std::span<const Vec3f> positions, std::span<const Vec3f> rest);

/// The same binding by testing every segment for every vertex (O(#V·#S)): the reference.
PolylineBinding BindPolylineReference(std::span<const Vec3f> positions, std::span<const Vec3f> rest);

/// Either way: through the hierarchy (use_bvh) or the scan.
PolylineBinding BindPolylineWith(std::span<const Vec3f> positions, std::span<const Vec3f> rest, bool use_bvh);

}  // namespace exo::core
