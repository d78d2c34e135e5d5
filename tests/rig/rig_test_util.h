// tests/rig/rig_test_util.h — characters built in code for the rig's tests: a closed tube arm
// (shoulder → elbow → wrist → hand) with smooth skin weights across each joint, as a rig::Scene.
#pragma once

#include <Eigen/Geometry>

#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "exo/rig/offline/rig_definition.h"
#include "exo/rig/scene.h"

namespace exo::rig::test {

/// The tube arm: bones along +X, shoulder at the origin, elbow at x = 4, wrist at x = 7, the hand
/// ending at x = 8; radius 0.5; rings every `ring_step`, `sides` vertices per ring, closed by a
/// cap vertex at each end. Skin weights ramp linearly over ±blend across the elbow and the wrist.
struct TubeArm {
  float radius = 0.5f, elbow = 4.0f, wrist = 7.0f, length = 8.0f, blend = 0.5f;
  float ring_step = 0.05f;
  int sides = 32;
};

inline Scene MakeTubeArmScene(const TubeArm& arm = {}) {
  Scene scene;
  Skeleton& s = scene.skeleton;
  s.names = {"shoulder", "elbow", "wrist", "hand_end"};
  s.parents = {-1, 0, 1, 2};
  s.rest.resize(4);
  s.rest[1].translation = Eigen::Vector3f(arm.elbow, 0, 0);
  s.rest[2].translation = Eigen::Vector3f(arm.wrist - arm.elbow, 0, 0);
  s.rest[3].translation = Eigen::Vector3f(arm.length - arm.wrist, 0, 0);
  scene.joint_of_node = {0, 1, 2, 3};
  scene.node_of_joint = {0, 1, 2, 3};
  scene.node_mesh = {0, -1, -1, -1};
  scene.node_skin = {0, -1, -1, -1};
  Skin skin;
  skin.name = "arm";
  skin.joints = {0, 1, 2};
  for (float x : {0.0f, arm.elbow, arm.wrist}) {
    Eigen::Matrix4f ibm = Eigen::Matrix4f::Identity();
    ibm(0, 3) = -x;
    skin.joint_from_bind.push_back(ibm);
  }
  scene.skins.push_back(skin);

  Primitive p;
  const int rings = static_cast<int>(std::lround(arm.length / arm.ring_step)) + 1;
  const int n = rings * arm.sides + 2;
  p.positions.resize(n, 3);
  p.normals.resize(n, 3);
  p.influences = 4;
  p.joints.assign(static_cast<std::size_t>(n) * 4, 0);
  p.weights.assign(static_cast<std::size_t>(n) * 4, 0.0f);
  auto ramp = [](float x, float a, float b) { return std::clamp((x - a) / (b - a), 0.0f, 1.0f); };
  auto weigh = [&](int v, float x) {
    const float we = ramp(x, arm.elbow - arm.blend, arm.elbow + arm.blend);
    const float ww = ramp(x, arm.wrist - arm.blend, arm.wrist + arm.blend);
    const float w[3] = {1 - we, we * (1 - ww), ww};
    for (int j = 0; j < 3; ++j) {
      p.joints[static_cast<std::size_t>(4 * v + j)] = static_cast<std::uint16_t>(j);
      p.weights[static_cast<std::size_t>(4 * v + j)] = w[j];
    }
  };
  for (int r = 0; r < rings; ++r) {
    const float x = std::min(arm.length, static_cast<float>(r) * arm.ring_step);
    for (int k = 0; k < arm.sides; ++k) {
      const float t = 2.0f * std::numbers::pi_v<float> * static_cast<float>(k) / static_cast<float>(arm.sides);
      const int v = r * arm.sides + k;
      p.positions.row(v) << x, arm.radius * std::cos(t), arm.radius * std::sin(t);
      p.normals.row(v) << 0.0f, std::cos(t), std::sin(t);
      weigh(v, x);
    }
  }
  const int c0 = rings * arm.sides, c1 = c0 + 1;
  p.positions.row(c0) << 0, 0, 0;
  p.normals.row(c0) << -1, 0, 0;
  weigh(c0, 0.0f);
  p.positions.row(c1) << arm.length, 0, 0;
  p.normals.row(c1) << 1, 0, 0;
  weigh(c1, arm.length);
  auto tri = [&](int a, int b, int c) {
    p.triangles.push_back(static_cast<std::uint32_t>(a));
    p.triangles.push_back(static_cast<std::uint32_t>(b));
    p.triangles.push_back(static_cast<std::uint32_t>(c));
  };
  for (int r = 0; r + 1 < rings; ++r)
    for (int k = 0; k < arm.sides; ++k) {
      const int a = r * arm.sides + k, b = r * arm.sides + (k + 1) % arm.sides;
      const int c = a + arm.sides, d = b + arm.sides;
      tri(a, b, d);
      tri(a, d, c);
    }
  for (int k = 0; k < arm.sides; ++k) {
    tri(c0, (k + 1) % arm.sides, k);
    const int base = (rings - 1) * arm.sides;
    tri(c1, base + k, base + (k + 1) % arm.sides);
  }
  SceneMesh mesh;
  mesh.name = "arm";
  mesh.primitives.push_back(std::move(p));
  scene.meshes.push_back(std::move(mesh));
  MeshInstance inst;
  inst.name = "arm";
  inst.joint = 0;
  inst.mesh = 0;
  inst.skin = 0;
  scene.instances.push_back(inst);
  scene.scenes.push_back({"scene", {0}});
  scene.default_scene = 0;
  return scene;
}

/// A joint lattice around `joint` of the tube arm, U along +X: the box the automatic rig makes for
/// a tube (half-length `half_length`·r, cross-section `half_width`·r).
inline LayerDef TubeJointLattice(const TubeArm& arm, const std::string& joint, float at, float half_length = 1.5f,
                                 float half_width = 1.1f) {
  LayerDef l;
  l.name = joint + "_lattice";
  l.kind = LayerDefKind::kJointLattice;
  l.joint = joint;
  const double r = arm.radius, L = half_length * r, W = half_width * r;
  // S = +Y (the inner side of a bend about +Z), T = +Z, U = +X; right-handed: S × T = U.
  l.lattice.origin = Eigen::Vector3d(at - L, -W, -W);
  l.lattice.axes = Eigen::Matrix3d::Zero();
  l.lattice.axes.col(0) = Eigen::Vector3d(0, 2 * W, 0);
  l.lattice.axes.col(1) = Eigen::Vector3d(0, 0, 2 * W);
  l.lattice.axes.col(2) = Eigen::Vector3d(2 * L, 0, 0);
  l.lattice.divisions = {2, 2, 12};
  l.lattice.degree = {2, 2, 3};
  return l;
}

}  // namespace exo::rig::test
