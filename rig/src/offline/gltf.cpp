// glTF 2.0 → rig::Scene (see exo/rig/offline/gltf.h).
#include "exo/rig/offline/gltf.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <functional>

#include "exo/core/offline/error.h"
#include "exo/core/offline/spec_node.h"
#include "gltf_model.h"

namespace exo::rig {
namespace {

std::string Idx(const char* array, std::size_t i) { return std::string(array) + "[" + std::to_string(i) + "]"; }

class Loader {
 public:
  Loader(const std::filesystem::path& file, const gltf::Document& doc)
      : file_(file.string()), m_(doc), r_(doc, file.string()) {}

  LoadedCharacter Load() {
    out_.file = file_;
    BuildHierarchy();
    LoadMeshes();
    LoadSkins();
    BuildInstances();
    LoadAnimations();
    LoadMaterials();
    out_.scene = std::move(scene_);
    return std::move(out_);
  }

 private:
  [[noreturn]] void Fail(const std::string& where, const std::string& message) const { r_.Fail(where, message); }
  int NodeCount() const { return static_cast<int>(m_.nodes.size()); }

  Transform NodeTransform(std::size_t n) {
    const gltf::Node& node = m_.nodes[n];
    const std::string where = Idx("nodes", n);
    Transform t;
    if (!node.matrix.empty()) {
      if (node.matrix.size() != 16) Fail(where + ".matrix", "expected 16 numbers");
      Eigen::Matrix4f mat;
      for (int i = 0; i < 16; ++i) mat(i % 4, i / 4) = static_cast<float>(node.matrix[static_cast<std::size_t>(i)]);
      if (!mat.allFinite()) Fail(where + ".matrix", "numbers must be finite");
      if (!DecomposeTrs(mat, &t))
        out_.warnings.push_back(where + ".matrix: has shear or zero scale; approximated by translation, rotation, scale");
      return t;
    }
    auto vec = [&](const std::vector<double>& v, std::size_t size, const char* field) {
      if (v.size() != size) Fail(where + "." + field, "expected " + std::to_string(size) + " numbers");
      for (double x : v)
        if (!std::isfinite(x)) Fail(where + "." + field, "numbers must be finite");
    };
    if (!node.translation.empty()) {
      vec(node.translation, 3, "translation");
      t.translation = Eigen::Vector3d(node.translation[0], node.translation[1], node.translation[2]).cast<float>();
    }
    if (!node.rotation.empty()) {
      vec(node.rotation, 4, "rotation");
      Eigen::Quaternionf q(static_cast<float>(node.rotation[3]), static_cast<float>(node.rotation[0]),
                           static_cast<float>(node.rotation[1]), static_cast<float>(node.rotation[2]));
      if (!(q.norm() > 1e-6f)) Fail(where + ".rotation", "is not a unit quaternion");
      t.rotation = q.normalized();
    }
    if (!node.scale.empty()) {
      vec(node.scale, 3, "scale");
      t.scale = Eigen::Vector3d(node.scale[0], node.scale[1], node.scale[2]).cast<float>();
    }
    return t;
  }

