// exo-gen-assets OUT_DIR — writes the bundled procedural assets (the recipe is this file):
//   arm.obj     a capped cylinder along +z (radius 0.1, length 1, 48 around × 96 along), quads and
//               triangle fans at the caps: the demo's limb.
//   sphere.obj  a UV sphere of radius 1 (64 × 32), quads and triangles, for closed-mesh tests.
//   arm_cage.obj       a Catmull-Clark cage around arm.obj: a closed 8-sided prism of radius 0.18
//                      over z in [-0.1, 1.1], 23 segments, triangle fans as caps (200 faces);
//   arm_cage.cage.json its sidecar: the two cap rims as infinitely sharp creases (sharpness 10);
//   arm_cage_bent.obj  the same cage bent above z = 0.5 about a centre 0.6 below the axis (−y),
//                      θ = (z − 0.5)/0.6: the deformed cage of assets/demo/arm-cage.json.
//   gltf/arm.glb        a skinned, animated arm (docs/testing.md, "Bundled glTF characters").
//   gltf/morph_blob.gltf a sphere with two morph targets and a morph-weight animation.
//   gltf/two_skins.glb  two legs, each with its own skin, three primitives and three materials.
//   gltf/figure.glb     the tube figure (spine, neck, arms, legs, a tail), skinned and walking.
// Every file depends only on this recipe: the same build writes the same bytes (a test checks the
// committed copies against a fresh run).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <numbers>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"
#include "exo/rig/offline/procedural.h"
#include "gltf_writer.h"

