#include "exo/rig/offline/rig_build.h"

#include <Eigen/LU>
#include <Eigen/QR>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <numbers>
#include <set>
#include <sstream>

#include <meshoptimizer.h>
#include <nlohmann/json.hpp>

#include "exo/core/offline/cage_bind.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/polyline_bind.h"
#include "exo/rig/offline/node_names.h"
#include "exo/rig/offline/rig_file.h"

namespace exo::rig {

using core::Vec3f;

// What a build keeps for the next one (RigBuildOptions::previous): per rig layer its binding
// inputs (the key), its β and its table.
struct RigBuildCache {
  std::uint64_t skin_hash = 0;  // the rest skin, skin weights and rest skeleton bound to
  struct Layer {
    std::string key;
    std::vector<std::pair<std::uint32_t, float>> beta;
    std::shared_ptr<const core::FfdBinding> ffd;  // a lattice's binding before its order is sent to the slots
    std::shared_ptr<const core::CageTable> cage;
    std::shared_ptr<const core::PolylineBinding> polyline;
  };
  std::vector<Layer> layers;
};

const char* ToString(LayerDefKind k) {
  switch (k) {
    case LayerDefKind::kJointLattice: return "joint_lattice";
    case LayerDefKind::kBoneLattice: return "bone_lattice";
    case LayerDefKind::kCage: return "cage";
    case LayerDefKind::kPolyline: return "polyline";
    case LayerDefKind::kTravelling: return "travelling_lattice";
  }
  return "?";
}

namespace {

double Smoothstep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

// The skin of the character at rest: world positions, and per vertex its skinning (global matrix
// indices) in the mesh's own frame.
struct SkinData {
  RigSkinInput input;
  std::vector<Vec3f> rest_normals;      // #V (empty when some primitive has none)
  std::vector<Vec3f> bind_positions;    // #V mesh frame (morphed at rest weights)
  std::vector<Vec3f> bind_normals;      // #V or empty
  int influences = 1;
  std::vector<std::uint16_t> indices;   // #V·K
  std::vector<float> weights;           // #V·K
  std::vector<std::int32_t> matrix_joint;        // #M
  std::vector<Eigen::Matrix4f> joint_from_bind;  // #M
  /// Per vertex and skeleton joint: the skin weight (sparse, for layer ownership).
  std::vector<std::vector<std::pair<std::int32_t, float>>> joint_weights;  // #V
};

SkinData GatherSkin(const Scene& scene) {
  SkinData d;
  core::SerialRunner serial;
  ScenePose pose;
  pose.Resize(scene);
  EvaluatePose(scene, nullptr, 0.0f, pose);
  // Matrices: every skin's joints, then one per unskinned instance.
  for (const Skin& skin : scene.skins)
    for (std::size_t i = 0; i < skin.joints.size(); ++i) {
      d.matrix_joint.push_back(skin.joints[i]);
      d.joint_from_bind.push_back(skin.joint_from_bind[i]);
    }
  int K = 1;
  bool normals = true;
  for (const MeshInstance& inst : scene.instances)
    for (const Primitive& p : scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives) {
      if (inst.skin >= 0 && p.influences > 0) K = std::max(K, static_cast<int>(p.influences));
      normals = normals && p.normals.rows() == p.positions.rows();
    }
  d.influences = K;
  core::Points3f world, world_n;
  for (std::size_t i = 0; i < scene.instances.size(); ++i) {
    const MeshInstance& inst = scene.instances[i];
    const SceneMesh& mesh = scene.meshes[static_cast<std::size_t>(inst.mesh)];
    std::int32_t node_matrix = -1;
    for (std::size_t p = 0; p < mesh.primitives.size(); ++p) {
      const Primitive& prim = mesh.primitives[p];
      DeformPrimitive(scene, pose, static_cast<std::int32_t>(i), static_cast<std::int32_t>(p), SkinningMethod::kLinear,
                      world, normals ? &world_n : nullptr, serial);
      const std::size_t n = static_cast<std::size_t>(prim.vertex_count()), base = d.input.rest_positions.size();
      RigPrimitive rp;
      rp.name = inst.name + "_p" + std::to_string(p);
      rp.instance = static_cast<std::int32_t>(i);
      rp.primitive = static_cast<std::int32_t>(p);
      rp.first_vertex = static_cast<std::uint32_t>(base);
      rp.vertex_count = static_cast<std::uint32_t>(n);
      rp.first_triangle = static_cast<std::uint32_t>(d.input.triangles.size() / 3);
      rp.triangle_count = static_cast<std::uint32_t>(prim.triangle_count());
      d.input.primitives.push_back(rp);
      for (std::uint32_t t : prim.triangles) d.input.triangles.push_back(static_cast<std::uint32_t>(base) + t);
      // Morph targets at their rest weights, in the mesh's frame.
      const std::size_t targets = static_cast<std::size_t>(std::min(prim.target_count, inst.weight_count));
      const bool skinned = inst.skin >= 0 && prim.influences > 0;
      if (!skinned && node_matrix < 0) {
        node_matrix = static_cast<std::int32_t>(d.matrix_joint.size());
        d.matrix_joint.push_back(inst.joint);
        d.joint_from_bind.push_back(Eigen::Matrix4f::Identity());
      }
      for (std::size_t v = 0; v < n; ++v) {
        const Eigen::Index r = static_cast<Eigen::Index>(v);
        d.input.rest_positions.push_back(world.row(r).transpose());
        if (normals) d.rest_normals.push_back(world_n.row(r).transpose());
        Vec3f b = prim.positions.row(r).transpose();
        Vec3f bn = normals ? Vec3f(prim.normals.row(r).transpose()) : Vec3f::Zero();
        bool morphed = false;
        for (std::size_t t = 0; t < targets; ++t) {
          const float w = scene.rest_weights[static_cast<std::size_t>(inst.weights_offset) + t];
          if (w == 0.0f) continue;
          morphed = true;
          b += w * Vec3f(prim.morph_positions.row(static_cast<Eigen::Index>(t * n + v)).transpose());
          if (normals && prim.morph_normals.rows() > 0)
            bn += w * Vec3f(prim.morph_normals.row(static_cast<Eigen::Index>(t * n + v)).transpose());
        }
        d.bind_positions.push_back(b);
        if (normals) d.bind_normals.push_back(morphed ? core::SafeNormalized(bn) : bn);
        std::vector<std::pair<std::int32_t, float>> jw;
        if (skinned) {
          const Skin& skin = scene.skins[static_cast<std::size_t>(inst.skin)];
          const std::size_t k = static_cast<std::size_t>(prim.influences);
          for (std::size_t c = 0; c < static_cast<std::size_t>(K); ++c) {
            if (c < k) {
              const std::uint16_t local = prim.joints[v * k + c];
              const float w = prim.weights[v * k + c];
              const std::size_t li = std::min<std::size_t>(local, skin.joints.size() - 1);
              d.indices.push_back(static_cast<std::uint16_t>(skin.matrix_offset + static_cast<std::int32_t>(li)));
              d.weights.push_back(w);
              if (w > 0.0f) jw.push_back({skin.joints[li], w});
            } else {
              d.indices.push_back(static_cast<std::uint16_t>(skin.matrix_offset));
              d.weights.push_back(0.0f);
            }
          }
        } else {
          for (std::size_t c = 0; c < static_cast<std::size_t>(K); ++c) {
            d.indices.push_back(static_cast<std::uint16_t>(node_matrix));
            d.weights.push_back(c == 0 ? 1.0f : 0.0f);
          }
          jw.push_back({inst.joint, 1.0f});
        }
        // Merge duplicate joints.
        std::sort(jw.begin(), jw.end());
        std::vector<std::pair<std::int32_t, float>> merged;
        for (const auto& e : jw) {
          if (!merged.empty() && merged.back().first == e.first) merged.back().second += e.second;
          else merged.push_back(e);
        }
        d.joint_weights.push_back(std::move(merged));
      }
    }
  }
  if (!normals) {
    d.rest_normals.clear();
    d.bind_normals.clear();
  }
  return d;
}

[[noreturn]] void Fail(const RigDefinition& def, const std::string& path, const std::string& message) {
  throw core::InputError((def.source.empty() ? std::string("rig") : def.source) + ": " + path + ": " + message);
}

std::string LayerPath(std::size_t i) { return "layers[" + std::to_string(i) + "]"; }

// Resolves a joint by its reference (node_names.h: a glTF node name, or nodes[N]).
std::int32_t FindJoint(const NodeNames& nodes, const RigDefinition& def, const std::string& path, const std::string& name) {
  std::string why;
  const std::int32_t j = nodes.Find(name, &why);
  if (j < 0) Fail(def, path, why);
  return j;
}

Vec3f JointPosition(const std::vector<Eigen::Matrix4f>& world, std::int32_t j) {
  return world[static_cast<std::size_t>(j)].topRightCorner<3, 1>();
}

// Children of each joint.
std::vector<std::vector<std::int32_t>> Children(const Skeleton& s) {
  std::vector<std::vector<std::int32_t>> c(static_cast<std::size_t>(s.joint_count()));
  for (std::int32_t j = 0; j < s.joint_count(); ++j)
    if (s.parents[static_cast<std::size_t>(j)] >= 0) c[static_cast<std::size_t>(s.parents[static_cast<std::size_t>(j)])].push_back(j);
  return c;
}

struct Builder {
  const Scene& scene;
  const RigDefinition& def;
  core::TaskRunner& runner;
  NodeNames nodes;
  SkinData skin;
  Rig rig;
  std::vector<std::vector<std::int32_t>> children;
  std::map<std::pair<std::int32_t, std::int32_t>, std::uint16_t> bone_index;  // (joint, end joint) → bone
  std::vector<std::vector<std::pair<std::uint32_t, float>>> layer_beta;        // per layer: (vertex, β)
  std::vector<std::vector<Vec3f>> layer_points;                                 // per layer control points
  std::vector<LayerDefKind> layer_kind;
  std::vector<core::FfdLattice> layer_lattice;
  std::vector<const LayerDef*> layer_def;
  std::vector<std::size_t> layer_def_index;
  std::vector<std::uint32_t> layer_driver_scratch;
  std::map<std::string, std::int32_t> driver_index;
  // Reuse (RigBuildOptions::previous): the previous build's cache when it was of this skin, this
  // build's, and per rig layer what it reused (null: bound here).
  const RigBuildCache* previous_cache = nullptr;
  std::shared_ptr<RigBuildCache> cache = std::make_shared<RigBuildCache>();
  std::vector<const RigBuildCache::Layer*> layer_reuse;