  // Every node becomes a joint, parents first: the default scene's roots depth-first, then the
  // remaining roots. A node with two parents or a cycle is an error naming the node.
  void BuildHierarchy() {
    const int n = NodeCount();
    std::vector<int> parent(static_cast<std::size_t>(n), -1);
    for (int i = 0; i < n; ++i) {
      const auto& ch = m_.nodes[static_cast<std::size_t>(i)].children;
      for (std::size_t k = 0; k < ch.size(); ++k) {
        const int c = ch[k];
        const std::string where = Idx("nodes", static_cast<std::size_t>(i)) + ".children[" + std::to_string(k) + "]";
        if (c < 0 || c >= n) Fail(where, "node " + std::to_string(c) + " does not exist");
        if (c == i) Fail(where, "node " + std::to_string(c) + " is its own child (cycle in the node hierarchy)");
        if (parent[static_cast<std::size_t>(c)] >= 0)
          Fail(where, "node " + std::to_string(c) + " already has parent " + std::to_string(parent[static_cast<std::size_t>(c)]));
        parent[static_cast<std::size_t>(c)] = i;
      }
    }
    // Scenes.
    for (std::size_t s = 0; s < m_.scenes.size(); ++s) {
      SceneInfo info;
      info.name = m_.scenes[s].name;
      for (std::size_t k = 0; k < m_.scenes[s].nodes.size(); ++k) {
        const int r = m_.scenes[s].nodes[k];
        const std::string where = Idx("scenes", s) + ".nodes[" + std::to_string(k) + "]";
        if (r < 0 || r >= n) Fail(where, "node " + std::to_string(r) + " does not exist");
        if (parent[static_cast<std::size_t>(r)] >= 0)
          Fail(where, "node " + std::to_string(r) + " is not a root (it is a child of node " +
                          std::to_string(parent[static_cast<std::size_t>(r)]) + ")");
        info.roots.push_back(r);
      }
      scene_.scenes.push_back(std::move(info));
    }
    if (m_.scene >= static_cast<int>(m_.scenes.size()))
      Fail("scene", "scene " + std::to_string(m_.scene) + " does not exist");
    scene_.default_scene = m_.scene >= 0 ? m_.scene : (m_.scenes.empty() ? -1 : 0);

    std::vector<int> roots;
    if (scene_.default_scene >= 0) roots = scene_.scenes[static_cast<std::size_t>(scene_.default_scene)].roots;
    else
      for (int i = 0; i < n; ++i)
        if (parent[static_cast<std::size_t>(i)] < 0) roots.push_back(i);
    scene_.joint_of_node.assign(static_cast<std::size_t>(n), -1);
    Skeleton& sk = scene_.skeleton;
    std::vector<int> stack;
    auto visit_tree = [&](int root) {
      if (scene_.joint_of_node[static_cast<std::size_t>(root)] >= 0) return;
      stack.assign(1, root);
      while (!stack.empty()) {
        const int v = stack.back();
        stack.pop_back();
        const std::int32_t j = sk.joint_count();
        scene_.joint_of_node[static_cast<std::size_t>(v)] = j;
        scene_.node_of_joint.push_back(v);
        sk.names.push_back(m_.nodes[static_cast<std::size_t>(v)].name);
        const int p = parent[static_cast<std::size_t>(v)];
        sk.parents.push_back(p < 0 ? -1 : scene_.joint_of_node[static_cast<std::size_t>(p)]);
        sk.rest.push_back(NodeTransform(static_cast<std::size_t>(v)));
        const auto& ch = m_.nodes[static_cast<std::size_t>(v)].children;
        for (auto it = ch.rbegin(); it != ch.rend(); ++it) stack.push_back(*it);  // keep child order
      }
    };
    for (int r : roots) visit_tree(r);
    scene_joints_ = sk.joint_count();
    for (int i = 0; i < n; ++i)
      if (parent[static_cast<std::size_t>(i)] < 0) visit_tree(i);
    for (int i = 0; i < n; ++i)
      if (scene_.joint_of_node[static_cast<std::size_t>(i)] < 0)
        Fail(Idx("nodes", static_cast<std::size_t>(i)), "cycle in the node hierarchy");
    scene_.node_mesh.assign(static_cast<std::size_t>(n), -1);
    scene_.node_skin.assign(static_cast<std::size_t>(n), -1);
    for (int i = 0; i < n; ++i) {
      const gltf::Node& node = m_.nodes[static_cast<std::size_t>(i)];
      const std::string where = Idx("nodes", static_cast<std::size_t>(i));
      if (node.mesh >= static_cast<int>(m_.meshes.size()) || node.mesh < -1)
        Fail(where + ".mesh", "mesh " + std::to_string(node.mesh) + " does not exist");
      if (node.skin >= static_cast<int>(m_.skins.size()) || node.skin < -1)
        Fail(where + ".skin", "skin " + std::to_string(node.skin) + " does not exist");
      scene_.node_mesh[static_cast<std::size_t>(i)] = node.mesh;
      scene_.node_skin[static_cast<std::size_t>(i)] = node.skin;
    }
  }

  void ReadVec3(int accessor, const std::string& where, std::size_t count, core::Points3f& out) {
    const gltf::Floats f = r_.ReadFloats(accessor, where, {gltf::Type::kVec3});
    if (f.count != count)
      Fail(where, "accessor " + std::to_string(accessor) + " has " + std::to_string(f.count) + " elements, POSITION has " +
                      std::to_string(count));
    out.resize(static_cast<Eigen::Index>(count), 3);
    for (std::size_t i = 0; i < f.values.size(); ++i)
      if (!std::isfinite(f.values[i])) Fail(where, "accessor " + std::to_string(accessor) + " has a non-finite value");
    std::copy(f.values.begin(), f.values.end(), out.data());
  }