namespace {

// The generated meshes carry an `o` group, as OBJ files: ObjMesh.
using Mesh = exo::core::ObjMesh;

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

// ---- glTF characters (assets/gltf/) ----------------------------------------------------------
// All arithmetic is in double, rounded to float once when stored, so the bytes are the recipe's.

using nlohmann::json;
using exo::gen::GltfWriter;
constexpr double kPi = std::numbers::pi;

double Smoothstep(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

void Put(std::vector<float>& v, std::initializer_list<double> xs) {
  for (const double x : xs) v.push_back(static_cast<float>(x));
}

/// (x, y, z, w) of a rotation by `degrees` about the unit axis (ax, ay, az).
std::vector<double> AxisAngle(double ax, double ay, double az, double degrees) {
  const double h = degrees * kPi / 360.0, s = std::sin(h);
  return {ax * s, ay * s, az * s, std::cos(h)};
}

/// A triangle mesh with per-vertex attributes (positions, unit normals, tangents with w = 1,
/// texture coordinates) and up to two joint influences per vertex.
struct Surface {
  std::vector<double> pos, nrm, tan, uv;  // 3, 3, 4, 2 per vertex
  std::vector<int> j0, j1;                // influences: joint j0 with 1 − t, j1 with t
  std::vector<double> t;
  std::vector<std::uint32_t> tri;
  int vertices() const { return static_cast<int>(pos.size() / 3); }
  void Add(const double p[3], const double n[3], const double tg[3], double u, double v) {
    pos.insert(pos.end(), p, p + 3);
    nrm.insert(nrm.end(), n, n + 3);
    tan.insert(tan.end(), {tg[0], tg[1], tg[2], 1.0});
    uv.insert(uv.end(), {u, v});
    j0.push_back(0), j1.push_back(0), t.push_back(0.0);
  }
  /// Adds triangle (a, b, c) turned so that it faces along its vertices' normals.
  void Face(std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    double e1[3], e2[3], dot = 0;
    for (int k = 0; k < 3; ++k) e1[k] = pos[3 * b + k] - pos[3 * a + k], e2[k] = pos[3 * c + k] - pos[3 * a + k];
    const double fn[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    for (int k = 0; k < 3; ++k) dot += fn[k] * (nrm[3 * a + k] + nrm[3 * b + k] + nrm[3 * c + k]);
    if (dot >= 0) tri.insert(tri.end(), {a, b, c});
    else tri.insert(tri.end(), {a, c, b});
  }
};

/// A closed tube of `radius` along +x over [0, length]: `segments` + 1 rings of `around` vertices
/// (ring j at x = length·j/segments, vertex j·around + i at angle 2πi/around from +y towards +z)
/// and two cap centres (the last two vertices), triangle fans at the caps. The joints sit on the
/// axis at `joint_x` (the first at 0); across joint k the weights blend from joint k − 1 to
/// joint k by smoothstep over x ∈ [x_k − radius, x_k + radius], elsewhere a vertex follows the
/// joint whose segment holds it alone.
Surface Tube(double radius, double length, int around, int segments, const std::vector<double>& joint_x) {
  Surface s;
  auto bind = [&](int v, double x) {
    int lo = 0;
    double t = 0;
    for (std::size_t k = 1; k < joint_x.size(); ++k) {
      if (x >= joint_x[k] + radius) {
        lo = static_cast<int>(k);
        continue;
      }
      if (x > joint_x[k] - radius) {
        lo = static_cast<int>(k) - 1;
        t = Smoothstep((x - (joint_x[k] - radius)) / (2.0 * radius));
      }
      break;
    }
    s.j0[static_cast<std::size_t>(v)] = lo;
    s.j1[static_cast<std::size_t>(v)] = t > 0 ? lo + 1 : 0;
    s.t[static_cast<std::size_t>(v)] = t;
  };
  for (int j = 0; j <= segments; ++j)
    for (int i = 0; i < around; ++i) {
      const double a = 2.0 * kPi * i / around, x = length * j / segments;
      const double p[3] = {x, radius * std::cos(a), radius * std::sin(a)}, n[3] = {0, std::cos(a), std::sin(a)},
                   tg[3] = {0, -std::sin(a), std::cos(a)};
      s.Add(p, n, tg, static_cast<double>(i) / around, static_cast<double>(j) / segments);
      bind(s.vertices() - 1, x);
    }
  const double p0[3] = {0, 0, 0}, n0[3] = {-1, 0, 0}, p1[3] = {length, 0, 0}, n1[3] = {1, 0, 0}, tg[3] = {0, 0, 1};
  s.Add(p0, n0, tg, 0.5, 0.0);
  bind(s.vertices() - 1, 0.0);
  s.Add(p1, n1, tg, 0.5, 1.0);
  bind(s.vertices() - 1, length);
  const auto c0 = static_cast<std::uint32_t>(s.vertices() - 2), c1 = c0 + 1;
  for (int j = 0; j < segments; ++j)
    for (int i = 0; i < around; ++i) {
      const auto a = static_cast<std::uint32_t>(j * around + i), b = static_cast<std::uint32_t>(j * around + (i + 1) % around);
      const auto A = a + static_cast<std::uint32_t>(around), B = b + static_cast<std::uint32_t>(around);
      s.Face(a, b, B);
      s.Face(a, B, A);
    }
  const auto last = static_cast<std::uint32_t>(segments * around);
  for (int i = 0; i < around; ++i) {
    const auto i0 = static_cast<std::uint32_t>(i), i1 = static_cast<std::uint32_t>((i + 1) % around);
    s.Face(c0, i1, i0);
    s.Face(c1, last + i0, last + i1);
  }
  return s;
}

/// `s` turned by +90° about z (+x becomes +y) and moved by (dx, 0, 0).
Surface Upright(Surface s, double dx) {
  for (std::size_t v = 0; v < s.pos.size() / 3; ++v) {
    auto turn = [](double* p) {
      const double x = p[0];
      p[0] = -p[1];
      p[1] = x;
    };
    turn(&s.pos[3 * v]);
    turn(&s.nrm[3 * v]);
    turn(&s.tan[4 * v]);
    s.pos[3 * v] += dx;
  }
  return s;
}

/// The triangles of `s` whose first vertex satisfies `keep`, with their vertices renumbered.
template <class Keep>
Surface Part(const Surface& s, Keep keep) {
  Surface out;
  std::vector<std::int64_t> map(static_cast<std::size_t>(s.vertices()), -1);
  for (std::size_t f = 0; f < s.tri.size(); f += 3) {
    if (!keep(s.tri[f], s.tri[f + 1], s.tri[f + 2])) continue;
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = s.tri[f + static_cast<std::size_t>(k)];
      if (map[v] < 0) {
        map[v] = out.vertices();
        out.Add(&s.pos[3 * v], &s.nrm[3 * v], &s.tan[4 * v], s.uv[2 * v], s.uv[2 * v + 1]);
        out.j0.back() = s.j0[v], out.j1.back() = s.j1[v], out.t.back() = s.t[v];
      }
      out.tri.push_back(static_cast<std::uint32_t>(map[v]));
    }
  }
  return out;
}

struct AttributeSet {
  bool tangents = false;
  bool colors = false;  ///< COLOR_0: unsigned bytes, normalised RGBA, a gradient along y
  bool joints = true;
  bool short_indices = false;
};

/// The primitive's JSON (attributes, indices, mode) with its accessors written.
json Primitive(GltfWriter& w, const Surface& s, const AttributeSet& a, int material) {
  auto floats = [](const std::vector<double>& d) { return std::vector<float>(d.begin(), d.end()); };
  json attrs;
  attrs["POSITION"] = w.Floats(floats(s.pos), "VEC3", 3, true, true);
  attrs["NORMAL"] = w.Floats(floats(s.nrm), "VEC3", 3, true);
  if (a.tangents) attrs["TANGENT"] = w.Floats(floats(s.tan), "VEC4", 4, true);
  attrs["TEXCOORD_0"] = w.Floats(floats(s.uv), "VEC2", 2, true);
  if (a.colors) {
    double lo = 1e300, hi = -1e300;
    for (int v = 0; v < s.vertices(); ++v) lo = std::min(lo, s.pos[3 * v + 1]), hi = std::max(hi, s.pos[3 * v + 1]);
    std::vector<std::uint8_t> c;
    for (int v = 0; v < s.vertices(); ++v) {
      const auto g = static_cast<std::uint8_t>(std::lround(255.0 * (s.pos[3 * v + 1] - lo) / (hi - lo)));
      c.insert(c.end(), {static_cast<std::uint8_t>(255 - g), g, 64, 255});
    }
    attrs["COLOR_0"] = w.Accessor(c, exo::gen::kGlUnsignedByte, "VEC4", 4, true, true);
  }
  if (a.joints) {
    std::vector<std::uint8_t> j;
    std::vector<float> wt;
    for (std::size_t v = 0; v < static_cast<std::size_t>(s.vertices()); ++v) {
      j.insert(j.end(), {static_cast<std::uint8_t>(s.j0[v]), static_cast<std::uint8_t>(s.j1[v]), 0, 0});
      const float t = static_cast<float>(s.t[v]);
      wt.insert(wt.end(), {1.0f - t, t, 0.0f, 0.0f});
    }
    attrs["JOINTS_0"] = w.Accessor(j, exo::gen::kGlUnsignedByte, "VEC4", 4, true);
    attrs["WEIGHTS_0"] = w.Floats(wt, "VEC4", 4, true);
  }
  json p = {{"attributes", attrs}, {"material", material}, {"mode", 4}};
  if (a.short_indices) {
    const std::vector<std::uint16_t> idx(s.tri.begin(), s.tri.end());
    p["indices"] = w.Accessor(idx, exo::gen::kGlUnsignedShort, "SCALAR", 1, false, false, false, true);
  } else {
    p["indices"] = w.Accessor(s.tri, exo::gen::kGlUnsignedInt, "SCALAR", 1, false, false, false, true);
  }
  return p;
}

/// Inverse bind matrices (column-major MAT4) of joints at the given world positions, unrotated.
int TranslationIbms(GltfWriter& w, const std::vector<std::array<double, 3>>& at) {
  std::vector<float> m;
  for (const auto& p : at) Put(m, {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -p[0], -p[1], -p[2], 1});
  return w.Floats(m, "MAT4", 16, false);
}

json Material(const char* name, const std::vector<double>& rgba, double metallic, double roughness) {
  return {{"name", name}, {"pbrMetallicRoughness", {{"baseColorFactor", rgba}, {"metallicFactor", metallic}, {"roughnessFactor", roughness}}}};
}

/// Adds a sampler to `anim` and a channel driving `path` of `node` with it.
void Channel(GltfWriter& w, json& anim, int input, const std::vector<double>& output, const char* type, int components,
             const char* interpolation, int node, const char* path) {
  std::vector<float> out(output.begin(), output.end());
  anim["samplers"].push_back({{"input", input}, {"output", w.Floats(out, type, components, false)}, {"interpolation", interpolation}});
  json target = {{"path", path}};
  if (node >= 0) target["node"] = node;
  anim["channels"].push_back({{"sampler", anim["samplers"].size() - 1}, {"target", target}});
}

int Times(GltfWriter& w, std::initializer_list<double> t) {
  std::vector<float> v;
  Put(v, t);
  return w.Floats(v, "SCALAR", 1, false, true);
}

std::vector<double> Concat(std::initializer_list<std::vector<double>> parts) {
  std::vector<double> out;
  for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

// arm.glb: a closed tube of radius 0.1 along +x over [0, 1.25] (41 rings of 16 vertices, 0.03125
// apart, and two cap centres: 658 vertices, 1312 triangles) skinned to shoulder (x = 0), elbow
// (x = 0.5) and wrist (x = 1.0), blended by smoothstep over ±0.1 across elbow and wrist.
// Nodes: 0 "arm" (mesh 0, skin 0), 1 "shoulder" → 2 "elbow" → 3 "wrist".
// Animations: "bend" (LINEAR, keys at 0, 0.5, 1, 1.5, 2 s): the elbow turns about +z by
// 0, 45, 90, 45, 0°, the wrist twists about +x (the bone's axis) by 0, 60, 120, 60, 0°.
// "step" (STEP): the shoulder's translation (0, 0.25k, 0) from t = 0.5k, k = 0, 1, 2.
// "cubic" (CUBICSPLINE, keys at 0 and 1 s): the shoulder's translation from (0, 0, 0) with out
// tangent (0.6, 0, 0) to (0, 0.5, 0) with in tangent (0, 0.3, 0).
std::string ArmGlb() {
  GltfWriter w("exo-gen-assets");
  const Surface s = Tube(0.1, 1.25, 16, 40, {0.0, 0.5, 1.0});
  AttributeSet a;
  a.tangents = true;
  a.short_indices = true;
  w.doc["meshes"] = json::array({json{{"name", "arm"}, {"primitives", json::array({Primitive(w, s, a, 0)})}}});
  w.doc["materials"] = json::array({Material("skin", {0.8, 0.6, 0.5, 1.0}, 0.0, 0.7)});
  w.doc["nodes"] = json::array({json{{"name", "arm"}, {"mesh", 0}, {"skin", 0}},
                                json{{"name", "shoulder"}, {"children", {2}}},
                                json{{"name", "elbow"}, {"translation", {0.5, 0.0, 0.0}}, {"children", {3}}},
                                json{{"name", "wrist"}, {"translation", {0.5, 0.0, 0.0}}}});
  w.doc["scenes"] = json::array({json{{"name", "arm"}, {"nodes", {0, 1}}}});
  w.doc["scene"] = 0;
  w.doc["skins"] = json::array(
      {json{{"name", "arm"}, {"joints", {1, 2, 3}}, {"skeleton", 1}, {"inverseBindMatrices", TranslationIbms(w, {{0, 0, 0}, {0.5, 0, 0}, {1.0, 0, 0}})}}});
  json bend = {{"name", "bend"}}, step = {{"name", "step"}}, cubic = {{"name", "cubic"}};
  const int t5 = Times(w, {0.0, 0.5, 1.0, 1.5, 2.0});
  std::vector<double> elbow, wrist;
  for (const double d : {0.0, 45.0, 90.0, 45.0, 0.0}) {
    const auto q = AxisAngle(0, 0, 1, d);
    elbow.insert(elbow.end(), q.begin(), q.end());
  }
  for (const double d : {0.0, 60.0, 120.0, 60.0, 0.0}) {
    const auto q = AxisAngle(1, 0, 0, d);
    wrist.insert(wrist.end(), q.begin(), q.end());
  }
  Channel(w, bend, t5, elbow, "VEC4", 4, "LINEAR", 2, "rotation");
  Channel(w, bend, t5, wrist, "VEC4", 4, "LINEAR", 3, "rotation");
  Channel(w, step, Times(w, {0.0, 0.5, 1.0}), {0, 0, 0, 0, 0.25, 0, 0, 0.5, 0}, "VEC3", 3, "STEP", 1, "translation");
  Channel(w, cubic, Times(w, {0.0, 1.0}), {0, 0, 0, 0, 0, 0, 0.6, 0, 0, 0, 0.3, 0, 0, 0.5, 0, 0, 0, 0}, "VEC3", 3,
          "CUBICSPLINE", 1, "translation");
  w.doc["animations"] = json::array({bend, step, cubic});
  return w.Bytes(true);
}

// morph_blob.gltf: an unskinned UV sphere of radius 0.5 about the origin (16 around, 8 bands:
// 7 rings and two poles, 114 vertices, 224 triangles) with two morph targets, POSITION and NORMAL:
// "inflate" moves every vertex 0.15 along its normal (normals unchanged), "stretch" scales y by
// 1.5 (the normal deltas turn the normals into the stretched sphere's). Its node "blob" sits at
// (0, 1, 0) turned 30° about +y; the mesh's default weights are (0.25, 0).
// Animation "breathe" (LINEAR, keys at 0, 0.5, 1, 1.5, 2 s): weights (0,0), (1,0), (0,0), (0,1), (0,0).
std::string MorphBlobGltf() {
  GltfWriter w("exo-gen-assets");
  Surface s;
  constexpr int around = 16, bands = 8;
  std::vector<double> d_inflate, d_stretch, n_stretch;
  auto add = [&](double th, double ph) {
    const double n[3] = {std::sin(th) * std::cos(ph), std::cos(th), std::sin(th) * std::sin(ph)};
    const double p[3] = {0.5 * n[0], 0.5 * n[1], 0.5 * n[2]}, tg[3] = {-std::sin(ph), 0, std::cos(ph)};
    s.Add(p, n, tg, ph / (2 * kPi), th / kPi);
    d_inflate.insert(d_inflate.end(), {0.15 * n[0], 0.15 * n[1], 0.15 * n[2]});
    d_stretch.insert(d_stretch.end(), {0.0, 0.5 * p[1], 0.0});
    const double m[3] = {n[0], n[1] / 1.5, n[2]}, len = std::sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
    n_stretch.insert(n_stretch.end(), {m[0] / len - n[0], m[1] / len - n[1], m[2] / len - n[2]});
  };
  for (int r = 1; r < bands; ++r)
    for (int i = 0; i < around; ++i) add(kPi * r / bands, 2 * kPi * i / around);
  add(0.0, 0.0);
  add(kPi, 0.0);
  const auto north = static_cast<std::uint32_t>((bands - 1) * around), south = north + 1;
  for (int i = 0; i < around; ++i) {
    const auto i0 = static_cast<std::uint32_t>(i), i1 = static_cast<std::uint32_t>((i + 1) % around);
    s.Face(north, i0, i1);
    for (int r = 0; r + 1 < bands - 1; ++r) {
      const auto a = static_cast<std::uint32_t>(r * around), b = a + around;
      s.Face(a + i0, b + i0, b + i1);
      s.Face(a + i0, b + i1, a + i1);
    }
    const auto z = static_cast<std::uint32_t>((bands - 2) * around);
    s.Face(south, z + i1, z + i0);
  }
  AttributeSet a;
  a.joints = false;
  a.short_indices = true;
  json prim = Primitive(w, s, a, 0);
  std::vector<float> fi(d_inflate.begin(), d_inflate.end()), fs(d_stretch.begin(), d_stretch.end()),
      fn(n_stretch.begin(), n_stretch.end()), zero(d_inflate.size(), 0.0f);
  prim["targets"] = json::array({json{{"POSITION", w.Floats(fi, "VEC3", 3, true, true)}, {"NORMAL", w.Floats(zero, "VEC3", 3, true)}},
                                 json{{"POSITION", w.Floats(fs, "VEC3", 3, true, true)}, {"NORMAL", w.Floats(fn, "VEC3", 3, true)}}});
  w.doc["meshes"] = json::array({json{{"name", "blob"}, {"primitives", json::array({prim})}, {"weights", {0.25, 0.0}},
                                      {"extras", {{"targetNames", {"inflate", "stretch"}}}}}});
  w.doc["materials"] = json::array({Material("clay", {0.7, 0.5, 0.3, 1.0}, 0.0, 0.9)});
  const auto q = AxisAngle(0, 1, 0, 30.0);
  w.doc["nodes"] = json::array({json{{"name", "blob"}, {"mesh", 0}, {"translation", {0.0, 1.0, 0.0}}, {"rotation", q}}});
  w.doc["scenes"] = json::array({json{{"name", "blob"}, {"nodes", {0}}}});
  w.doc["scene"] = 0;
  json breathe = {{"name", "breathe"}};
  Channel(w, breathe, Times(w, {0.0, 0.5, 1.0, 1.5, 2.0}), {0, 0, 1, 0, 0, 0, 0, 1, 0, 0}, "SCALAR", 1, "LINEAR", 0, "weights");
  w.doc["animations"] = json::array({breathe});
  return w.Bytes(false);
}

// two_skins.glb: two upright closed tubes (radius 0.08, 12 around) with a skin each.
// "left" (x = −0.2, y over [0, 1], 17 rings): skin 0 = left_hip (y = 0), left_knee (y = 0.5),
// split at y = 0.5 into two primitives — below with material 0 "red", above with material 1
// "blue" (double-sided) — each with its own vertices (the ring at y = 0.5 is in both).
// "right" (x = +0.2, y over [0, 1.2], 19 rings): skin 1 = right_hip (0), right_knee (0.4),
// right_ankle (0.8), one primitive with material 2 "green" and COLOR_0 (unsigned bytes,
// normalised: red falls and green rises with height). Weights blend over ±0.08 across each joint.
// Nodes: 0 "left" (mesh 0, skin 0), 1 "right" (mesh 1, skin 1), 2 "hips" (root of both chains),
// 3 left_hip → 4 left_knee, 5 right_hip → 6 right_knee → 7 right_ankle.
// Animation "walk" (LINEAR, keys at 0, 1, 2 s): hips translate (0, 0, 0) → (0, 0, 0.25) → (0, 0, 0.5);
// left_knee turns about +x by 0, 40, 0°, right_knee by 0, −40, 0°, right_ankle about +z by 0, 30, 0°.
std::string TwoSkinsGlb() {
  GltfWriter w("exo-gen-assets");
  const Surface left = Upright(Tube(0.08, 1.0, 12, 16, {0.0, 0.5}), -0.2);
  const Surface right = Upright(Tube(0.08, 1.2, 12, 18, {0.0, 0.4, 0.8}), 0.2);
  const auto centroid_y = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    return (left.pos[3 * a + 1] + left.pos[3 * b + 1] + left.pos[3 * c + 1]) / 3.0;
  };
  const Surface below = Part(left, [&](auto a, auto b, auto c) { return centroid_y(a, b, c) < 0.5; });
  const Surface above = Part(left, [&](auto a, auto b, auto c) { return centroid_y(a, b, c) >= 0.5; });
  AttributeSet plain, colored;
  colored.colors = true;
  json lp = json::array({Primitive(w, below, plain, 0), Primitive(w, above, plain, 1)});
  json rp = json::array({Primitive(w, right, colored, 2)});
  w.doc["meshes"] = json::array({json{{"name", "left"}, {"primitives", lp}}, json{{"name", "right"}, {"primitives", rp}}});
  json blue = Material("blue", {0.1, 0.2, 0.9, 1.0}, 0.0, 0.5);
  blue["doubleSided"] = true;
  w.doc["materials"] = json::array({Material("red", {0.9, 0.1, 0.1, 1.0}, 0.0, 0.5), blue, Material("green", {1.0, 1.0, 1.0, 1.0}, 0.0, 0.8)});
  w.doc["nodes"] = json::array({json{{"name", "left"}, {"mesh", 0}, {"skin", 0}},
                                json{{"name", "right"}, {"mesh", 1}, {"skin", 1}},
                                json{{"name", "hips"}, {"children", {3, 5}}},
                                json{{"name", "left_hip"}, {"translation", {-0.2, 0.0, 0.0}}, {"children", {4}}},
                                json{{"name", "left_knee"}, {"translation", {0.0, 0.5, 0.0}}},
                                json{{"name", "right_hip"}, {"translation", {0.2, 0.0, 0.0}}, {"children", {6}}},
                                json{{"name", "right_knee"}, {"translation", {0.0, 0.4, 0.0}}, {"children", {7}}},
                                json{{"name", "right_ankle"}, {"translation", {0.0, 0.4, 0.0}}}});
  w.doc["scenes"] = json::array({json{{"name", "two_skins"}, {"nodes", {0, 1, 2}}}});
  w.doc["scene"] = 0;
  w.doc["skins"] = json::array({json{{"name", "left"}, {"joints", {3, 4}}, {"skeleton", 2},
                                     {"inverseBindMatrices", TranslationIbms(w, {{-0.2, 0, 0}, {-0.2, 0.5, 0}})}},
                                json{{"name", "right"}, {"joints", {5, 6, 7}}, {"skeleton", 2},
                                     {"inverseBindMatrices", TranslationIbms(w, {{0.2, 0, 0}, {0.2, 0.4, 0}, {0.2, 0.8, 0}})}}});
  json walk = {{"name", "walk"}};
  const int t3 = Times(w, {0.0, 1.0, 2.0});
  Channel(w, walk, t3, {0, 0, 0, 0, 0, 0.25, 0, 0, 0.5}, "VEC3", 3, "LINEAR", 2, "translation");
  Channel(w, walk, t3, Concat({AxisAngle(1, 0, 0, 0), AxisAngle(1, 0, 0, 40), AxisAngle(1, 0, 0, 0)}), "VEC4", 4, "LINEAR", 4, "rotation");
  Channel(w, walk, t3, Concat({AxisAngle(1, 0, 0, 0), AxisAngle(1, 0, 0, -40), AxisAngle(1, 0, 0, 0)}), "VEC4", 4, "LINEAR", 6, "rotation");
  Channel(w, walk, t3, Concat({AxisAngle(0, 0, 1, 0), AxisAngle(0, 0, 1, 30), AxisAngle(0, 0, 1, 0)}), "VEC4", 4, "LINEAR", 7, "rotation");
  w.doc["animations"] = json::array({walk});
  return w.Bytes(true);
}

// figure.glb: the tube figure of exo/rig/offline/procedural.h (pelvis, spine, neck and head, two
// arms, two legs, a tail; closed tubes, weights ramped over ±1 radius across every interior
// joint) at about 6,000 vertices. Nodes 0.. are its joints (as MakeTubeFigure orders them), the
// last node "figure" holds the mesh and the skin. Animation "walk" (LINEAR, keys at 0, 0.5, 1,
// 1.5, 2 s): elbows bend forwards (about ±y) by 0, 60, 90, 60, 0°, knees by 0, −70, −110, −70, 0°, the left
// hip swings about +x by 0, 30, 0, −30, 0° and the right one the other way, the neck nods by
// 0, 20, 0, −20, 0° and the tail's first joint swings about +y by 0, 40, 0, −40, 0°.
std::string FigureGlb() {
  exo::rig::TubeFigureOptions options;
  options.vertices = 6000;
  const exo::rig::Scene scene = exo::rig::MakeTubeFigure(options);
  const exo::rig::Skeleton& sk = scene.skeleton;
  const exo::rig::Primitive& prim = scene.meshes.at(0).primitives.at(0);
  Surface s;
  for (Eigen::Index v = 0; v < prim.positions.rows(); ++v) {
    const double p[3] = {prim.positions(v, 0), prim.positions(v, 1), prim.positions(v, 2)};
    const double n[3] = {prim.normals(v, 0), prim.normals(v, 1), prim.normals(v, 2)};
    const double tg[3] = {1, 0, 0};
    s.Add(p, n, tg, 0.0, 0.0);
    const std::size_t k = static_cast<std::size_t>(prim.influences) * static_cast<std::size_t>(v);
    // A slot with no weight names joint 0 (what the validator asks of unused influences).
    s.t.back() = prim.weights[k + 1];
    s.j0.back() = s.t.back() < 1.0 ? prim.joints[k] : 0;
    s.j1.back() = s.t.back() > 0.0 ? prim.joints[k + 1] : 0;
  }
  s.tri = prim.triangles;
  AttributeSet a;
  a.short_indices = s.vertices() < 65536;
  GltfWriter w("exo-gen-assets");
  w.doc["meshes"] = json::array({json{{"name", "figure"}, {"primitives", json::array({Primitive(w, s, a, 0)})}}});
  w.doc["materials"] = json::array({Material("skin", {0.55, 0.65, 0.8, 1.0}, 0.0, 0.6)});
  const std::size_t J = static_cast<std::size_t>(sk.joint_count());
  json nodes = json::array(), roots = json::array(), joints = json::array();
  for (std::size_t j = 0; j < J; ++j) {
    json node = {{"name", sk.names[j]}};
    const Eigen::Vector3f t = sk.rest[j].translation;
    if (!t.isZero()) node["translation"] = {t.x(), t.y(), t.z()};
    json kids = json::array();
    for (std::size_t c = 0; c < J; ++c)
      if (sk.parents[c] == static_cast<std::int32_t>(j)) kids.push_back(c);
    if (!kids.empty()) node["children"] = kids;
    if (sk.parents[j] < 0) roots.push_back(j);
    nodes.push_back(node);
    joints.push_back(j);
  }
  nodes.push_back(json{{"name", "figure"}, {"mesh", 0}, {"skin", 0}});
  json scene_nodes = json::array({J});
  for (const auto& r : roots) scene_nodes.push_back(r);
  w.doc["nodes"] = nodes;
  w.doc["scenes"] = json::array({json{{"name", "figure"}, {"nodes", scene_nodes}}});
  w.doc["scene"] = 0;
  std::vector<std::array<double, 3>> at;
  for (const Eigen::Matrix4f& ibm : scene.skins.at(0).joint_from_bind) at.push_back({-ibm(0, 3), -ibm(1, 3), -ibm(2, 3)});
  w.doc["skins"] = json::array({json{{"name", "figure"}, {"joints", joints}, {"skeleton", roots[0]}, {"inverseBindMatrices", TranslationIbms(w, at)}}});
  json walk = {{"name", "walk"}};
  const int t5 = Times(w, {0.0, 0.5, 1.0, 1.5, 2.0});
  auto channel = [&](const std::string& joint, double x, double y, double z, std::initializer_list<double> degrees) {
    const std::int32_t node = sk.Find(joint);
    if (node < 0) throw exo::core::InputError("figure: no joint " + joint);
    std::vector<double> keys;
    for (const double d : degrees) {
      const auto q = AxisAngle(x, y, z, d);
      keys.insert(keys.end(), q.begin(), q.end());
    }
    Channel(w, walk, t5, keys, "VEC4", 4, "LINEAR", node, "rotation");
  };
  channel("elbow_L", 0, 1, 0, {0, 60, 90, 60, 0});
  channel("elbow_R", 0, -1, 0, {0, 60, 90, 60, 0});
  channel("knee_L", 1, 0, 0, {0, -70, -110, -70, 0});
  channel("knee_R", 1, 0, 0, {0, -70, -110, -70, 0});
  channel("hip_L", 1, 0, 0, {0, 30, 0, -30, 0});
  channel("hip_R", 1, 0, 0, {0, -30, 0, 30, 0});
  channel("neck", 1, 0, 0, {0, 20, 0, -20, 0});
  channel("tail_0", 0, 1, 0, {0, 40, 0, -40, 0});
  w.doc["animations"] = json::array({walk});
  return w.Bytes(true);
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
    std::filesystem::create_directories(dir / "gltf");
    exo::core::WriteFileAtomically(dir / "gltf" / "arm.glb", ArmGlb());
    exo::core::WriteFileAtomically(dir / "gltf" / "morph_blob.gltf", MorphBlobGltf());
    exo::core::WriteFileAtomically(dir / "gltf" / "two_skins.glb", TwoSkinsGlb());
    exo::core::WriteFileAtomically(dir / "gltf" / "figure.glb", FigureGlb());
  } catch (const exo::core::InputError& e) {
    std::fprintf(stderr, "exo-gen-assets: %s\n", e.what());
    return 2;
  }
  return 0;
}