  // A layer's binding inputs: its rig file entry without what only moves or drives its points.
  static std::string BindingKey(const LayerDef& l) {
    nlohmann::json j = nlohmann::json::parse(LayerDefinitionToJson(l));
    for (const char* k : {"name", "enabled", "muscles", "secondary", "point_offsets", "attachments", "correction", "contact",
                          "preserve_volume", "volume_tolerance", "blend_start", "blend_end", "displacements"})
      j.erase(k);
    return j.dump();
  }
  const RigBuildCache::Layer* FindReuse(const std::string& key) const {
    if (!previous_cache) return nullptr;
    for (const RigBuildCache::Layer& c : previous_cache->layers)
      if (c.key == key) return &c;
    return nullptr;
  }

  Builder(const Scene& s, const RigDefinition& d, core::TaskRunner& r) : scene(s), def(d), runner(r), nodes(s) {}

  // The bone of `joint` ending at `end` (a joint, or -1: the end the skin suggests).
  std::uint16_t Bone(std::int32_t joint, std::int32_t end) {
    const auto key = std::make_pair(joint, end);
    if (auto it = bone_index.find(key); it != bone_index.end()) return it->second;
    RigBone b;
    b.joint = joint;
    b.rest_head = JointPosition(rig.rest_world_from_joint, joint);
    if (end >= 0) {
      b.rest_tail = JointPosition(rig.rest_world_from_joint, end);
    } else {
      b.rest_tail = EstimateTail(joint);
    }
    const std::uint16_t i = static_cast<std::uint16_t>(rig.bones.size());
    rig.bones.push_back(b);
    bone_index[key] = i;
    return i;
  }

  // A leaf bone's end: the furthest point along the parent's direction of the vertices the joint
  // dominates (or a tenth of the parent bone's length).
  Vec3f EstimateTail(std::int32_t joint) {
    const Vec3f head = JointPosition(rig.rest_world_from_joint, joint);
    const std::int32_t parent = scene.skeleton.parents[static_cast<std::size_t>(joint)];
    const auto& kids = children[static_cast<std::size_t>(joint)];
    if (kids.size() == 1) return JointPosition(rig.rest_world_from_joint, kids[0]);
    if (!kids.empty()) {
      Vec3f mean = Vec3f::Zero();
      for (std::int32_t k : kids) mean += JointPosition(rig.rest_world_from_joint, k);
      return mean / static_cast<float>(kids.size());
    }
    Vec3f dir = parent >= 0 ? Vec3f(head - JointPosition(rig.rest_world_from_joint, parent)) : Vec3f::UnitY();
    const float parent_len = dir.norm();
    dir = parent_len > 0 ? Vec3f(dir / parent_len) : Vec3f::UnitY();
    float reach = 0.0f;
    for (std::size_t v = 0; v < skin.joint_weights.size(); ++v)
      for (const auto& [j, w] : skin.joint_weights[v])
        if (j == joint && w > 0.5f) reach = std::max(reach, (skin.input.rest_positions[v] - head).dot(dir));
    if (!(reach > 0.0f)) reach = parent_len > 0 ? 0.1f * parent_len : 0.1f;
    return head + reach * dir;
  }

  std::int32_t OnlyChild(std::int32_t joint) {
    const auto& kids = children[static_cast<std::size_t>(joint)];
    return kids.size() == 1 ? kids[0] : -1;
  }

  std::int32_t EndJoint(const LayerDef& l, const std::string& path, std::int32_t joint) {
    if (!l.end_joint.empty()) {
      const std::int32_t e = FindJoint(nodes, def, path + ".end_joint", l.end_joint);
      if (scene.skeleton.parents[static_cast<std::size_t>(e)] != joint)
        Fail(def, path + ".end_joint", "\"" + l.end_joint + "\" is not a child of \"" + l.joint + "\"");
      return e;
    }
    return OnlyChild(joint);
  }

  std::int32_t Driver(const DriverDef& d, const std::string& path, const Eigen::Vector3f& default_axis_world) {
    const std::int32_t j = FindJoint(nodes, def, path + ".joint", d.joint);
    rig::Driver out;
    out.joint = j;
    out.measure = d.measure;
    // The bone axis: towards the joint's end, in the joint's frame at rest.
    const Eigen::Matrix3f world_from_local = rig.rest_world_from_joint[static_cast<std::size_t>(j)].topLeftCorner<3, 3>();
    const Eigen::Matrix3f local_from_world = world_from_local.inverse();
    const Vec3f head = JointPosition(rig.rest_world_from_joint, j);
    const Vec3f tail = rig.bones[Bone(j, OnlyChild(j))].rest_tail;
    Vec3f axis = local_from_world * (tail - head);
    out.bone_axis = axis.norm() > 0 ? Vec3f(axis.normalized()) : Vec3f::UnitY();
    Vec3f swing = d.axis ? Vec3f(d.axis->cast<float>()) : Vec3f(local_from_world * default_axis_world);
    swing -= swing.dot(out.bone_axis) * out.bone_axis;
    out.axis = swing.norm() > 1e-6f ? Vec3f(swing.normalized()) : Vec3f::UnitX();
    if (d.curve_x.size() != d.curve_y.size() || d.curve_x.empty())
      Fail(def, path + ".curve", "keys and values must be non-empty and of the same length");
    for (std::size_t i = 0; i < d.curve_x.size(); ++i) {
      if (!std::isfinite(d.curve_x[i]) || !std::isfinite(d.curve_y[i])) Fail(def, path + ".curve", "keys must be finite");
      if (i > 0 && !(d.curve_x[i] > d.curve_x[i - 1])) Fail(def, path + ".curve", "key angles must increase");
      out.curve.x.push_back(static_cast<float>(d.curve_x[i]));
      out.curve.y.push_back(static_cast<float>(d.curve_y[i]));
    }
    out.curve.ComputeSlopes();
    std::ostringstream key;
    key << out.joint << ' ' << static_cast<int>(out.measure) << ' ' << out.axis.transpose() << ' ';
    for (std::size_t i = 0; i < out.curve.x.size(); ++i) key << out.curve.x[i] << ':' << out.curve.y[i] << ' ';
    if (auto it = driver_index.find(key.str()); it != driver_index.end()) return it->second;
    const std::int32_t index = static_cast<std::int32_t>(rig.drivers.size());
    rig.drivers.push_back(out);
    driver_index[key.str()] = index;
    return index;
  }