  void LoadPrimitive(std::size_t mi, std::size_t pi, Primitive& p) {
    const gltf::Primitive& g = m_.meshes[mi].primitives[pi];
    const std::string where = Idx("meshes", mi) + ".primitives[" + std::to_string(pi) + "]";
    auto attr = [&](const char* name) {
      const auto it = g.attributes.find(name);
      return it == g.attributes.end() ? -1 : it->second;
    };
    const int pos = attr("POSITION");
    if (pos < 0) Fail(where + ".attributes", "no POSITION");
    const std::size_t n = r_.Count(pos, where + ".attributes.POSITION");
    ReadVec3(pos, where + ".attributes.POSITION", n, p.positions);
    if (const int a = attr("NORMAL"); a >= 0) {
      ReadVec3(a, where + ".attributes.NORMAL", n, p.normals);
      for (Eigen::Index v = 0; v < p.normals.rows(); ++v) {
        const float len = p.normals.row(v).norm();
        if (len > 0) p.normals.row(v) /= len;
      }
    }
    if (const int a = attr("TANGENT"); a >= 0) {
      const gltf::Floats f = r_.ReadFloats(a, where + ".attributes.TANGENT", {gltf::Type::kVec4});
      if (f.count != n) Fail(where + ".attributes.TANGENT", "count differs from POSITION's");
      p.tangents.resize(static_cast<Eigen::Index>(n), 4);
      std::copy(f.values.begin(), f.values.end(), p.tangents.data());
    }
    auto texcoords = [&](const char* name, Eigen::Matrix<float, Eigen::Dynamic, 2, Eigen::RowMajor>& out) {
      const int a = attr(name);
      if (a < 0) return;
      const std::string aw = where + ".attributes." + name;
      const gltf::Floats f = r_.ReadFloats(a, aw, {gltf::Type::kVec2});
      if (f.count != n) Fail(aw, "count differs from POSITION's");
      out.resize(static_cast<Eigen::Index>(n), 2);
      std::copy(f.values.begin(), f.values.end(), out.data());
    };
    texcoords("TEXCOORD_0", p.texcoords);
    texcoords("TEXCOORD_1", p.texcoords1);
    if (const int a = attr("COLOR_0"); a >= 0) {
      const std::string aw = where + ".attributes.COLOR_0";
      const gltf::Floats f = r_.ReadFloats(a, aw, {gltf::Type::kVec3, gltf::Type::kVec4});
      if (f.count != n) Fail(aw, "count differs from POSITION's");
      p.colors.setOnes(static_cast<Eigen::Index>(n), 4);
      const std::size_t nc = static_cast<std::size_t>(f.components);
      for (std::size_t v = 0; v < n; ++v)
        for (std::size_t c = 0; c < nc; ++c) {
          const float x = f.values[v * nc + c];
          if (!std::isfinite(x)) Fail(aw, "vertex " + std::to_string(v) + ": a value is not finite");
          p.colors(static_cast<Eigen::Index>(v), static_cast<Eigen::Index>(c)) = std::clamp(x, 0.0f, 1.0f);
        }
    }
    p.material = g.material;
    const auto it_materials = m_.json.find("materials");
    const int materials = it_materials != m_.json.end() && it_materials->is_array() ? static_cast<int>(it_materials->size()) : 0;
    if (g.material >= materials || g.material < -1)
      Fail(where + ".material", "material " + std::to_string(g.material) + " does not exist");
    // Indices and mode.
    std::vector<std::uint32_t> idx;
    if (g.indices >= 0) {
      idx = r_.ReadUints(g.indices, where + ".indices", {gltf::Type::kScalar});
      for (std::size_t k = 0; k < idx.size(); ++k)
        if (idx[k] >= n)
          Fail(where + ".indices", "index " + std::to_string(idx[k]) + " (element " + std::to_string(k) +
                                       ") out of range (" + std::to_string(n) + " vertices)");
    } else {
      idx.resize(n);
      for (std::size_t k = 0; k < n; ++k) idx[k] = static_cast<std::uint32_t>(k);
    }
    p.mode = g.mode < 0 ? 4 : g.mode;
    if (p.mode == 4) {
      idx.resize(idx.size() / 3 * 3);
      p.triangles = std::move(idx);
    } else if (p.mode == 5) {
      for (std::size_t k = 2; k < idx.size(); ++k) {
        if (k % 2 == 0) p.triangles.insert(p.triangles.end(), {idx[k - 2], idx[k - 1], idx[k]});
        else p.triangles.insert(p.triangles.end(), {idx[k - 1], idx[k - 2], idx[k]});
      }
    } else if (p.mode == 6) {
      for (std::size_t k = 2; k < idx.size(); ++k) p.triangles.insert(p.triangles.end(), {idx[0], idx[k - 1], idx[k]});
    } else if (p.mode > 6) {
      Fail(where + ".mode", "mode " + std::to_string(p.mode) + " is not valid");
    }
    // Skin attributes.
    const int j0 = attr("JOINTS_0"), w0 = attr("WEIGHTS_0"), j1 = attr("JOINTS_1"), w1 = attr("WEIGHTS_1");
    if ((j0 >= 0) != (w0 >= 0)) Fail(where + ".attributes", "JOINTS_0 and WEIGHTS_0 must come together");
    if ((j1 >= 0) != (w1 >= 0)) Fail(where + ".attributes", "JOINTS_1 and WEIGHTS_1 must come together");
    if (j1 >= 0 && j0 < 0) Fail(where + ".attributes", "JOINTS_1 without JOINTS_0");
    if (j0 >= 0) {
      const int sets = j1 >= 0 ? 2 : 1;
      const std::size_t k = static_cast<std::size_t>(4 * sets);
      p.influences = static_cast<std::int32_t>(k);
      p.joints.assign(n * k, 0);
      p.weights.assign(n * k, 0.0f);
      for (int s = 0; s < sets; ++s) {
        const std::string jn = where + ".attributes.JOINTS_" + std::to_string(s);
        const std::string wn = where + ".attributes.WEIGHTS_" + std::to_string(s);
        const auto joints = r_.ReadUints(s == 0 ? j0 : j1, jn, {gltf::Type::kVec4});
        const gltf::Floats weights = r_.ReadFloats(s == 0 ? w0 : w1, wn, {gltf::Type::kVec4});
        if (joints.size() != 4 * n) Fail(jn, "count differs from POSITION's");
        if (weights.count != n) Fail(wn, "count differs from POSITION's");
        for (std::size_t v = 0; v < n; ++v)
          for (std::size_t c = 0; c < 4; ++c) {
            const float w = weights.values[v * 4 + c];
            if (!std::isfinite(w) || w < 0.0f)
              Fail(wn, "vertex " + std::to_string(v) + ": weight " + std::to_string(w) + " is not a finite non-negative number");
            const std::uint32_t j = joints[v * 4 + c];
            if (j > 65535) Fail(jn, "joint index " + std::to_string(j) + " is too large");
            p.joints[v * k + 4 * static_cast<std::size_t>(s) + c] = w > 0.0f ? static_cast<std::uint16_t>(j) : 0;
            p.weights[v * k + 4 * static_cast<std::size_t>(s) + c] = w;
          }
      }
      // Normalise (glTF requires sums of 1; exporters get it wrong).
      std::size_t fixed = 0, zero = 0;
      for (std::size_t v = 0; v < n; ++v) {
        double sum = 0;
        for (std::size_t c = 0; c < k; ++c) sum += p.weights[v * k + c];
        if (sum == 0.0) {
          p.weights[v * k] = 1.0f;
          ++zero;
          continue;
        }
        if (std::abs(sum - 1.0) > 2e-3) ++fixed;  // the glTF-Validator's tolerance is of this order
        for (std::size_t c = 0; c < k; ++c) p.weights[v * k + c] = static_cast<float>(p.weights[v * k + c] / sum);
      }
      if (fixed > 0)
        out_.warnings.push_back(where + ": " + std::to_string(fixed) + " of " + std::to_string(n) +
                                  " vertices have weights that do not sum to 1; normalised");
      if (zero > 0)
        out_.warnings.push_back(where + ": " + std::to_string(zero) + " of " + std::to_string(n) +
                                  " vertices have all-zero weights; bound to their first joint");
    }
    // Morph targets.
    p.target_count = static_cast<std::int32_t>(g.targets.size());
    if (!g.targets.empty()) {
      const std::size_t t = g.targets.size();
      if (t * n > (std::size_t(1) << 26))
        Fail(where + ".targets", std::to_string(t) + " morph targets of " + std::to_string(n) + " vertices are too many");
      p.morph_positions.setZero(static_cast<Eigen::Index>(t * n), 3);
      bool any_normals = false;
      for (const auto& tg : g.targets) any_normals = any_normals || tg.count("NORMAL") > 0;
      if (any_normals && p.normals.rows() > 0) p.morph_normals.setZero(static_cast<Eigen::Index>(t * n), 3);
      core::Points3f tmp;
      for (std::size_t ti = 0; ti < t; ++ti) {
        const std::string tw = where + ".targets[" + std::to_string(ti) + "]";
        if (auto it = g.targets[ti].find("POSITION"); it != g.targets[ti].end()) {
          ReadVec3(it->second, tw + ".POSITION", n, tmp);
          p.morph_positions.middleRows(static_cast<Eigen::Index>(ti * n), static_cast<Eigen::Index>(n)) = tmp;
        }
        if (auto it = g.targets[ti].find("NORMAL"); it != g.targets[ti].end() && p.morph_normals.rows() > 0) {
          ReadVec3(it->second, tw + ".NORMAL", n, tmp);
          p.morph_normals.middleRows(static_cast<Eigen::Index>(ti * n), static_cast<Eigen::Index>(n)) = tmp;
        }
      }
    }
  }

