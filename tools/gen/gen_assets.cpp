// exo-gen-assets OUT_DIR — writes the bundled procedural assets (the recipe is this file):
//   arm.obj     a capped cylinder along +z (radius 0.1, length 1, 48 around × 96 along), quads and
//               triangle fans at the caps: the demo's limb.
//   sphere.obj  a UV sphere of radius 1 (64 × 32), quads and triangles, for closed-mesh tests.
//   arm_cage.obj       a Catmull-Clark cage around arm.obj: a closed 8-sided prism of radius 0.18
//                      over z in [-0.1, 1.1], 23 segments, triangle fans as caps (200 faces);
//   arm_cage.cage.json its sidecar: the two cap rims as infinitely sharp creases (sharpness 10);
//   arm_cage_bent.obj  the same cage bent above z = 0.5 about a centre 0.6 below the axis (−y),
//                      θ = (z − 0.5)/0.6: the deformed cage of assets/demo/arm-cage.json.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"

namespace {

using exo::core::Mesh;

Mesh Cylinder(float radius, float length, int around, int along) {
  Mesh m;
  const int rings = along + 1;
  m.positions.resize(around * rings + 2, 3);
  for (int j = 0; j < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const float a = 2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / static_cast<float>(around);
      m.positions.row(j * around + i) << radius * std::cos(a), radius * std::sin(a),
          length * static_cast<float>(j) / static_cast<float>(along);
    }
  const int bottom = around * rings, top = bottom + 1;
  m.positions.row(bottom) << 0, 0, 0;
  m.positions.row(top) << 0, 0, length;
  for (int j = 0; j < along; ++j)
    for (int i = 0; i < around; ++i) {
      const int i1 = (i + 1) % around;
      const std::int32_t q[4] = {j * around + i, j * around + i1, (j + 1) * around + i1, (j + 1) * around + i};
      m.AddFace(q);
    }
  for (int i = 0; i < around; ++i) {
    const int i1 = (i + 1) % around;
    const std::int32_t b[3] = {bottom, i1, i};
    m.AddFace(b);
    const std::int32_t t[3] = {top, along * around + i, along * around + i1};
    m.AddFace(t);
  }
  m.groups.push_back({'o', "arm", 0});
  return m;
}

Mesh Sphere(float radius, int around, int rings) {
  Mesh m;
  m.positions.resize(around * (rings - 1) + 2, 3);
  for (int j = 1; j < rings; ++j)
    for (int i = 0; i < around; ++i) {
      const float th = std::numbers::pi_v<float> * static_cast<float>(j) / static_cast<float>(rings);
      const float ph = 2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / static_cast<float>(around);
      m.positions.row((j - 1) * around + i) << radius * std::sin(th) * std::cos(ph),
          radius * std::sin(th) * std::sin(ph), radius * std::cos(th);
    }
  const int north = around * (rings - 1), south = north + 1;
  m.positions.row(north) << 0, 0, radius;
  m.positions.row(south) << 0, 0, -radius;
  for (int i = 0; i < around; ++i) {
    const int i1 = (i + 1) % around;
    const std::int32_t n[3] = {north, i, i1};
    m.AddFace(n);
    for (int j = 0; j + 2 < rings; ++j) {
      const std::int32_t q[4] = {j * around + i, (j + 1) * around + i, (j + 1) * around + i1, j * around + i1};
      m.AddFace(q);
    }
    const std::int32_t s[3] = {south, (rings - 2) * around + i1, (rings - 2) * around + i};
    m.AddFace(s);
  }
  m.groups.push_back({'o', "sphere", 0});
  return m;
}

constexpr int kCageAround = 8, kCageRings = 24;

Mesh ArmCage(float radius, float z0, float z1) {
  Mesh m;
  m.positions.resize(kCageAround * kCageRings + 2, 3);
  for (int j = 0; j < kCageRings; ++j)
    for (int i = 0; i < kCageAround; ++i) {
      const float a = 2.0f * std::numbers::pi_v<float> * (static_cast<float>(i) + 0.5f) / kCageAround;
      m.positions.row(j * kCageAround + i) << radius * std::cos(a), radius * std::sin(a),
          z0 + (z1 - z0) * static_cast<float>(j) / static_cast<float>(kCageRings - 1);
    }
  const int bottom = kCageAround * kCageRings, top = bottom + 1;
  m.positions.row(bottom) << 0, 0, z0;
  m.positions.row(top) << 0, 0, z1;
  for (int j = 0; j + 1 < kCageRings; ++j)
    for (int i = 0; i < kCageAround; ++i) {
      const int i1 = (i + 1) % kCageAround;
      const std::int32_t q[4] = {j * kCageAround + i, j * kCageAround + i1, (j + 1) * kCageAround + i1,
                                 (j + 1) * kCageAround + i};
      m.AddFace(q);
    }
  const int last = (kCageRings - 1) * kCageAround;
  for (int i = 0; i < kCageAround; ++i) {
    const int i1 = (i + 1) % kCageAround;
    const std::int32_t b[3] = {bottom, i1, i};
    m.AddFace(b);
    const std::int32_t t[3] = {top, last + i, last + i1};
    m.AddFace(t);
  }
  m.groups.push_back({'o', "arm_cage", 0});
  return m;
}

std::string ArmCageSidecar() {
  std::string s = "{\n  \"creases\": [";
  const int last = (kCageRings - 1) * kCageAround;
  for (int ring : {0, last})
    for (int i = 0; i < kCageAround; ++i) {
      s += (ring == 0 && i == 0 ? "\n    " : ",\n    ");
      s += '[';
      s += std::to_string(ring + i);
      s += ", ";
      s += std::to_string(ring + (i + 1) % kCageAround);
      s += ", 10]";
    }
  return s + "\n  ]\n}\n";
}

Mesh Bent(Mesh m, float z_start, float rho) {
  for (Eigen::Index v = 0; v < m.positions.rows(); ++v) {
    const float y = m.positions(v, 1), z = m.positions(v, 2);
    if (z <= z_start) continue;
    const float theta = (z - z_start) / rho, r = rho + y;
    m.positions(v, 1) = -rho + r * std::cos(theta);
    m.positions(v, 2) = z_start + r * std::sin(theta);
  }
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: exo-gen-assets OUT_DIR\n");
    return 2;
  }
  try {
    const std::filesystem::path dir = argv[1];
    std::filesystem::create_directories(dir);
    exo::core::WriteObj(Cylinder(0.1f, 1.0f, 48, 96), dir / "arm.obj");
    exo::core::WriteObj(Sphere(1.0f, 64, 32), dir / "sphere.obj");
    const Mesh cage = ArmCage(0.18f, -0.1f, 1.1f);
    exo::core::WriteObj(cage, dir / "arm_cage.obj");
    exo::core::WriteFileAtomically(dir / "arm_cage.cage.json", ArmCageSidecar());
    exo::core::WriteObj(Bent(cage, 0.5f, 0.6f), dir / "arm_cage_bent.obj");
  } catch (const exo::core::InputError& e) {
    std::fprintf(stderr, "exo-gen-assets: %s\n", e.what());
    return 2;
  }
  return 0;
}