  // β of a vertex for a lattice layer: smoothstep of the distance to the ends of the U range
  // (U runs along the bone), times the vertex's ownership by the layer's bones (its skin weight on
  // them, ramped from 1/2 to 1), 0 outside the box.
  double LatticeBeta(const core::FfdLattice& lattice, const Vec3f& p, double margin, float owned) {
    const Eigen::Vector3d stu = lattice.LocalFromWorld(p.cast<double>());
    for (int a = 0; a < 3; ++a)
      if (stu[a] < 0.0 || stu[a] > 1.0) return 0.0;
    const double along = Smoothstep(std::min(stu[2], 1.0 - stu[2]) / margin);
    return along * Smoothstep((owned - 0.5) / 0.5);
  }

  float Owned(std::uint32_t v, const std::set<std::int32_t>& joints) const {
    float w = 0.0f;
    for (const auto& [j, x] : skin.joint_weights[v])
      if (joints.count(j)) w += x;
    return w;
  }

  // Adds a layer's control points with their attachments and correction.
  void AddPoints(RigLayer& layer, const std::vector<Vec3f>& points,
                 const std::vector<std::vector<std::pair<std::uint16_t, float>>>& attachments, float correction) {
    layer.point_begin = static_cast<std::uint32_t>(rig.point_rest.size());
    for (std::size_t k = 0; k < points.size(); ++k) {
      rig.point_rest.push_back(points[k]);
      for (const auto& [bone, w] : attachments[k]) {
        rig.attach_bone.push_back(bone);
        rig.attach_weight.push_back(w);
        const RigBone& b = rig.bones[bone];
        const Vec3f ab = b.rest_tail - b.rest_head;
        const float len2 = ab.squaredNorm();
        const float t = len2 > 0 ? std::clamp((points[k] - b.rest_head).dot(ab) / len2, 0.0f, 1.0f) : 0.0f;
        rig.point_rest_distance.push_back((points[k] - (b.rest_head + t * ab)).norm());
      }
      rig.attach_offsets.push_back(static_cast<std::uint32_t>(rig.attach_bone.size()));
      rig.point_correction.push_back(correction);
    }
    layer.point_end = static_cast<std::uint32_t>(rig.point_rest.size());
  }

  std::vector<std::vector<std::pair<std::uint16_t, float>>> ExplicitAttachments(const LayerDef& l, const std::string& path,
                                                                               std::size_t count) {
    if (l.attachments.size() != count)
      Fail(def, path + ".attachments", "expected " + std::to_string(count) + " lists (one per control point), got " +
                                           std::to_string(l.attachments.size()));
    std::vector<std::vector<std::pair<std::uint16_t, float>>> out(count);
    for (std::size_t k = 0; k < count; ++k) {
      const std::string p = path + ".attachments[" + std::to_string(k) + "]";
      double sum = 0.0;
      if (l.attachments[k].empty()) Fail(def, p, "a control point needs at least one bone");
      for (std::size_t e = 0; e < l.attachments[k].size(); ++e) {
        const auto& [name, w] = l.attachments[k][e];
        const std::int32_t j = FindJoint(nodes, def, p + "[" + std::to_string(e) + "]", name);
        if (!(w >= 0.0 && w <= 1.0)) Fail(def, p + "[" + std::to_string(e) + "]", "weight must be in [0, 1]");
        sum += w;
        out[k].push_back({Bone(j, OnlyChild(j)), static_cast<float>(w)});
      }
      if (std::abs(sum - 1.0) > 1e-4) Fail(def, p, "weights sum to " + std::to_string(sum) + ", not 1");
    }
    return out;
  }

  core::FfdLattice Lattice(const LatticeBox& box, const std::string& path) {
    core::FfdLattice lattice;
    lattice.origin = box.origin.cast<float>();
    lattice.axes = box.axes.cast<float>();
    lattice.divisions = box.divisions;
    lattice.degree = box.degree;
    lattice.basis = core::FfdBasis::kBSpline;
    std::string why;
    if (!lattice.IsValid(&why)) Fail(def, path, why);
    return lattice;
  }

  void ApplyOffsets(const LayerDef& l, const std::string& path, std::vector<Vec3f>& points) {
    if (l.point_offsets.empty()) return;
    if (l.point_offsets.size() != points.size())
      Fail(def, path + ".point_offsets", "expected " + std::to_string(points.size()) + " offsets, got " +
                                              std::to_string(l.point_offsets.size()));
    for (std::size_t k = 0; k < points.size(); ++k) points[k] += l.point_offsets[k].cast<float>();
  }

  // The muscle basis of a lattice layer (docs/rig.md): offsets per control point in the rest frame.
  // S is the inner side (where the child bends to), T lateral (width_right = +T), U along the bone.
  std::vector<Vec3f> MuscleBasis(const core::FfdLattice& lattice, LayerDefKind kind, const std::string& name,
                                 const LayerDef& l, const std::string& path) {
    const int n = lattice.ControlPointCount();
    std::vector<Vec3f> basis(static_cast<std::size_t>(n), Vec3f::Zero());
    const Vec3f S = lattice.axes.col(0), T = lattice.axes.col(1), U = lattice.axes.col(2);
    const Vec3f s_hat = S.normalized(), t_hat = T.normalized(), u_hat = U.normalized();
    const float hs = 0.5f * S.norm(), ht = 0.5f * T.norm(), length = U.norm();
    const bool joint = kind == LayerDefKind::kJointLattice;
    static const std::set<std::string> kJointMuscles{"creasing", "rounding", "length_in", "length_out", "width_left", "width_right"};
    static const std::set<std::string> kBoneMuscles{"bicep", "tricep", "width_left", "width_right"};
    const auto& allowed = joint ? kJointMuscles : kBoneMuscles;
    if (!allowed.count(name)) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      Fail(def, path, "unknown muscle \"" + name + "\" for a " + ToString(kind) + " (one of " + list + ")");
    }
    const double lin = joint ? 0.0 : l.length_in, lout = joint ? 0.0 : l.length_out;
    if (!(lin >= 0.0 && lout >= 0.0 && lin + lout < 1.0)) Fail(def, path, "length_in + length_out must be in [0, 1)");
    for (int i = 0; i <= lattice.divisions[0]; ++i)
      for (int j = 0; j <= lattice.divisions[1]; ++j)
        for (int k = 0; k <= lattice.divisions[2]; ++k) {
          const double s = lattice.RestParameter(0, i), t = lattice.RestParameter(1, j), u = lattice.RestParameter(2, k);
          const float sigma = static_cast<float>(2 * s - 1), tau = static_cast<float>(2 * t - 1);
          const double span = 1.0 - lin - lout;
          const double x = span > 0 ? (u - lin) / span : -1.0;
          const float bump = x >= 0.0 && x <= 1.0 ? static_cast<float>(std::pow(std::sin(std::numbers::pi * x), 2)) : 0.0f;
          const float inner = std::max(0.0f, sigma), outer = std::max(0.0f, -sigma);
          const float right = std::max(0.0f, tau), left = std::max(0.0f, -tau);
          Vec3f o = Vec3f::Zero();
          if (name == "bicep") o = inner * bump * hs * s_hat;
          else if (name == "tricep") o = -outer * bump * hs * s_hat;
          else if (name == "width_right") o = right * bump * ht * t_hat;
          else if (name == "width_left") o = -left * bump * ht * t_hat;
          else if (name == "creasing") o = inner * bump * static_cast<float>(0.5 - u) * length * u_hat;
          else if (name == "rounding") o = -outer * bump * hs * s_hat;
          else if (name == "length_in") o = u < 0.5 ? Vec3f(static_cast<float>(u - 0.5) * length * u_hat) : Vec3f::Zero();
          else if (name == "length_out") o = u > 0.5 ? Vec3f(static_cast<float>(u - 0.5) * length * u_hat) : Vec3f::Zero();
          basis[static_cast<std::size_t>(lattice.Index(i, j, k))] = o;
        }
    return basis;
  }