  void LoadMeshes() {
    for (std::size_t mi = 0; mi < m_.meshes.size(); ++mi) {
      const gltf::Mesh& gm = m_.meshes[mi];
      SceneMesh mesh;
      mesh.name = gm.name;
      if (gm.primitives.empty()) Fail(Idx("meshes", mi) + ".primitives", "a mesh needs at least one primitive");
      mesh.primitives.resize(gm.primitives.size());
      for (std::size_t pi = 0; pi < gm.primitives.size(); ++pi) LoadPrimitive(mi, pi, mesh.primitives[pi]);
      for (std::size_t pi = 1; pi < gm.primitives.size(); ++pi)
        if (mesh.primitives[pi].target_count != mesh.primitives[0].target_count)
          Fail(Idx("meshes", mi) + ".primitives[" + std::to_string(pi) + "].targets",
               "all primitives of a mesh must have the same number of morph targets");
      for (double w : gm.weights) mesh.default_weights.push_back(static_cast<float>(w));
      if (!mesh.default_weights.empty() &&
          mesh.default_weights.size() != static_cast<std::size_t>(mesh.target_count()))
        Fail(Idx("meshes", mi) + ".weights", std::to_string(mesh.default_weights.size()) + " weights for " +
                                                 std::to_string(mesh.target_count()) + " morph targets");
      scene_.meshes.push_back(std::move(mesh));
    }
  }

