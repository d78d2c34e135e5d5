#include "exo/rig/offline/procedural.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>

namespace exo::rig {
namespace {

struct JointSpec {
  const char* name;
  const char* parent;
  Eigen::Vector3f world;
};

// The figure, standing on y = 0, about 2 m tall, facing +Z; arms along ±X, legs down, the tail
// backwards and down.
const JointSpec kJoints[] = {
    {"pelvis", nullptr, {0.0f, 1.00f, 0.0f}},      {"spine", "pelvis", {0.0f, 1.25f, 0.0f}},
    {"chest", "spine", {0.0f, 1.45f, 0.0f}},       {"neck", "chest", {0.0f, 1.62f, 0.0f}},
    {"head", "neck", {0.0f, 1.72f, 0.0f}},         {"head_end", "head", {0.0f, 1.95f, 0.0f}},
    {"shoulder_L", "chest", {0.22f, 1.52f, 0.0f}}, {"elbow_L", "shoulder_L", {0.52f, 1.52f, 0.0f}},
    {"wrist_L", "elbow_L", {0.78f, 1.52f, 0.0f}},  {"hand_end_L", "wrist_L", {0.90f, 1.52f, 0.0f}},
    {"shoulder_R", "chest", {-0.22f, 1.52f, 0.0f}}, {"elbow_R", "shoulder_R", {-0.52f, 1.52f, 0.0f}},
    {"wrist_R", "elbow_R", {-0.78f, 1.52f, 0.0f}},  {"hand_end_R", "wrist_R", {-0.90f, 1.52f, 0.0f}},
    {"hip_L", "pelvis", {0.11f, 0.95f, 0.0f}},     {"knee_L", "hip_L", {0.11f, 0.52f, 0.0f}},
    {"ankle_L", "knee_L", {0.11f, 0.10f, 0.0f}},   {"foot_end_L", "ankle_L", {0.11f, 0.0f, 0.0f}},
    {"hip_R", "pelvis", {-0.11f, 0.95f, 0.0f}},    {"knee_R", "hip_R", {-0.11f, 0.52f, 0.0f}},
    {"ankle_R", "knee_R", {-0.11f, 0.10f, 0.0f}},  {"foot_end_R", "ankle_R", {-0.11f, 0.0f, 0.0f}},
    {"tail_0", "pelvis", {0.0f, 0.98f, -0.10f}},   {"tail_1", "tail_0", {0.0f, 0.92f, -0.22f}},
    {"tail_2", "tail_1", {0.0f, 0.86f, -0.34f}},   {"tail_3", "tail_2", {0.0f, 0.80f, -0.46f}},
    {"tail_4", "tail_3", {0.0f, 0.74f, -0.58f}},   {"tail_end", "tail_4", {0.0f, 0.68f, -0.70f}},
};

}  // namespace

std::vector<TubeFigureLimb> TubeFigureLimbs() {
  return {
      {"torso", {"pelvis", "spine", "chest", "neck", "head", "head_end"}, 0.15, 0.10},
      {"arm_L", {"shoulder_L", "elbow_L", "wrist_L", "hand_end_L"}, 0.055, 0.04},
      {"arm_R", {"shoulder_R", "elbow_R", "wrist_R", "hand_end_R"}, 0.055, 0.04},
      {"leg_L", {"hip_L", "knee_L", "ankle_L", "foot_end_L"}, 0.075, 0.05},
      {"leg_R", {"hip_R", "knee_R", "ankle_R", "foot_end_R"}, 0.075, 0.05},
      {"tail", {"tail_0", "tail_1", "tail_2", "tail_3", "tail_4", "tail_end"}, 0.035, 0.012},
  };
}

Scene MakeTubeFigure(const TubeFigureOptions& options) {
  Scene scene;
  Skeleton& s = scene.skeleton;
  std::map<std::string, std::int32_t> index;
  for (const JointSpec& j : kJoints) {
    const auto i = static_cast<std::int32_t>(s.names.size());
    index[j.name] = i;
    s.names.emplace_back(j.name);
    s.parents.push_back(j.parent ? index.at(j.parent) : -1);
    Transform t;
    t.translation = j.parent ? Eigen::Vector3f(j.world - kJoints[index.at(j.parent)].world) : j.world;
    s.rest.push_back(t);
  }
  const auto J = static_cast<std::int32_t>(s.names.size());
  for (std::int32_t j = 0; j < J; ++j) {
    scene.joint_of_node.push_back(j);
    scene.node_of_joint.push_back(j);
    scene.node_mesh.push_back(j == 0 ? 0 : -1);
    scene.node_skin.push_back(j == 0 ? 0 : -1);
  }
  Skin skin;
  skin.name = "figure";
  for (std::int32_t j = 0; j < J; ++j) {
    skin.joints.push_back(j);
    Eigen::Matrix4f ibm = Eigen::Matrix4f::Identity();
    ibm.block<3, 1>(0, 3) = -kJoints[j].world;
    skin.joint_from_bind.push_back(ibm);
  }
  scene.skins.push_back(std::move(skin));

  // Ring spacing h from the target count: a tube of root radius r and length L has about
  // (L/h)·(2πr/h) vertices (its sides are counted at the root).
  const std::vector<TubeFigureLimb> limbs = TubeFigureLimbs();
  double area = 0;
  for (const TubeFigureLimb& limb : limbs) {
    const double L = (kJoints[index.at(limb.chain.back())].world - kJoints[index.at(limb.chain.front())].world).norm();
    area += 2 * std::numbers::pi * limb.radius_root * L;
  }
  const double h = std::sqrt(area / static_cast<double>(std::max<std::size_t>(options.vertices, 64)));

  struct Vertex {
    Eigen::Vector3f p, n;
    std::int32_t j0, j1;
    float w1;
  };
  std::vector<Vertex> verts;
  std::vector<std::uint32_t> tris;
  for (const TubeFigureLimb& limb : limbs) {
    std::vector<Eigen::Vector3f> joints;
    std::vector<std::int32_t> ids;
    for (const std::string& name : limb.chain) {
      ids.push_back(index.at(name));
      joints.push_back(kJoints[ids.back()].world);
    }
    const Eigen::Vector3f a = joints.front(), b = joints.back();
    const float length = (b - a).norm();
    const Eigen::Vector3f u = (b - a) / length;
    // A frame (e1, e2) across the tube.
    const Eigen::Vector3f helper = std::abs(u.y()) < 0.9f ? Eigen::Vector3f::UnitY() : Eigen::Vector3f::UnitZ();
    const Eigen::Vector3f e1 = helper.cross(u).normalized(), e2 = u.cross(e1);
    std::vector<float> at;  // arc length of each joint along the chain
    for (const Eigen::Vector3f& q : joints) at.push_back((q - a).dot(u));
    auto radius = [&](float x) {
      return static_cast<float>(limb.radius_root + (limb.radius_end - limb.radius_root) * x / length);
    };
    const int sides = std::max(8, static_cast<int>(std::lround(2 * std::numbers::pi * limb.radius_root / h)));
    const int rings = std::max(2, static_cast<int>(std::lround(length / h)) + 1);
    // The bone of a point at x: segment k = [at[k], at[k+1]); weights ramp from bone k−1 to bone k
    // over ±blend·r around joint k (k = 1 .. #chain − 2).
    auto weigh = [&](float x, Vertex& v) {
      const std::size_t bones = joints.size() - 1;
      std::size_t k = 0;
      while (k + 1 < bones && x >= at[k + 1]) ++k;
      v.j0 = ids[k];
      v.j1 = ids[k];
      v.w1 = 0.0f;
      // The joint nearer x (k or k + 1) and its ramp.
      for (std::size_t jk : {k, k + 1}) {
        if (jk == 0 || jk >= bones) continue;
        // ±blend·r, but never past the middle of the bones on either side.
        const float half = std::min(static_cast<float>(options.blend) * radius(at[jk]),
                                    0.45f * std::min(at[jk] - at[jk - 1], at[jk + 1] - at[jk]));
        const float t = std::clamp((x - (at[jk] - half)) / (2 * half), 0.0f, 1.0f);
        if (t > 0.0f && t < 1.0f) {
          v.j0 = ids[jk - 1];
          v.j1 = ids[jk];
          v.w1 = t;
        }
      }
    };
    const auto base = static_cast<std::uint32_t>(verts.size());
    for (int r = 0; r < rings; ++r) {
      const float x = length * static_cast<float>(r) / static_cast<float>(rings - 1);
      const float rad = radius(x), slope = static_cast<float>(limb.radius_end - limb.radius_root) / length;
      for (int k = 0; k < sides; ++k) {
        const float t = 2.0f * std::numbers::pi_v<float> * static_cast<float>(k) / static_cast<float>(sides);
        const Eigen::Vector3f radial = std::cos(t) * e1 + std::sin(t) * e2;
        Vertex v;
        v.p = a + x * u + rad * radial;
        v.n = (radial - slope * u).normalized();
        weigh(x, v);
        verts.push_back(v);
      }
    }
    Vertex c0, c1;
    c0.p = a;
    c0.n = -u;
    weigh(0.0f, c0);
    c1.p = b;
    c1.n = u;
    weigh(length, c1);
    const auto i0 = static_cast<std::uint32_t>(verts.size());
    verts.push_back(c0);
    verts.push_back(c1);
    auto tri = [&](std::uint32_t p, std::uint32_t q, std::uint32_t w) {
      tris.insert(tris.end(), {p, q, w});
    };
    const auto S = static_cast<std::uint32_t>(sides);
    for (std::uint32_t r = 0; r + 1 < static_cast<std::uint32_t>(rings); ++r)
      for (std::uint32_t k = 0; k < S; ++k) {
        const std::uint32_t p = base + r * S + k, q = base + r * S + (k + 1) % S;
        // (e1, e2, u) is right-handed and k runs counter-clockwise about u: these face outwards.
        tri(p, q, q + S);
        tri(p, q + S, p + S);
      }
    const std::uint32_t last = base + static_cast<std::uint32_t>(rings - 1) * S;
    for (std::uint32_t k = 0; k < S; ++k) {
      tri(i0, base + (k + 1) % S, base + k);
      tri(i0 + 1, last + k, last + (k + 1) % S);
    }
  }

  Primitive p;
  const auto n = static_cast<Eigen::Index>(verts.size());
  p.positions.resize(n, 3);
  p.normals.resize(n, 3);
  p.influences = 4;
  p.joints.assign(static_cast<std::size_t>(n) * 4, 0);
  p.weights.assign(static_cast<std::size_t>(n) * 4, 0.0f);
  for (Eigen::Index v = 0; v < n; ++v) {
    const Vertex& x = verts[static_cast<std::size_t>(v)];
    p.positions.row(v) = x.p.transpose();
    p.normals.row(v) = x.n.transpose();
    const auto o = static_cast<std::size_t>(4 * v);
    p.joints[o] = static_cast<std::uint16_t>(x.j0);
    p.weights[o] = 1.0f - x.w1;
    p.joints[o + 1] = static_cast<std::uint16_t>(x.j1);
    p.weights[o + 1] = x.w1;
  }
  p.triangles = std::move(tris);
  SceneMesh mesh;
  mesh.name = "figure";
  mesh.primitives.push_back(std::move(p));
  scene.meshes.push_back(std::move(mesh));
  MeshInstance inst;
  inst.name = "figure";
  inst.joint = 0;
  inst.mesh = 0;
  inst.skin = 0;
  scene.instances.push_back(inst);
  scene.scenes.push_back({"scene", {0}});
  scene.default_scene = 0;
  return scene;
}

}  // namespace exo::rig