  void AddMuscles(RigLayer& layer, const LayerDef& l, const std::string& path, const core::FfdLattice* lattice,
                  std::int32_t default_joint) {
    layer.muscle_begin = static_cast<std::uint32_t>(rig.muscles.size());
    for (std::size_t m = 0; m < l.muscles.size(); ++m) {
      const MuscleDef& md = l.muscles[m];
      const std::string p = path + ".muscles[" + std::to_string(m) + "]";
      if (!lattice) Fail(def, p, "muscles belong to joint and bone lattices");
      if (!std::isfinite(md.value)) Fail(def, p + ".value", "must be finite");
      RigMuscle muscle;
      muscle.name = md.name;
      muscle.value = static_cast<float>(md.value);
      DriverDef dd = md.driver;
      if (dd.joint.empty()) dd.joint = nodes.Reference(default_joint);
      // Bending towards +S is a rotation about U × S.
      const Vec3f bend_axis = lattice->axes.col(2).cross(lattice->axes.col(0)).normalized();
      muscle.driver = Driver(dd, p + ".driver", bend_axis);
      muscle.basis_offset = static_cast<std::uint32_t>(rig.muscle_basis.size());
      const std::vector<Vec3f> basis = MuscleBasis(*lattice, layer_kind.back(), md.name, l, p + ".name");
      rig.muscle_basis.insert(rig.muscle_basis.end(), basis.begin(), basis.end());
      rig.muscles.push_back(muscle);
    }
    layer.muscle_end = static_cast<std::uint32_t>(rig.muscles.size());
  }

  void Secondary(RigLayer& layer, const LayerDef& l, const std::string& path) {
    if (!(l.secondary.frequency >= 0.0 && std::isfinite(l.secondary.frequency)))
      Fail(def, path + ".secondary.frequency", "must be a finite frequency ≥ 0 (Hz)");
    if (!(l.secondary.damping_ratio >= 0.0 && std::isfinite(l.secondary.damping_ratio)))
      Fail(def, path + ".secondary.damping_ratio", "must be finite and ≥ 0");
    layer.secondary = MakeSecondary(static_cast<float>(l.secondary.frequency), static_cast<float>(l.secondary.damping_ratio));
  }

  void Build(std::size_t index) {
    const LayerDef& l = def.layers[index];
    const std::string path = LayerPath(index);
    if (!(l.margin > 0.0 && l.margin <= 0.5)) Fail(def, path + ".margin", "must be in (0, 0.5]");
    if (l.correction && !(*l.correction >= 0.0 && *l.correction <= 1.0)) Fail(def, path + ".correction", "must be in [0, 1]");
    RigLayer layer;
    layer.name = l.name.empty() ? std::string(ToString(l.kind)) + "_" + std::to_string(index) : l.name;
    layer_kind.push_back(l.kind);
    layer_def.push_back(&l);
    layer_def_index.push_back(index);
    std::vector<std::pair<std::uint32_t, float>> beta;
    Secondary(layer, l, path);
    RigBuildCache::Layer cached;
    cached.key = l.kind == LayerDefKind::kTravelling ? std::string() : BindingKey(l);  // travelling: nothing to reuse
    const RigBuildCache::Layer* reuse = cached.key.empty() ? nullptr : FindReuse(cached.key);
    switch (l.kind) {
      case LayerDefKind::kJointLattice:
      case LayerDefKind::kBoneLattice: {
        const bool joint = l.kind == LayerDefKind::kJointLattice;
        const std::int32_t j = FindJoint(nodes, def, path + ".joint", l.joint);
        const std::int32_t parent = scene.skeleton.parents[static_cast<std::size_t>(j)];
        if (joint && parent < 0) Fail(def, path + ".joint", "\"" + l.joint + "\" has no parent bone to bend from");
        const std::int32_t end = EndJoint(l, path, j);
        const core::FfdLattice lattice = Lattice(l.lattice, path + ".lattice");
        layer.kind = LayerKind::kLattice;
        std::vector<Vec3f> points = lattice.RestControlPoints();
        std::vector<std::vector<std::pair<std::uint16_t, float>>> attach(points.size());
        std::set<std::int32_t> owners{j};
        if (!l.attachments.empty()) {
          attach = ExplicitAttachments(l, path, points.size());
        } else if (joint) {
          owners.insert(parent);
          const std::uint16_t pb = Bone(parent, j), cb = Bone(j, end);
          if (!(l.blend_end > l.blend_start)) Fail(def, path + ".blend_end", "must be greater than blend_start");
          for (int a = 0; a <= lattice.divisions[0]; ++a)
            for (int b = 0; b <= lattice.divisions[1]; ++b)
              for (int c = 0; c <= lattice.divisions[2]; ++c) {
                const double u = lattice.RestParameter(2, c);
                const float w = static_cast<float>(Smoothstep((u - l.blend_start) / (l.blend_end - l.blend_start)));
                auto& at = attach[static_cast<std::size_t>(lattice.Index(a, b, c))];
                if (w < 1.0f) at.push_back({pb, 1.0f - w});
                if (w > 0.0f) at.push_back({cb, w});
              }
        } else {
          const std::uint16_t bb = Bone(j, end);
          for (auto& at : attach) at.push_back({bb, 1.0f});
        }
        ApplyOffsets(l, path, points);
        AddPoints(layer, points, attach, static_cast<float>(l.correction.value_or(joint ? 1.0 : 0.0)));
        AddMuscles(layer, l, path, &lattice, joint || end < 0 ? j : end);
        if (reuse) beta = reuse->beta;
        else
          for (std::uint32_t v = 0; v < skin.input.rest_positions.size(); ++v) {
            const double b = LatticeBeta(lattice, skin.input.rest_positions[v], l.margin, Owned(v, owners));
            if (b > 0.0) beta.push_back({v, static_cast<float>(b)});
          }
        if (beta.empty()) Fail(def, path + ".lattice", "no skin vertex of its bones inside the lattice");
        if (joint && (l.contact || l.preserve_volume))
          AddContact(l, lattice, Bone(parent, j), Bone(j, end), {parent, j});
        layer_lattice.push_back(lattice);
        break;
      }
      case LayerDefKind::kCage: {
        if (l.cage_level < 0 || l.cage_level > 6) Fail(def, path + ".level", "must be 0..6");
        core::Cage cage = l.cage;
        cage.name = (def.source.empty() ? std::string("rig") : def.source) + ": " + path + ".cage";
        layer.kind = LayerKind::kCage;
        std::vector<Vec3f> points(static_cast<std::size_t>(cage.mesh.vertex_count()));
        for (std::size_t k = 0; k < points.size(); ++k) points[k] = cage.mesh.positions.row(static_cast<Eigen::Index>(k)).transpose();
        const std::vector<std::vector<std::pair<std::uint16_t, float>>> attach =
            l.attachments.empty() ? AttachmentsFromSkin(points) : ExplicitAttachments(l, path, points.size());
        ApplyOffsets(l, path, points);
        AddPoints(layer, points, attach, static_cast<float>(l.correction.value_or(1.0)));
        AddMuscles(layer, l, path, nullptr, 0);
        if (reuse) {
          beta = reuse->beta;
          layer.cage = reuse->cage;
          layer_lattice.push_back(core::FfdLattice{});
          break;
        }
        const core::RefinedCage refined = core::RefineCage(cage, l.cage_level);  // validates (throws, naming the path)
        // The vertices inside the cage; β from the distance to the cage surface (a margin of the
        // cage's size): the cage's shape says what it reaches.
        std::vector<Vec3f> inside;
        std::vector<std::uint32_t> candidates;
        const Eigen::Vector3d lo = refined.points.colwise().minCoeff(), hi = refined.points.colwise().maxCoeff();
        for (std::uint32_t v = 0; v < skin.input.rest_positions.size(); ++v) {
          const Eigen::Vector3d x = skin.input.rest_positions[v].cast<double>();
          if ((x.array() >= lo.array()).all() && (x.array() <= hi.array()).all()) candidates.push_back(v);
        }
        for (std::uint32_t v : candidates) inside.push_back(skin.input.rest_positions[v]);
        core::CageBindOptions options;
        options.outside = core::CageOutside::kKeep;
        // The probe: which candidates the cage reaches (exact, whatever the layer's budget).
        options.tolerance = 0.0;
        core::CageBindSummary summary;
        const core::CageTable probe = core::BindCage(refined, inside, options, runner, &summary);
        // Keep the rows of points inside (a nonzero row) and rebind only them.
        std::vector<Vec3f> kept;
        const double size = (refined.points.colwise().maxCoeff() - refined.points.colwise().minCoeff()).norm();
        // With a joint, the cage reaches the skin that joint carries: β scaled by the vertex's skin
        // weight on it, smoothstep over [0, ½].
        std::set<std::int32_t> owner;
        if (!l.joint.empty()) owner.insert(FindJoint(nodes, def, path + ".joint", l.joint));
        for (std::size_t i = 0; i < candidates.size(); ++i) {
          bool nonzero = false;
          for (std::size_t k = 0; k < probe.cage_point_count() && !nonzero; ++k) nonzero = probe.Weight(i, k) != 0.0f;
          if (!nonzero) continue;
          const double d = core::DistanceToTriangles(refined.points, refined.triangles, inside[i].cast<double>());
          double b = Smoothstep(d / (l.margin * size));
          if (!owner.empty()) b *= Smoothstep(Owned(candidates[i], owner) / 0.5);
          if (b <= 0.0) continue;
          beta.push_back({candidates[i], static_cast<float>(b)});
          kept.push_back(inside[i]);
        }
        if (beta.empty()) Fail(def, path + ".cage", "no skin vertex of its bones inside the cage");
        if (!(l.cage_tolerance >= 0.0 && l.cage_tolerance <= 0.5)) Fail(def, path + ".tolerance", "must be in [0, 0.5]");
        // The kept points' table: exact, or compressed within the layer's budget (the compiled rig
        // stores both layouts).
        options.tolerance = l.cage_tolerance;
        layer.cage = std::make_shared<const core::CageTable>(core::BindCage(refined, kept, options, runner));
        layer_lattice.push_back(core::FfdLattice{});
        break;
      }
      case LayerDefKind::kPolyline: {
        if (l.chain.size() < 2) Fail(def, path + ".chain", "a polyline needs at least 2 joints");
        std::vector<std::int32_t> joints;
        for (std::size_t i = 0; i < l.chain.size(); ++i) {
          joints.push_back(FindJoint(nodes, def, path + ".chain[" + std::to_string(i) + "]", l.chain[i]));
          if (i > 0 && scene.skeleton.parents[static_cast<std::size_t>(joints[i])] != joints[i - 1])
            Fail(def, path + ".chain[" + std::to_string(i) + "]", "\"" + l.chain[i] + "\" is not a child of \"" + l.chain[i - 1] + "\"");
        }
        layer.kind = LayerKind::kPolyline;
        std::vector<Vec3f> points;
        std::vector<std::vector<std::pair<std::uint16_t, float>>> attach;
        std::set<std::int32_t> owners(joints.begin(), joints.end());
        for (std::size_t i = 0; i < joints.size(); ++i) {
          points.push_back(JointPosition(rig.rest_world_from_joint, joints[i]));
          const std::int32_t next = i + 1 < joints.size() ? joints[i + 1] : -1;
          // Point i rides the bone that starts at it (the last point, the last bone).
          const std::int32_t bone_joint = i + 1 < joints.size() ? joints[i] : joints[i - 1];
          const std::int32_t bone_end = i + 1 < joints.size() ? next : joints[i];
          attach.push_back({{Bone(bone_joint, bone_end), 1.0f}});
        }
        if (std::string bad; !core::IsValidPolyline(points, &bad)) Fail(def, path + ".chain", bad);
        AddPoints(layer, points, attach, 0.0f);
        AddMuscles(layer, l, path, nullptr, 0);
        if (reuse) {
          beta = reuse->beta;
          layer.polyline = reuse->polyline;
          layer_lattice.push_back(core::FfdLattice{});
          break;
        }
        std::vector<Vec3f> reached;
        for (std::uint32_t v = 0; v < skin.input.rest_positions.size(); ++v) {
          const float owned = Owned(v, owners);
          bool near = owned > 0.5f;
          if (l.polyline_radius > 0.0) {
            double best = 1e300;
            for (std::size_t s = 0; s + 1 < points.size(); ++s) {
              const Vec3f ab = points[s + 1] - points[s];
              const float t = std::clamp((skin.input.rest_positions[v] - points[s]).dot(ab) / ab.squaredNorm(), 0.0f, 1.0f);
              best = std::min(best, static_cast<double>((skin.input.rest_positions[v] - (points[s] + t * ab)).norm()));
            }
            near = near && best <= l.polyline_radius;
          }
          if (!near) continue;
          beta.push_back({v, static_cast<float>(Smoothstep((owned - 0.5) / 0.5))});
          reached.push_back(skin.input.rest_positions[v]);
        }
        if (beta.empty()) Fail(def, path + ".chain", "no skin vertex carried by the chain's joints");
        layer.polyline = std::make_shared<const core::PolylineBinding>(core::BindPolyline(reached, points));
        layer_lattice.push_back(core::FfdLattice{});
        break;
      }
      case LayerDefKind::kTravelling: {
        const std::int32_t j = FindJoint(nodes, def, path + ".joint", l.joint);
        const core::FfdLattice lattice = Lattice(l.lattice, path + ".lattice");
        layer.kind = LayerKind::kTravelling;
        layer.carrier = j;
        std::vector<Vec3f> points = lattice.RestControlPoints();
        if (!l.displacements.empty()) {
          if (l.displacements.size() != points.size())
            Fail(def, path + ".displacements", "expected " + std::to_string(points.size()) + " displacements");
          for (std::size_t k = 0; k < points.size(); ++k) points[k] += l.displacements[k].cast<float>();
        }
        std::vector<std::vector<std::pair<std::uint16_t, float>>> attach(points.size(), {{Bone(j, OnlyChild(j)), 1.0f}});
        AddPoints(layer, points, attach, 0.0f);
        AddMuscles(layer, l, path, nullptr, 0);
        core::FfdBinding rest;
        rest.lattice = lattice;
        core::BindFfd(lattice, std::span<const Vec3f>(), &rest);
        layer.ffd = std::make_shared<const core::FfdBinding>(std::move(rest));
        layer_lattice.push_back(lattice);
        break;
      }
    }
    cached.beta = beta;
    cached.cage = layer.cage;
    cached.polyline = layer.polyline;
    cache->layers.push_back(std::move(cached));
    layer_reuse.push_back(reuse);
    layer_beta.push_back(std::move(beta));
    rig.layers.push_back(std::move(layer));
  }