  void LoadSkins() {
    std::int32_t offset = 0;
    for (std::size_t si = 0; si < m_.skins.size(); ++si) {
      const gltf::Skin& gs = m_.skins[si];
      const std::string where = Idx("skins", si);
      Skin skin;
      skin.name = gs.name;
      if (gs.joints.empty()) Fail(where + ".joints", "a skin needs at least one joint");
      for (std::size_t k = 0; k < gs.joints.size(); ++k) {
        const int nd = gs.joints[k];
        if (nd < 0 || nd >= NodeCount())
          Fail(where + ".joints[" + std::to_string(k) + "]", "node " + std::to_string(nd) + " does not exist");
        skin.joints.push_back(scene_.joint_of_node[static_cast<std::size_t>(nd)]);
      }
      if (gs.skeleton >= NodeCount() || gs.skeleton < -1)
        Fail(where + ".skeleton", "node " + std::to_string(gs.skeleton) + " does not exist");
      skin.skeleton = gs.skeleton >= 0 ? scene_.joint_of_node[static_cast<std::size_t>(gs.skeleton)] : -1;
      skin.joint_from_bind.assign(gs.joints.size(), Eigen::Matrix4f::Identity());
      if (gs.inverseBindMatrices >= 0) {
        const gltf::Floats f = r_.ReadFloats(gs.inverseBindMatrices, where + ".inverseBindMatrices", {gltf::Type::kMat4});
        if (f.count < gs.joints.size())
          Fail(where + ".inverseBindMatrices",
               std::to_string(f.count) + " matrices for " + std::to_string(gs.joints.size()) + " joints");
        for (std::size_t k = 0; k < gs.joints.size(); ++k) {
          Eigen::Matrix4f& mat = skin.joint_from_bind[k];
          for (int i = 0; i < 16; ++i) mat(i % 4, i / 4) = f.values[k * 16 + static_cast<std::size_t>(i)];
          if (!mat.allFinite())
            Fail(where + ".inverseBindMatrices", "matrix " + std::to_string(k) + " has a non-finite value");
        }
      }
      skin.matrix_offset = offset;
      offset += static_cast<std::int32_t>(skin.joints.size());
      scene_.skins.push_back(std::move(skin));
    }
  }

  void BuildInstances() {
    node_weights_.assign(static_cast<std::size_t>(NodeCount()), -1);
    for (std::int32_t j = 0; j < scene_joints_; ++j) {
      const int nd = scene_.node_of_joint[static_cast<std::size_t>(j)];
      const int mi = scene_.node_mesh[static_cast<std::size_t>(nd)];
      if (mi < 0) continue;
      const gltf::Node& node = m_.nodes[static_cast<std::size_t>(nd)];
      MeshInstance inst;
      inst.name = node.name.empty() ? "node_" + std::to_string(nd) : node.name;
      inst.joint = j;
      inst.mesh = mi;
      inst.skin = scene_.node_skin[static_cast<std::size_t>(nd)];
      const SceneMesh& mesh = scene_.meshes[static_cast<std::size_t>(mi)];
      if (inst.skin >= 0) {
        const std::size_t joints = scene_.skins[static_cast<std::size_t>(inst.skin)].joints.size();
        for (std::size_t pi = 0; pi < mesh.primitives.size(); ++pi) {
          const Primitive& p = mesh.primitives[pi];
          for (std::size_t i = 0; i < p.joints.size(); ++i)
            if (p.joints[i] >= joints)
              Fail("meshes[" + std::to_string(mi) + "].primitives[" + std::to_string(pi) + "].attributes.JOINTS_" +
                       std::to_string((i % static_cast<std::size_t>(p.influences)) / 4),
                   "vertex " + std::to_string(i / static_cast<std::size_t>(p.influences)) + ": joint " +
                       std::to_string(p.joints[i]) + " does not exist in skins[" + std::to_string(inst.skin) +
                       "] (" + std::to_string(joints) + " joints; used by nodes[" + std::to_string(nd) + "])");
        }
      }
      inst.weight_count = mesh.target_count();
      inst.weights_offset = static_cast<std::int32_t>(scene_.rest_weights.size());
      node_weights_[static_cast<std::size_t>(nd)] = inst.weights_offset;
      // glTF precedence: node.weights, then mesh.weights, then 0.
      std::vector<float> w(static_cast<std::size_t>(inst.weight_count), 0.0f);
      if (!node.weights.empty()) {
        if (node.weights.size() != w.size())
          Fail(Idx("nodes", static_cast<std::size_t>(nd)) + ".weights",
               std::to_string(node.weights.size()) + " weights for " + std::to_string(w.size()) + " morph targets");
        for (std::size_t i = 0; i < w.size(); ++i) w[i] = static_cast<float>(node.weights[i]);
      } else if (!mesh.default_weights.empty()) {
        w = mesh.default_weights;
      }
      scene_.rest_weights.insert(scene_.rest_weights.end(), w.begin(), w.end());
      scene_.instances.push_back(std::move(inst));
    }
  }

