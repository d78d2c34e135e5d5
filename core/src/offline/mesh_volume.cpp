#include "exo/core/offline/mesh_volume.h"

#include <algorithm>
#include <numeric>
#include <unordered_map>

namespace exo::core {
namespace {

std::int32_t Root(std::vector<std::int32_t>& parent, std::int32_t v) {
  while (parent[static_cast<std::size_t>(v)] != v) {
    parent[static_cast<std::size_t>(v)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(v)])];
    v = parent[static_cast<std::size_t>(v)];
  }
  return v;
}

template <typename P>
double Volume(std::span<const std::array<std::int32_t, 3>> triangles, std::span<const P> positions) {
  double v = 0.0;
  for (const auto& t : triangles) {
    const Eigen::Vector3d a = positions[static_cast<std::size_t>(t[0])].template cast<double>();
    const Eigen::Vector3d b = positions[static_cast<std::size_t>(t[1])].template cast<double>();
    const Eigen::Vector3d c = positions[static_cast<std::size_t>(t[2])].template cast<double>();
    v += a.dot(b.cross(c));
  }
  return v / 6.0;
}

}  // namespace

ClosedComponents FindClosedComponents(const Mesh& mesh) {
  ClosedComponents out;
  const std::size_t V = static_cast<std::size_t>(mesh.vertex_count());
  std::vector<std::int32_t> parent(V);
  std::iota(parent.begin(), parent.end(), 0);
  const std::int32_t F = mesh.face_count();
  for (std::int32_t f = 0; f < F; ++f) {
    const auto face = mesh.face(f);
    for (std::size_t c = 1; c < face.size(); ++c) {
      const std::int32_t a = Root(parent, face[0]), b = Root(parent, face[c]);
      if (a != b) parent[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
    }
  }
  // Components in the order of their first face; directed edges per component.
  std::unordered_map<std::int32_t, std::size_t> slot;  // root → component
  std::vector<std::vector<std::int32_t>> faces;
  for (std::int32_t f = 0; f < F; ++f) {
    const auto face = mesh.face(f);
    if (face.empty()) continue;
    const std::int32_t r = Root(parent, face[0]);
    auto [it, inserted] = slot.try_emplace(r, faces.size());
    if (inserted) faces.emplace_back();
    faces[it->second].push_back(f);
  }
  for (const auto& list : faces) {
    std::unordered_map<std::uint64_t, int> edges;  // directed edge → count
    auto key = [](std::int32_t a, std::int32_t b) {
      return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b);
    };
    bool closed = true;
    for (std::int32_t f : list) {
      const auto face = mesh.face(f);
      for (std::size_t c = 0; c < face.size(); ++c) ++edges[key(face[c], face[(c + 1) % face.size()])];
    }
    for (const auto& [e, count] : edges) {
      const auto rev = edges.find(key(static_cast<std::int32_t>(e & 0xffffffffu), static_cast<std::int32_t>(e >> 32)));
      if (count != 1 || rev == edges.end() || rev->second != 1) {
        closed = false;
        break;
      }
    }
    if (!closed) {
      ++out.open_components;
      continue;
    }
    auto& tris = out.triangles.emplace_back();
    for (std::int32_t f : list) {
      const auto face = mesh.face(f);
      for (std::size_t c = 1; c + 1 < face.size(); ++c) tris.push_back({face[0], face[c], face[c + 1]});
    }
  }
  return out;
}

double SignedVolume(std::span<const std::array<std::int32_t, 3>> triangles, std::span<const Eigen::Vector3d> positions) {
  return Volume(triangles, positions);
}
double SignedVolume(std::span<const std::array<std::int32_t, 3>> triangles, std::span<const Vec3f> positions) {
  return Volume(triangles, positions);
}

void AddVolumeGradient(std::span<const std::array<std::int32_t, 3>> triangles, std::span<const Eigen::Vector3d> positions,
                       std::span<Eigen::Vector3d> gradient) {
  for (const auto& t : triangles) {
    const Eigen::Vector3d& a = positions[static_cast<std::size_t>(t[0])];
    const Eigen::Vector3d& b = positions[static_cast<std::size_t>(t[1])];
    const Eigen::Vector3d& c = positions[static_cast<std::size_t>(t[2])];
    gradient[static_cast<std::size_t>(t[0])] += b.cross(c) / 6.0;
    gradient[static_cast<std::size_t>(t[1])] += c.cross(a) / 6.0;
    gradient[static_cast<std::size_t>(t[2])] += a.cross(b) / 6.0;
  }
}

}  // namespace exo::core