  // Regions with more triangles than this measure their volume on a simplified surface of about
  // kVolumeSurfaceTarget triangles (meshoptimizer, border locked): the per-frame cost is then that
  // of the region's vertices, not of its triangles. Its cone volume follows the full surface's to
  // a few 1e-3 of it in any pose (the tests measure it); smaller regions use their own triangles.
  static constexpr std::size_t kVolumeSurfaceAbove = 16384, kVolumeSurfaceTarget = 8192;

  void SimplifyVolumeSurface(RigContact& c, const Eigen::Vector3d& joint, const Eigen::Vector3d& axis) const {
    // A straight limb's skin is straight along the joint's axis, and simplifying it as it is at
    // rest would merge triangles all along it (no error there), which then cut across the limb
    // when it bends. So the errors are measured on a bent copy: the axis laid on a circular arc
    // that turns a quarter turn at either end of the region. Every line along the limb is curved
    // there, and the simplified surface keeps its resolution along the limb wherever it may bend.
    const std::size_t C = c.vertices.size();
    const Eigen::Vector3d helper = std::abs(axis.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d u = axis.cross(helper).normalized(), w = axis.cross(u);
    double reach = 0.0;
    for (std::uint32_t v : c.vertices) reach = std::max(reach, std::abs((skin.input.rest_positions[v].cast<double>() - joint).dot(axis)));
    const double radius = std::max(reach, 1e-12) / (0.5 * std::numbers::pi);
    std::vector<float> xyz(3 * C);
    for (std::size_t i = 0; i < C; ++i) {
      const Eigen::Vector3d x = skin.input.rest_positions[c.vertices[i]].cast<double>() - joint;
      const double s = x.dot(axis), phi = s / radius;
      const Eigen::Vector3d normal = -std::sin(phi) * axis + std::cos(phi) * u;
      const Eigen::Vector3d bent = radius * (std::sin(phi) * axis + (1.0 - std::cos(phi)) * u) + x.dot(u) * normal + x.dot(w) * w;
      for (int d = 0; d < 3; ++d) xyz[3 * i + static_cast<std::size_t>(d)] = static_cast<float>(bent[d]);
    }
    std::vector<std::uint32_t> simplified(c.triangles.size());
    float error = 0.0f;
    const std::size_t n = meshopt_simplify(simplified.data(), c.triangles.data(), c.triangles.size(), xyz.data(), C,
                                           3 * sizeof(float), 3 * kVolumeSurfaceTarget, 1e-3f, meshopt_SimplifyLockBorder, &error);
    if (n == 0 || n >= c.triangles.size()) return;
    simplified.resize(n);
    c.triangles = std::move(simplified);
  }

  // The contact and volume region of a joint lattice (RigContact): the skin its two bones own
  // (weight > ½) along the lattice and beyond its ends but not past the middle of either bone,
  // split by the plane through the joint across the lattice's axis; the bulge is a bump over the
  // whole region.
  void AddContact(const LayerDef& l, const core::FfdLattice& lattice, std::uint16_t parent_bone, std::uint16_t child_bone,
                  const std::set<std::int32_t>& owners) {
    RigContact c;
    c.layer = static_cast<std::uint32_t>(rig.layers.size());
    c.parent_bone = parent_bone;
    c.child_bone = child_bone;
    c.contact = l.contact;
    c.preserve_volume = l.preserve_volume;
    c.volume_tolerance = static_cast<float>(l.volume_tolerance);
    const Eigen::Vector3d joint = rig.bones[child_bone].rest_head.cast<double>();
    const Eigen::Vector3d axis = lattice.axes.col(2).cast<double>().normalized();
    const double length = lattice.axes.col(2).cast<double>().norm();
    const double across = std::min(lattice.axes.col(0).cast<double>().norm(), lattice.axes.col(1).cast<double>().norm());
    c.gap = static_cast<float>(2e-3 * across);
    // Beyond the lattice by a quarter of its length, and at least 2 cross-sections from the joint:
    // at a bend of 150° the inner sides of a tube of radius r touch over 3.7 r from it.
    // Never past the middle of either bone, where the next joint's region begins.
    const double parent_length = (rig.bones[parent_bone].rest_tail - rig.bones[parent_bone].rest_head).cast<double>().norm();
    const double child_length = (rig.bones[child_bone].rest_tail - rig.bones[child_bone].rest_head).cast<double>().norm();
    const double reach = std::max(0.25, (2.0 * std::max(lattice.axes.col(0).norm(), lattice.axes.col(1).norm()) - 0.5 * length) / length);
    const std::size_t V = skin.input.rest_positions.size();
    std::vector<std::int32_t> local(V, -1);
    std::vector<double> along;
    // The rest bisector plane of the two bones (what the runtime measures from, posed).
    const RigBone& pbone = rig.bones[parent_bone];
    const RigBone& cbone = rig.bones[child_bone];
    const Eigen::Vector3d dp = (pbone.rest_tail - pbone.rest_head).cast<double>().normalized();
    const Eigen::Vector3d dc = (cbone.rest_tail - cbone.rest_head).cast<double>().normalized();
    const Eigen::Vector3d bisector = (dp + dc).norm() > 1e-9 ? Eigen::Vector3d((dp + dc).normalized()) : dc;
    c.rest_bend = static_cast<float>(std::acos(std::clamp(dp.dot(dc), -1.0, 1.0)));
    for (std::uint32_t v = 0; v < V; ++v) {
      const Eigen::Vector3d x = skin.input.rest_positions[v].cast<double>();
      const double u = lattice.LocalFromWorld(x)[2];
      if (u < -reach || u > 1.0 + reach || Owned(v, owners) <= 0.5f) continue;
      const double s0 = (x - joint).dot(axis);
      if (s0 < -0.5 * parent_length || s0 > 0.5 * child_length) continue;  // the neighbours' halves
      local[v] = static_cast<std::int32_t>(c.vertices.size());
      c.vertices.push_back(v);
      c.side.push_back(static_cast<std::int8_t>(std::abs(s0) <= 1e-6 * length ? 0 : (s0 < 0 ? -1 : 1)));
      along.push_back(s0);
      c.rest_offset.push_back(static_cast<float>((x - joint).dot(bisector)));
    }
    // The bulge: a bump over the whole region, 0 at both of its ends (the volume spreads as far as
    // it can, and the region's border stays where the skin outside it is).
    if (!along.empty()) {
      const auto [lo, hi] = std::minmax_element(along.begin(), along.end());
      const double from = *lo, span = std::max(*hi - *lo, 1e-12);
      for (double s0 : along) c.bulge.push_back(static_cast<float>(std::pow(std::sin(std::numbers::pi * (s0 - from) / span), 2)));
    }
    for (std::size_t t = 0; t + 2 < rig.triangles.size(); t += 3) {
      const std::int32_t a = local[rig.triangles[t]], b = local[rig.triangles[t + 1]], d = local[rig.triangles[t + 2]];
      if (a < 0 || b < 0 || d < 0) continue;
      c.triangles.insert(c.triangles.end(), {static_cast<std::uint32_t>(a), static_cast<std::uint32_t>(b), static_cast<std::uint32_t>(d)});
    }
    // A large region's volume is measured on a simplified copy of its surface with the same border
    // (the cost per frame is then that of its vertices, not of its triangles).
    if (c.triangles.size() / 3 > kVolumeSurfaceAbove) SimplifyVolumeSurface(c, joint, axis);
    double volume = 0.0, scale = 0.0, area = 0.0;
    for (std::size_t t = 0; t + 2 < c.triangles.size(); t += 3) {
      const Eigen::Vector3d ea = skin.input.rest_positions[c.vertices[c.triangles[t]]].cast<double>() - joint;
      const Eigen::Vector3d eb = skin.input.rest_positions[c.vertices[c.triangles[t + 1]]].cast<double>() - joint;
      const Eigen::Vector3d ed = skin.input.rest_positions[c.vertices[c.triangles[t + 2]]].cast<double>() - joint;
      volume += ea.dot(eb.cross(ed)) / 6.0;
      scale += std::abs(ea.dot(eb.cross(ed))) / 6.0;
      area += 0.5 * (eb - ea).cross(ed - ea).norm();
    }
    c.rest_volume = static_cast<float>(volume);
    c.rest_area = static_cast<float>(area);
    for (std::uint32_t v : c.vertices)
      c.rest_radius = std::max(c.rest_radius, static_cast<float>((skin.input.rest_positions[v].cast<double>() - joint).norm()));
    // A region whose cone volume nearly cancels (open, or folded about the joint) has no volume
    // worth keeping: its round-off would drive the step.
    if (!(std::abs(volume) >= 0.05 * scale)) c.preserve_volume = false;
    if (!c.contact && !c.preserve_volume) return;
    rig.contacts.push_back(std::move(c));
  }

  // A cage vertex rides the bones of the skin around it: the skin weights of its nearest skin
  // vertices, averaged (inverse distance), the smallest dropped, renormalised.
  std::vector<std::vector<std::pair<std::uint16_t, float>>> AttachmentsFromSkin(const std::vector<Vec3f>& points) {
    std::vector<std::vector<std::pair<std::uint16_t, float>>> out(points.size());
    const std::size_t V = skin.input.rest_positions.size();
    for (std::size_t k = 0; k < points.size(); ++k) {
      std::vector<std::pair<float, std::uint32_t>> near;
      for (std::uint32_t v = 0; v < V; ++v) near.push_back({(skin.input.rest_positions[v] - points[k]).squaredNorm(), v});
      const std::size_t n = std::min<std::size_t>(8, near.size());
      std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(n), near.end());
      std::map<std::int32_t, double> w;
      for (std::size_t i = 0; i < n; ++i) {
        const double inv = 1.0 / (std::sqrt(near[i].first) + 1e-9);
        for (const auto& [j, x] : skin.joint_weights[near[i].second]) w[j] += inv * x;
      }
      std::vector<std::pair<double, std::int32_t>> sorted;
      for (const auto& [j, x] : w) sorted.push_back({x, j});
      std::sort(sorted.rbegin(), sorted.rend());
      sorted.resize(std::min<std::size_t>(sorted.size(), 4));
      double sum = 0;
      for (const auto& e : sorted) sum += e.first;
      for (const auto& [x, j] : sorted) out[k].push_back({Bone(j, OnlyChild(j)), static_cast<float>(x / sum)});
    }
    return out;
  }

