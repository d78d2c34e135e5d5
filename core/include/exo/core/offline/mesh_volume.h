// exo/core/offline/mesh_volume.h — the closed components of a polygon mesh, their signed volumes
// and the volumes' gradients with respect to the vertices.
//
// A component is a set of faces connected through shared vertices. It is closed when every
// directed edge of its faces appears once and its reverse once (a consistently oriented
// two-manifold without border). Its signed volume is the sum over its faces' fan triangles (a, b, c)
//   V = Σ x_a·(x_b × x_c) / 6,
// positive for outward faces, and ∂V/∂x_v = Σ over the triangles containing v of (x_b × x_c)/6,
// (a, b, c) taken in the triangle's cyclic order starting at v.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "exo/core/mesh.h"

namespace exo::core {

struct ClosedComponents {
  /// Per closed component, its faces' fan triangles (vertex indices of the mesh, face order).
  std::vector<std::vector<std::array<std::int32_t, 3>>> triangles;
  /// Components (with at least one face) that are not closed.
  int open_components = 0;
};

/// The closed components of `mesh`, in the order of their first face.
ClosedComponents FindClosedComponents(const Mesh& mesh);

/// Σ x_a·(x_b × x_c) / 6 over `triangles` (double).
double SignedVolume(std::span<const std::array<std::int32_t, 3>> triangles, std::span<const Eigen::Vector3d> positions);
double SignedVolume(std::span<const std::array<std::int32_t, 3>> triangles, std::span<const Vec3f> positions);

/// Adds ∂V/∂x_v of SignedVolume to gradient[v] for every vertex of `triangles`.
/// @param[in,out] gradient #V entries (the caller zeroes them)
void AddVolumeGradient(std::span<const std::array<std::int32_t, 3>> triangles, std::span<const Eigen::Vector3d> positions,
                       std::span<Eigen::Vector3d> gradient);

}  // namespace exo::core
