#include "exo/core/mesh.h"

#include <cassert>

namespace exo::core {

void Mesh::AddFace(std::span<const std::int32_t> corners) {
  face_vertices.insert(face_vertices.end(), corners.begin(), corners.end());
  face_offsets.push_back(static_cast<std::int32_t>(face_vertices.size()));
}

void VertexNormals(FaceSpans faces, std::span<const Vec3f> positions, std::span<Vec3f> normals) {
  assert(positions.size() == normals.size());
  for (auto& n : normals) n.setZero();
  for (std::int32_t f = 0; f < faces.count(); ++f) {
    const auto c = faces.face(f);
    // Newell: sum over edges of p_i x p_{i+1} is twice the vector area.
    Eigen::Vector3d area = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < c.size(); ++i) {
      const Eigen::Vector3d a = positions[static_cast<std::size_t>(c[i])].cast<double>();
      const Eigen::Vector3d b = positions[static_cast<std::size_t>(c[(i + 1) % c.size()])].cast<double>();
      area += a.cross(b);
    }
    const Vec3f af = (0.5 * area).cast<float>();
    for (const std::int32_t v : c) normals[static_cast<std::size_t>(v)] += af;
  }
  for (auto& n : normals) {
    const float len = n.norm();
    n = len > 0.0f ? Vec3f(n / len) : Vec3f::Zero();
  }
}

void RecomputeNormals(Mesh& mesh) {
  mesh.normals.resize(mesh.positions.rows(), 3);
  VertexNormals(mesh.faces(), AsSpan(mesh.positions), AsSpan(mesh.normals));
}

Bounds3f ComputeBounds(std::span<const Vec3f> positions) {
  Bounds3f b;
  for (const auto& p : positions) {
    b.min = b.min.cwiseMin(p);
    b.max = b.max.cwiseMax(p);
  }
  return b;
}

}  // namespace exo::core