  // Every vertex's entries: which layers reach it with which β, normalised where Σβ > 1; the
  // vertices a single lattice covers fully are written directly.
  void Blend() {
    const std::size_t V = rig.vertex_count;
    std::vector<std::vector<std::pair<std::uint32_t, float>>> per_vertex(V);  // (layer, β)
    for (std::size_t l = 0; l < layer_beta.size(); ++l)
      for (const auto& [v, b] : layer_beta[l]) per_vertex[v].push_back({static_cast<std::uint32_t>(l), b});
    std::vector<std::int32_t> direct_layer(V, -1);
    std::vector<bool> skinned(V, false);
    for (std::size_t v = 0; v < V; ++v) {
      auto& e = per_vertex[v];
      float sum = 0.0f;
      for (const auto& x : e) sum += x.second;
      if (sum > 1.0f)
        for (auto& x : e) x.second /= sum;
      if (e.size() == 1 && e[0].second >= 1.0f && rig.layers[e[0].first].kind == LayerKind::kLattice)
        direct_layer[v] = static_cast<std::int32_t>(e[0].first);
      skinned[v] = sum < 1.0f - 1e-6f;
    }
    // The skin list: first the vertices no layer reaches (skinned straight into the output), then
    // those the blend mixes with layers (skinned into the instance's skin buffer).
    std::vector<std::int32_t> skin_slot(V, -1);
    auto add_skinned = [&](std::size_t v) {
      rig.skin_vertices.push_back(static_cast<std::uint32_t>(v));
      rig.skin_bind_positions.push_back(skin.bind_positions[v]);
      if (!skin.bind_normals.empty()) rig.skin_bind_normals.push_back(skin.bind_normals[v]);
      const std::size_t K = static_cast<std::size_t>(skin.influences);
      for (std::size_t c = 0; c < K; ++c) {
        rig.skin_indices.push_back(skin.indices[v * K + c]);
        rig.skin_weights.push_back(skin.weights[v * K + c]);
      }
    };
    for (std::size_t v = 0; v < V; ++v)
      if (per_vertex[v].empty()) add_skinned(v);
    rig.skin_direct_count = rig.skin_vertices.size();
    for (std::size_t v = 0; v < V; ++v)
      if (skinned[v] && !per_vertex[v].empty()) {
        skin_slot[v] = static_cast<std::int32_t>(rig.skin_vertices.size() - rig.skin_direct_count);
        add_skinned(v);
      }
    // Layer slots: per layer, its vertices in its β order; direct ones write to the vertex.
    std::vector<std::map<std::uint32_t, std::uint32_t>> slot_of(layer_beta.size());  // per layer: vertex → slot
    std::size_t slots = 0;
    for (std::size_t l = 0; l < layer_beta.size(); ++l)
      for (const auto& [v, b] : layer_beta[l])
        if (direct_layer[v] != static_cast<std::int32_t>(l)) slot_of[l][v] = static_cast<std::uint32_t>(slots++);
    rig.layer_buffer_size = slots;
    const std::size_t E = V + slots;
    // Tables of lattice layers: bind their vertices, send each to its vertex or its slot.
    for (std::size_t l = 0; l < rig.layers.size(); ++l) {
      RigLayer& layer = rig.layers[l];
      std::vector<Vec3f> positions;
      std::vector<std::uint32_t> targets;
      for (const auto& [v, b] : layer_beta[l]) {
        positions.push_back(skin.input.rest_positions[v]);
        targets.push_back(direct_layer[v] == static_cast<std::int32_t>(l) ? v : static_cast<std::uint32_t>(V + slot_of[l].at(v)));
      }
      if (layer.kind == LayerKind::kLattice) {
        // A reused layer has the same vertices (its β) and lattice: the same parameters and cells.
        const RigBuildCache::Layer* reuse = layer_reuse[l];
        core::FfdBinding binding = reuse && reuse->ffd ? *reuse->ffd : core::BindFfd(layer_lattice[l], positions);
        if (binding.order.empty()) {
          binding.order.resize(binding.size());
          for (std::size_t i = 0; i < binding.order.size(); ++i) binding.order[i] = static_cast<std::uint32_t>(i);
        }
        cache->layers[l].ffd = reuse && reuse->ffd ? reuse->ffd : std::make_shared<const core::FfdBinding>(binding);
        for (std::uint32_t& o : binding.order) o = targets[o];
        binding.output_count = E;
        layer.ffd = std::make_shared<const core::FfdBinding>(std::move(binding));
      } else if (layer.kind == LayerKind::kCage || layer.kind == LayerKind::kPolyline) {
        // Rows were bound in layer_beta order: consecutive slots.
        layer.output_offset = static_cast<std::uint32_t>(targets.empty() ? V : targets.front());
      }
    }
    // The blend table: every vertex not written directly.
    rig.blend.offsets.push_back(0);
    for (std::size_t v = 0; v < V; ++v) {
      if (direct_layer[v] >= 0 || per_vertex[v].empty()) continue;
      rig.blend.vertices.push_back(static_cast<std::uint32_t>(v));
      for (const auto& [l, b] : per_vertex[v]) {
        rig.blend.slots.push_back(slot_of[l].at(static_cast<std::uint32_t>(v)));
        rig.blend.weights.push_back(b);
      }
      rig.blend.offsets.push_back(static_cast<std::uint32_t>(rig.blend.slots.size()));
      rig.blend.skin_slot.push_back(skin_slot[v]);
    }
    // Rest normals of every buffer entry.
    if (!skin.rest_normals.empty()) {
      rig.rest_normal_buffer.assign(E, Vec3f::Zero());
      for (std::size_t v = 0; v < V; ++v) rig.rest_normal_buffer[v] = skin.rest_normals[v];
      for (std::size_t l = 0; l < slot_of.size(); ++l)
        for (const auto& [v, s] : slot_of[l]) rig.rest_normal_buffer[V + s] = skin.rest_normals[v];
    }
    // Normals recomputed from the deformed one-ring where cages and polylines reach.
    std::vector<bool> recompute(V, false);
    for (std::size_t l = 0; l < rig.layers.size(); ++l)
      if (rig.layers[l].kind == LayerKind::kCage || rig.layers[l].kind == LayerKind::kPolyline)
        for (const auto& [v, b] : layer_beta[l]) recompute[v] = true;
    std::vector<std::vector<std::uint32_t>> faces(V);
    for (std::size_t f = 0; f < rig.triangles.size() / 3; ++f)
      for (int c = 0; c < 3; ++c)
        if (recompute[rig.triangles[3 * f + static_cast<std::size_t>(c)]]) faces[rig.triangles[3 * f + static_cast<std::size_t>(c)]].push_back(static_cast<std::uint32_t>(f));
    rig.recompute_offsets.push_back(0);
    for (std::size_t v = 0; v < V; ++v) {
      if (!recompute[v]) continue;
      rig.recompute_vertices.push_back(static_cast<std::uint32_t>(v));
      rig.recompute_triangles.insert(rig.recompute_triangles.end(), faces[v].begin(), faces[v].end());
      rig.recompute_offsets.push_back(static_cast<std::uint32_t>(rig.recompute_triangles.size()));
    }
  }
};

// A corrective set's RBF weights: [Φ P; Pᵀ 0] [w; c] = [Δ; 0] with Φ_ef = φ(‖q_e − q_f‖) and
// P_e = [1, q_e], solved per offset coordinate in double (complete orthogonal decomposition: with
// fewer examples than polynomial terms the system is consistent but not unique, and it returns the
// least-norm solution, which still interpolates every example).
// FNV-1a over what every layer's binding reads of the character: the rest skin, the skin weights
// per joint and the rest skeleton.
std::uint64_t SkinHash(const SkinData& skin, const Scene& scene) {
  std::uint64_t h = 1469598103934665603ull;
  const auto add = [&](const void* data, std::size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < bytes; ++i) h = (h ^ p[i]) * 1099511628211ull;
  };
  add(skin.input.rest_positions.data(), skin.input.rest_positions.size() * sizeof(Vec3f));
  for (const auto& w : skin.joint_weights) {
    const std::size_t n = w.size();
    add(&n, sizeof(n));
    for (const auto& [j, x] : w) {
      add(&j, sizeof(j));
      add(&x, sizeof(x));
    }
  }
  ScenePose pose;
  pose.Resize(scene);
  EvaluatePose(scene, nullptr, 0.0f, pose);
  for (const Eigen::Matrix4f& m : pose.world_from_joint) add(m.data(), sizeof(float) * 16);
  add(scene.skeleton.parents.data(), scene.skeleton.parents.size() * sizeof(scene.skeleton.parents[0]));
  return h;
}