  void LoadAnimations() {
    for (std::size_t ai = 0; ai < m_.animations.size(); ++ai) {
      const gltf::Animation& ga = m_.animations[ai];
      const std::string where = Idx("animations", ai);
      Animation anim;
      anim.name = ga.name;
      for (std::size_t si = 0; si < ga.samplers.size(); ++si) {
        const gltf::AnimationSampler& gs = ga.samplers[si];
        const std::string sw = where + ".samplers[" + std::to_string(si) + "]";
        AnimationSampler s;
        if (gs.interpolation == "STEP") s.interpolation = Interpolation::kStep;
        else if (gs.interpolation == "LINEAR" || gs.interpolation.empty()) s.interpolation = Interpolation::kLinear;
        else if (gs.interpolation == "CUBICSPLINE") s.interpolation = Interpolation::kCubicSpline;
        else Fail(sw + ".interpolation", "\"" + gs.interpolation + "\" is not STEP, LINEAR or CUBICSPLINE");
        const gltf::Floats in = r_.ReadFloats(gs.input, sw + ".input", {gltf::Type::kScalar});
        if (in.count == 0) Fail(sw + ".input", "no keys");
        for (std::size_t k = 0; k < in.count; ++k) {
          if (!std::isfinite(in.values[k])) Fail(sw + ".input", "key " + std::to_string(k) + " is not finite");
          if (k > 0 && !(in.values[k] > in.values[k - 1]))
            Fail(sw + ".input", "key times must increase strictly (key " + std::to_string(k) + ")");
        }
        s.times = in.values;
        const gltf::Floats out = r_.ReadFloats(gs.output, sw + ".output", {});
        for (float v : out.values)
          if (!std::isfinite(v)) Fail(sw + ".output", "a value is not finite");
        const std::size_t per_key = s.interpolation == Interpolation::kCubicSpline ? 3 : 1;
        const std::size_t floats = out.values.size(), keys = in.count * per_key;
        if (floats % keys != 0 || floats == 0)
          Fail(sw + ".output", std::to_string(out.count) + " elements do not fit " + std::to_string(in.count) +
                                   " keys" + (per_key == 3 ? " (3 per key for CUBICSPLINE)" : ""));
        s.components = static_cast<std::int32_t>(floats / keys);
        s.values = out.values;
        anim.duration = std::max(anim.duration, s.times.back());
        anim.samplers.push_back(std::move(s));
      }
      for (std::size_t ci = 0; ci < ga.channels.size(); ++ci) {
        const gltf::AnimationChannel& gc = ga.channels[ci];
        const std::string cw = where + ".channels[" + std::to_string(ci) + "]";
        if (gc.sampler < 0 || static_cast<std::size_t>(gc.sampler) >= anim.samplers.size())
          Fail(cw + ".sampler", "sampler " + std::to_string(gc.sampler) + " does not exist");
        if (gc.target_node < 0) continue;  // targets defined by extensions only
        if (gc.target_node >= NodeCount())
          Fail(cw + ".target.node", "node " + std::to_string(gc.target_node) + " does not exist");
        AnimationChannel ch;
        ch.sampler = gc.sampler;
        ch.joint = scene_.joint_of_node[static_cast<std::size_t>(gc.target_node)];
        const AnimationSampler& s = anim.samplers[static_cast<std::size_t>(gc.sampler)];
        if (gc.target_path == "translation" || gc.target_path == "scale" || gc.target_path == "rotation") {
          ch.path = gc.target_path == "translation" ? ChannelPath::kTranslation
                    : gc.target_path == "scale"     ? ChannelPath::kScale
                                                    : ChannelPath::kRotation;
          const int want = ch.path == ChannelPath::kRotation ? 4 : 3;
          if (s.components != want)
            Fail(cw, "sampler " + std::to_string(gc.sampler) + " has " + std::to_string(s.components) +
                         " components per key, " + gc.target_path + " needs " + std::to_string(want));
        } else if (gc.target_path == "weights") {
          ch.path = ChannelPath::kWeights;
          const int mi = scene_.node_mesh[static_cast<std::size_t>(gc.target_node)];
          const int targets = mi >= 0 ? scene_.meshes[static_cast<std::size_t>(mi)].target_count() : 0;
          if (targets == 0) Fail(cw + ".target.node", "node " + std::to_string(gc.target_node) + " has no morph targets");
          if (s.components != targets)
            Fail(cw, "sampler " + std::to_string(gc.sampler) + " has " + std::to_string(s.components) +
                         " weights per key, the mesh has " + std::to_string(targets) + " morph targets");
          ch.weights_offset = node_weights_[static_cast<std::size_t>(gc.target_node)];
          if (ch.weights_offset < 0) continue;  // the node is not in the default scene
        } else {
          Fail(cw + ".target.path", "\"" + gc.target_path + "\" is not translation, rotation, scale or weights");
        }
        anim.channels.push_back(ch);
      }
      scene_.animations.push_back(std::move(anim));
    }
  }

  // A textureInfo (index, texCoord) and its KHR_texture_transform (offset, rotation, scale, texCoord).
  GltfTextureRef TextureRef(const core::SpecNode& info) {
    GltfTextureRef ref;
    info.ExpectObject();
    ref.texture = static_cast<std::int32_t>(info["index"].Integer());
    if (ref.texture < 0 || ref.texture >= static_cast<int>(out_.textures.size()))
      info["index"].Fail("texture " + std::to_string(ref.texture) + " does not exist");
    ref.texcoord = static_cast<std::int32_t>(std::clamp(info.Integer("texCoord", 0), 0ll, 1ll << 20));
    auto ext = info.Find("extensions");
    auto t = ext ? ext->Find("KHR_texture_transform") : std::nullopt;
    if (!t) return ref;
    t->ExpectObject();
    ref.has_transform = true;
    if (auto o = t->Find("offset")) ref.offset = o->Vec2().cast<float>();
    if (auto o = t->Find("scale")) ref.scale = o->Vec2().cast<float>();
    ref.rotation = static_cast<float>(t->Number("rotation", 0.0));
    ref.texcoord = static_cast<std::int32_t>(std::clamp(t->Integer("texCoord", ref.texcoord), 0ll, 1ll << 20));
    return ref;
  }