RigCorrective BuildCorrective(const RigDefinition& def, std::size_t index, const Rig& rig, const NodeNames& nodes) {
  const CorrectiveDef& c = def.correctives[index];
  const std::string path = "correctives[" + std::to_string(index) + "]";
  RigCorrective out;
  auto layer = std::find_if(rig.layers.begin(), rig.layers.end(), [&](const RigLayer& l) { return l.name == c.layer; });
  if (layer == rig.layers.end()) Fail(def, path + ".layer", "no enabled layer named \"" + c.layer + "\"");
  out.layer = static_cast<std::uint32_t>(layer - rig.layers.begin());
  if (c.joints.empty()) Fail(def, path + ".joints", "a corrective needs at least one joint");
  for (std::size_t j = 0; j < c.joints.size(); ++j)
    out.joints.push_back(FindJoint(nodes, def, path + ".joints[" + std::to_string(j) + "]", c.joints[j]));
  out.kernel = c.kernel;
  if (!(c.radius > 0.0) || !std::isfinite(c.radius)) Fail(def, path + ".radius", "must be a positive number");
  out.radius = static_cast<float>(c.radius);
  const std::size_t F = 3 * c.joints.size(), E = c.features.size(), n = layer->point_end - layer->point_begin;
  if (c.offsets.size() != E) Fail(def, path + ".offsets", "one list of offsets per feature vector");
  for (std::size_t e = 0; e < E; ++e) {
    if (c.features[e].size() != F) Fail(def, path + ".features[" + std::to_string(e) + "]", "expected " + std::to_string(F) + " numbers");
    if (c.offsets[e].size() != n)
      Fail(def, path + ".offsets[" + std::to_string(e) + "]", "expected " + std::to_string(n) + " offsets (one per control point)");
  }
  auto phi = [&](double r) {
    switch (c.kernel) {
      case RbfKernel::kLinear: return r;
      case RbfKernel::kCubic: return r * r * r;
      case RbfKernel::kGaussian: return std::exp(-(r * r) / (c.radius * c.radius));
    }
    return r;
  };
  const Eigen::Index M = static_cast<Eigen::Index>(E + 1 + F);
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(M, M);
  for (std::size_t e = 0; e < E; ++e) {
    const Eigen::Map<const Eigen::VectorXd> qe(c.features[e].data(), static_cast<Eigen::Index>(F));
    for (std::size_t f = 0; f < E; ++f) {
      const Eigen::Map<const Eigen::VectorXd> qf(c.features[f].data(), static_cast<Eigen::Index>(F));
      A(static_cast<Eigen::Index>(e), static_cast<Eigen::Index>(f)) = phi((qe - qf).norm());
    }
    const Eigen::Index row = static_cast<Eigen::Index>(e), col = static_cast<Eigen::Index>(E);
    A(row, col) = A(col, row) = 1.0;
    for (std::size_t i = 0; i < F; ++i) A(row, col + 1 + static_cast<Eigen::Index>(i)) = A(col + 1 + static_cast<Eigen::Index>(i), row) = qe[static_cast<Eigen::Index>(i)];
  }
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(M, static_cast<Eigen::Index>(3 * n));
  for (std::size_t e = 0; e < E; ++e)
    for (std::size_t k = 0; k < n; ++k) {
      if (!c.offsets[e][k].allFinite()) Fail(def, path + ".offsets[" + std::to_string(e) + "]", "offsets must be finite");
      rhs.block<1, 3>(static_cast<Eigen::Index>(e), static_cast<Eigen::Index>(3 * k)) = c.offsets[e][k].transpose();
    }
  const Eigen::MatrixXd x = A.completeOrthogonalDecomposition().solve(rhs);
  out.centers.reserve(E * F);
  for (const auto& q : c.features)
    for (double v : q) out.centers.push_back(static_cast<float>(v));
  out.weights.resize(E * n);
  out.linear.resize((1 + F) * n);
  for (std::size_t k = 0; k < n; ++k) {
    for (std::size_t e = 0; e < E; ++e)
      out.weights[e * n + k] = x.block<1, 3>(static_cast<Eigen::Index>(e), static_cast<Eigen::Index>(3 * k)).transpose().cast<float>();
    for (std::size_t i = 0; i <= F; ++i)
      out.linear[i * n + k] = x.block<1, 3>(static_cast<Eigen::Index>(E + i), static_cast<Eigen::Index>(3 * k)).transpose().cast<float>();
  }
  return out;
}

}  // namespace