  // Materials, textures, samplers and images, for drawing (the rig does not need them).
  void LoadMaterials() {
    const core::SpecNode root(m_.json, file_);
    for (std::size_t i = 0; i < m_.images.size(); ++i) {
      const gltf::Image& im = m_.images[i];
      GltfImage out;
      out.name = im.name;
      out.mime_type = im.mimeType;
      auto ends = [&](const char* e) {
        const std::string s(e);
        return im.uri.size() >= s.size() &&
               std::equal(s.rbegin(), s.rend(), im.uri.rbegin(), [](char a, char b) { return a == std::tolower(b); });
      };
      if (out.mime_type.empty())
        out.mime_type = ends(".png")                       ? "image/png"
                        : (ends(".jpg") || ends(".jpeg")) ? "image/jpeg"
                        : ends(".webp")                    ? "image/webp"
                        : ends(".ktx2")                    ? "image/ktx2"
                                                           : "";
      out.bytes = im.bytes;
      out_.images.push_back(std::move(out));
    }
    std::vector<GltfTexture> samplers;
    if (auto arr = root.Find("samplers"))
      for (std::size_t i = 0; i < arr->ArraySize(); ++i) {
        const core::SpecNode e = arr->At(i);
        GltfTexture t;
        t.mag_filter = static_cast<std::int32_t>(e.Integer("magFilter", -1));
        t.min_filter = static_cast<std::int32_t>(e.Integer("minFilter", -1));
        t.wrap_s = static_cast<std::int32_t>(e.Integer("wrapS", 10497));
        t.wrap_t = static_cast<std::int32_t>(e.Integer("wrapT", 10497));
        samplers.push_back(t);
      }
    if (auto arr = root.Find("textures"))
      for (std::size_t i = 0; i < arr->ArraySize(); ++i) {
        const core::SpecNode e = arr->At(i);
        e.ExpectObject();
        GltfTexture t;
        if (auto smp = e.Find("sampler")) {
          const long long k = smp->Integer();
          if (k < 0 || k >= static_cast<long long>(samplers.size())) smp->Fail("sampler " + std::to_string(k) + " does not exist");
          t = samplers[static_cast<std::size_t>(k)];
        }
        t.image = static_cast<std::int32_t>(e.Integer("source", -1));
        if (t.image < -1 || t.image >= static_cast<int>(out_.images.size()))
          e["source"].Fail("image " + std::to_string(t.image) + " does not exist");
        out_.textures.push_back(t);
      }
    if (auto arr = root.Find("materials"))
      for (std::size_t i = 0; i < arr->ArraySize(); ++i) {
        const core::SpecNode e = arr->At(i);
        e.ExpectObject();
        GltfMaterial mat;
        if (auto n = e.Find("name")) mat.name = n->String();
        if (auto pbr = e.Find("pbrMetallicRoughness")) {
          pbr->ExpectObject();
          if (auto f = pbr->Find("baseColorFactor")) {
            const std::vector<double> v = f->Numbers(4);
            mat.base_color_factor = Eigen::Vector4d(v[0], v[1], v[2], v[3]).cast<float>();
          }
          if (auto t = pbr->Find("baseColorTexture")) mat.base_color_texture = TextureRef(*t);
          mat.metallic_factor = static_cast<float>(pbr->Number("metallicFactor", 1.0));
          mat.roughness_factor = static_cast<float>(pbr->Number("roughnessFactor", 1.0));
        }
        if (auto t = e.Find("normalTexture")) {
          mat.normal_texture = TextureRef(*t);
          mat.normal_scale = static_cast<float>(t->Number("scale", 1.0));
        }
        if (auto f = e.Find("emissiveFactor")) mat.emissive_factor = f->Vec3().cast<float>();
        const std::string alpha = e.Choice("alphaMode", {"OPAQUE", "MASK", "BLEND"}, "OPAQUE");
        mat.alpha_mode = alpha == "MASK" ? AlphaMode::kMask : alpha == "BLEND" ? AlphaMode::kBlend : AlphaMode::kOpaque;
        mat.alpha_cutoff = static_cast<float>(e.Number("alphaCutoff", 0.5));
        mat.double_sided = e.Bool("doubleSided", false);
        if (auto ext = e.Find("extensions")) mat.unlit = ext->Has("KHR_materials_unlit");
        out_.materials.push_back(std::move(mat));
      }
  }

  std::string file_;
  const gltf::Document& m_;
  gltf::AccessorReader r_;
  LoadedCharacter out_;
  Scene scene_;
  std::int32_t scene_joints_ = 0;
  std::vector<std::int32_t> node_weights_;
};

}  // namespace

LoadedCharacter LoadGltf(const std::filesystem::path& file, const GltfLoadOptions& options) {
  std::vector<std::string> warnings;
  gltf::Document doc = gltf::ReadDocument(file, options.load_images, &warnings);
  // Before any accessor is read: a required extension exoskin cannot honour is named, not
  // mistaken for a broken accessor.
  gltf::CheckRequiredExtensions(doc, file.string());
  gltf::Decompress(doc, file.string());
  if (options.load_images) gltf::LoadImageBytes(doc, &warnings);
  LoadedCharacter out;
  try {
    out = Loader(file, doc).Load();
  } catch (const core::InputError& e) {
    throw core::InputError(gltf::Printable(e.what()));
  }
  out.warnings.insert(out.warnings.end(), warnings.begin(), warnings.end());
  for (std::string& w : out.warnings) w = gltf::Printable(w);
  return out;
}

nlohmann::json SceneInfoJson(const LoadedCharacter& character) {
  using nlohmann::json;
  const Scene& scene = character.scene;
  json out;
  out["file"] = character.file.string();
  json scenes = json::array();
  for (const SceneInfo& s : scene.scenes) scenes.push_back({{"name", s.name}, {"roots", s.roots}});
  out["scenes"] = scenes;
  out["scene"] = scene.default_scene;
  out["nodes"] = scene.joint_of_node.size();
  json meshes = json::array();
  for (const SceneMesh& m : scene.meshes) {
    json prims = json::array();
    for (const Primitive& p : m.primitives)
      prims.push_back({{"vertices", p.vertex_count()},
                       {"triangles", p.triangle_count()},
                       {"morph_targets", p.target_count},
                       {"influences", p.influences},
                       {"normals", p.normals.rows() > 0},
                       {"colors", p.colors.rows() > 0},
                       {"texcoord_sets", p.texcoords1.rows() > 0 ? 2 : p.texcoords.rows() > 0 ? 1 : 0},
                       {"material", p.material}});
    meshes.push_back({{"name", m.name}, {"primitives", prims}});
  }
  out["meshes"] = meshes;
  json skins = json::array();
  for (const Skin& s : scene.skins) {
    // The root: skin.skeleton when given, else the joint that is an ancestor of all the others
    // (the first joint in parents-first order whose parent is not a joint of the skin).
    std::int32_t root = s.skeleton;
    if (root < 0) {
      std::int32_t best = -1;
      for (std::int32_t j : s.joints) {
        const std::int32_t p = scene.skeleton.parents[static_cast<std::size_t>(j)];
        if (std::find(s.joints.begin(), s.joints.end(), p) == s.joints.end() && (best < 0 || j < best)) best = j;
      }
      root = best;
    }
    skins.push_back({{"name", s.name},
                     {"joints", s.joints.size()},
                     {"root", root >= 0 ? json(scene.node_of_joint[static_cast<std::size_t>(root)]) : json(nullptr)}});
  }
  out["skins"] = skins;
  json anims = json::array();
  for (const Animation& a : scene.animations) {
    json interps = json::array();
    for (Interpolation i : {Interpolation::kStep, Interpolation::kLinear, Interpolation::kCubicSpline})
      if (std::any_of(a.samplers.begin(), a.samplers.end(), [&](const AnimationSampler& s) { return s.interpolation == i; }))
        interps.push_back(ToString(i));
    json paths = json::array();
    for (ChannelPath p : {ChannelPath::kTranslation, ChannelPath::kRotation, ChannelPath::kScale, ChannelPath::kWeights})
      if (std::any_of(a.channels.begin(), a.channels.end(), [&](const AnimationChannel& c) { return c.path == p; }))
        paths.push_back(ToString(p));
    anims.push_back({{"name", a.name},
                     {"duration", a.duration},
                     {"channels", a.channels.size()},
                     {"interpolations", interps},
                     {"paths", paths}});
  }
  out["animations"] = anims;
  json instances = json::array();
  for (const MeshInstance& i : scene.instances)
    instances.push_back({{"name", i.name}, {"node", scene.node_of_joint[static_cast<std::size_t>(i.joint)]},
                         {"mesh", i.mesh}, {"skin", i.skin >= 0 ? json(i.skin) : json(nullptr)}});
  out["instances"] = instances;
  json materials = json::array();
  for (const GltfMaterial& m : character.materials) {
    static const char* kAlpha[] = {"OPAQUE", "MASK", "BLEND"};
    materials.push_back({{"name", m.name},
                         {"base_color_factor", {m.base_color_factor[0], m.base_color_factor[1], m.base_color_factor[2], m.base_color_factor[3]}},
                         {"base_color_texture", m.base_color_texture.texture},
                         {"alpha_mode", kAlpha[static_cast<int>(m.alpha_mode)]},
                         {"double_sided", m.double_sided}});
  }
  out["materials"] = materials;
  out["warnings"] = character.warnings;
  return out;
}

core::ObjMesh SceneObjMesh(const Scene& scene, core::Mesh mesh) {
  core::ObjMesh out(std::move(mesh));
  std::int32_t face = 0;
  for (const MeshInstance& inst : scene.instances) {
    const SceneMesh& sm = scene.meshes[static_cast<std::size_t>(inst.mesh)];
    for (std::size_t p = 0; p < sm.primitives.size(); ++p) {
      out.groups.push_back({'o', inst.name + "_p" + std::to_string(p), face});
      face += static_cast<std::int32_t>(sm.primitives[p].triangles.size() / 3);
    }
  }
  return out;
}

}  // namespace exo::rig