RigSkinInput GatherRigSkin(const Scene& scene) { return GatherSkin(scene).input; }

Rig BuildRig(const Scene& scene, const RigDefinition& def, const RigBuildOptions& options, core::TaskRunner& runner,
             RigBuildSummary* summary) {
  const auto start = std::chrono::steady_clock::now();
  if (def.schema_version != kRigSchemaVersion)
    Fail(def, "schema_version", "unsupported version " + std::to_string(def.schema_version) + " (this build reads " +
                                    std::to_string(kRigSchemaVersion) + ")");
  Builder b(scene, def, runner);
  b.children = Children(scene.skeleton);
  b.skin = GatherSkin(scene);
  b.cache->skin_hash = SkinHash(b.skin, scene);
  if (options.previous && options.previous->build_cache && options.previous->build_cache->skin_hash == b.cache->skin_hash)
    b.previous_cache = options.previous->build_cache.get();
  Rig& rig = b.rig;
  rig.skeleton = scene.skeleton;
  rig.skinning = def.skinning;
  {
    ScenePose pose;
    pose.Resize(scene);
    EvaluatePose(scene, nullptr, 0.0f, pose);
    rig.rest_world_from_joint = pose.world_from_joint;
    for (const Eigen::Matrix4f& m : pose.world_from_joint) rig.rest_joint_from_world.push_back(m.inverse());
  }
  rig.vertex_count = b.skin.input.rest_positions.size();
  rig.rest_positions = b.skin.input.rest_positions;
  rig.rest_normals = b.skin.rest_normals;
  rig.triangles = b.skin.input.triangles;
  rig.primitives = b.skin.input.primitives;
  rig.influences = b.skin.influences;
  rig.skin_joints = b.skin.matrix_joint;
  rig.joint_from_bind = b.skin.joint_from_bind;
  rig.attach_offsets.push_back(0);
  if (rig.skin_joints.size() > 65535) throw core::InputError(def.source + ": more than 65535 skinning matrices");
  std::vector<double> seconds;
  for (std::size_t i = 0; i < def.layers.size(); ++i) {
    if (options.progress) options.progress(i, def.layers.size());
    if (!def.layers[i].enabled) continue;
    const auto t0 = std::chrono::steady_clock::now();
    b.Build(i);
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  if (rig.bones.size() > 65535) throw core::InputError(def.source + ": more than 65535 rig bones");
  b.Blend();
  for (std::size_t i = 0; i < def.correctives.size(); ++i) rig.correctives.push_back(BuildCorrective(def, i, rig, b.nodes));
  std::string why;
  if (!rig.IsValid(&why)) throw core::InputError(def.source + ": the built rig is inconsistent: " + why);
  if (summary) {
    *summary = RigBuildSummary{};
    summary->vertices = rig.vertex_count;
    summary->blended = rig.blend.vertices.size();
    std::vector<bool> reached(rig.vertex_count, false);
    for (std::size_t l = 0; l < rig.layers.size(); ++l) {
      RigLayerSummary s;
      s.name = rig.layers[l].name;
      s.kind = ToString(b.layer_kind[l]);
      s.control_points = rig.layers[l].point_end - rig.layers[l].point_begin;
      s.vertices = b.layer_beta[l].size();
      for (const auto& [v, beta] : b.layer_beta[l]) {
        reached[v] = true;
        if (beta >= 1.0f) ++s.vertices_full;
      }
      s.table_bytes = rig.layers[l].table_bytes();
      s.bind_seconds = seconds[l];
      s.reused = b.layer_reuse[l] != nullptr;
      summary->layers.push_back(s);
    }
    summary->skin_only = static_cast<std::size_t>(std::count(reached.begin(), reached.end(), false));
    summary->bytes = rig.bytes();
    summary->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  b.rig.build_cache = std::move(b.cache);
  return std::move(b.rig);
}

}  // namespace exo::rig
