// tests/gltf_builder.h — glTF files made by the tests: the project's writer (JSON + one binary
// buffer, .gltf with an embedded buffer or .glb; tools/gen/gltf_writer.h), a skinned, animated
// tube character of any size with several materials, vertex colours, texture transforms and material extensions, and compressed
// or quantised copies of it made with the Debian libraries (Draco's encoder, meshoptimizer's
// encoders; KHR_mesh_quantization by hand).
#pragma once

#include <Eigen/Geometry>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <meshoptimizer.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <string>
#include <vector>

#include "../tools/gen/gltf_writer.h"
#include "test_util.h"

namespace exo::test {

using gen::kGlByte, gen::kGlUnsignedByte, gen::kGlShort, gen::kGlUnsignedShort, gen::kGlUnsignedInt, gen::kGlFloat;

/// The project's glTF writer (tools/gen/gltf_writer.h) and the compressed encodings the tests
/// also need.
class GltfWriter : public gen::GltfWriter {
 public:
  GltfWriter() : gen::GltfWriter("exoskin tests") {}

  /// Re-encodes every vertex and index bufferView with EXT_meshopt_compression (required): the
  /// compressed streams go to buffer 0, the views refer to a fallback buffer 1 without data.
  void CompressWithMeshopt() {
    std::vector<unsigned char> out;
    for (std::size_t i = 0; i < views_.size(); ++i) {
      const ViewInfo& v = views_[i];
      nlohmann::json& j = doc["bufferViews"][i];
      const bool attributes = !v.indices && v.element % 4 == 0 && v.element <= 256 && v.length % static_cast<std::size_t>(v.element) == 0;
      while (out.size() % 4) out.push_back(0);
      if (!attributes && !v.indices) {  // stays as it is, in buffer 0
        j["byteOffset"] = out.size();
        out.insert(out.end(), bin_.begin() + static_cast<std::ptrdiff_t>(v.offset),
                   bin_.begin() + static_cast<std::ptrdiff_t>(v.offset + v.length));
        continue;
      }
      std::vector<unsigned char> enc;
      nlohmann::json ext = {{"buffer", 0}, {"byteOffset", out.size()}};
      if (v.indices) {
        const std::size_t n = v.length / 4;
        std::vector<unsigned int> idx(n);
        std::memcpy(idx.data(), bin_.data() + v.offset, v.length);
        unsigned int vmax = 0;
        for (unsigned int k : idx) vmax = std::max(vmax, k);
        enc.resize(meshopt_encodeIndexBufferBound(n, vmax + 1));
        enc.resize(meshopt_encodeIndexBuffer(enc.data(), enc.size(), idx.data(), n));
        ext.update({{"byteStride", 4}, {"count", n}, {"mode", "TRIANGLES"}});
      } else {
        const std::size_t n = v.length / static_cast<std::size_t>(v.element);
        enc.resize(meshopt_encodeVertexBufferBound(n, static_cast<std::size_t>(v.element)));
        enc.resize(meshopt_encodeVertexBuffer(enc.data(), enc.size(), bin_.data() + v.offset, n, static_cast<std::size_t>(v.element)));
        ext.update({{"byteStride", v.element}, {"count", n}, {"mode", "ATTRIBUTES"}});
      }
      ext["byteLength"] = enc.size();
      out.insert(out.end(), enc.begin(), enc.end());
      j["buffer"] = 1;
      j["byteOffset"] = v.offset;
      j["extensions"]["EXT_meshopt_compression"] = ext;
    }
    fallback_ = bin_.size();
    bin_ = std::move(out);
    Use("EXT_meshopt_compression", true);
  }

  /// Replaces every primitive's attributes and indices by KHR_draco_mesh_compression data
  /// (sequential encoding, no quantisation: lossless, vertex order kept); the accessors lose
  /// their bufferViews.
  void CompressWithDraco() {
    for (auto& mesh : doc["meshes"])
      for (auto& prim : mesh["primitives"]) {
        const std::size_t n = doc["accessors"][prim["attributes"]["POSITION"].get<std::size_t>()]["count"];
        draco::Mesh m;
        m.set_num_points(static_cast<std::uint32_t>(n));
        nlohmann::json ids = nlohmann::json::object();
        for (auto it = prim["attributes"].begin(); it != prim["attributes"].end(); ++it) {
          const std::size_t ai = it.value();
          const nlohmann::json& a = doc["accessors"][ai];
          const int nc = a["type"] == "SCALAR" ? 1 : a["type"] == "VEC2" ? 2 : a["type"] == "VEC3" ? 3 : 4;
          const int ct = a["componentType"];
          const auto type = it.key() == "POSITION" ? draco::GeometryAttribute::POSITION
                            : it.key() == "NORMAL" ? draco::GeometryAttribute::NORMAL
                            : it.key().rfind("TEXCOORD", 0) == 0 ? draco::GeometryAttribute::TEX_COORD
                            : it.key().rfind("COLOR", 0) == 0 ? draco::GeometryAttribute::COLOR
                                                              : draco::GeometryAttribute::GENERIC;
          const draco::DataType dt = ct == kGlFloat ? draco::DT_FLOAT32 : ct == kGlUnsignedShort ? draco::DT_UINT16
                                     : ct == kGlUnsignedByte ? draco::DT_UINT8 : ct == kGlShort ? draco::DT_INT16 : draco::DT_INT8;
          auto pa = std::make_unique<draco::PointAttribute>();
          pa->Init(type, static_cast<std::int8_t>(nc), dt, a.value("normalized", false), n);
          const nlohmann::json& view = doc["bufferViews"][a["bufferView"].get<std::size_t>()];
          const std::size_t esize = static_cast<std::size_t>(nc) * (ct == kGlFloat ? 4 : ct == kGlUnsignedShort || ct == kGlShort ? 2 : 1);
          const std::size_t stride = view.value("byteStride", esize);
          const unsigned char* base = bin_.data() + view.value("byteOffset", 0u) + a.value("byteOffset", 0u);
          for (std::size_t i = 0; i < n; ++i) pa->SetAttributeValue(draco::AttributeValueIndex(static_cast<std::uint32_t>(i)), base + i * stride);
          const int id = m.AddAttribute(std::move(pa));
          ids[it.key()] = m.attribute(id)->unique_id();
        }
        const nlohmann::json& ia = doc["accessors"][prim["indices"].get<std::size_t>()];
        const nlohmann::json& iv = doc["bufferViews"][ia["bufferView"].get<std::size_t>()];
        const std::size_t ni = ia["count"];
        std::vector<std::uint32_t> idx(ni);
        std::memcpy(idx.data(), bin_.data() + iv.value("byteOffset", 0u), ni * 4);
        m.SetNumFaces(ni / 3);
        for (std::size_t f = 0; f < ni / 3; ++f)
          m.SetFace(draco::FaceIndex(static_cast<std::uint32_t>(f)),
                    {draco::PointIndex(idx[3 * f]), draco::PointIndex(idx[3 * f + 1]), draco::PointIndex(idx[3 * f + 2])});
        draco::Encoder encoder;
        encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
        draco::EncoderBuffer buffer;
        if (!encoder.EncodeMeshToBuffer(m, &buffer).ok()) throw std::runtime_error("draco encoding failed");
        const int view = View(buffer.data(), buffer.size(), 1);
        prim["extensions"]["KHR_draco_mesh_compression"] = {{"bufferView", view}, {"attributes", ids}};
        for (auto it = prim["attributes"].begin(); it != prim["attributes"].end(); ++it) Detach(it.value());
        Detach(prim["indices"]);
      }
    Use("KHR_draco_mesh_compression", true);
  }

  void Write(const std::filesystem::path& file) const { WriteText(file, Bytes(file.extension() == ".glb")); }

 private:
  void Detach(std::size_t accessor) {
    doc["accessors"][accessor].erase("bufferView");
    doc["accessors"][accessor].erase("byteOffset");
  }
};

/// A standing tube of `rings` × `around` vertices (height 2, radius 0.2) skinned to a chain of
/// `joints` joints that bend about z and twist about y over `duration` seconds, split into two
/// primitives with two materials (the lower half red with KHR_materials_emissive_strength and a
/// texture-transformed base colour texture, the upper half blue, double-sided, alpha MASK).
struct TubeOptions {
  int rings = 16, around = 12, joints = 4;
  float duration = 1.0f;
  int keys = 9;
  bool colors = true;     ///< COLOR_0 (unsigned byte normalised VEC4 below, float VEC3 above)
  bool morph = false;     ///< one "bulge" morph target (named in mesh.extras.targetNames), animated
  bool texture = true;    ///< a 2×2 PNG base colour texture with KHR_texture_transform on material 0
  bool quantized = false; ///< KHR_mesh_quantization: positions SHORT (dequantised by the inverse
                          ///< bind matrices), normals BYTE normalised, texcoords USHORT normalised,
                          ///< weights UBYTE normalised, the morph target SHORT normalised
};

/// The tube's bind positions (#V by 3, ring-major: vertex r·around + a).
inline std::vector<float> TubePositions(const TubeOptions& o) {
  std::vector<float> p;
  for (int r = 0; r < o.rings; ++r)
    for (int a = 0; a < o.around; ++a) {
      const float th = 2.0f * std::numbers::pi_v<float> * static_cast<float>(a) / static_cast<float>(o.around);
      p.insert(p.end(), {0.2f * std::cos(th), 2.0f * static_cast<float>(r) / static_cast<float>(o.rings - 1), 0.2f * std::sin(th)});
    }
  return p;
}

// A 2×2 RGBA PNG (red, green / blue, white), its zlib stream made of one stored block.
inline std::vector<unsigned char> TinyPng() {
  auto crc = [](const unsigned char* p, std::size_t n) {
    std::uint32_t c = 0xffffffffu;
    for (std::size_t i = 0; i < n; ++i) {
      c ^= p[i];
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
    }
    return c ^ 0xffffffffu;
  };
  std::vector<unsigned char> out = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
  auto be32 = [](std::vector<unsigned char>& v, std::uint32_t x) {
    for (int s = 24; s >= 0; s -= 8) v.push_back(static_cast<unsigned char>(x >> s));
  };
  auto chunk = [&](const char* type, const std::vector<unsigned char>& data) {
    be32(out, static_cast<std::uint32_t>(data.size()));
    std::vector<unsigned char> body(type, type + 4);
    body.insert(body.end(), data.begin(), data.end());
    out.insert(out.end(), body.begin(), body.end());
    be32(out, crc(body.data(), body.size()));
  };
  std::vector<unsigned char> ihdr;
  be32(ihdr, 2);
  be32(ihdr, 2);
  ihdr.insert(ihdr.end(), {8, 6, 0, 0, 0});
  chunk("IHDR", ihdr);
  const std::vector<unsigned char> raw = {0, 255, 0, 0, 255, 0, 255, 0, 255, 0, 0, 0, 255, 255, 255, 255, 255, 255};
  std::uint32_t a = 1, b = 0;
  for (unsigned char c : raw) {
    a = (a + c) % 65521u;
    b = (b + a) % 65521u;
  }
  std::vector<unsigned char> z = {0x78, 0x01, 0x01, static_cast<unsigned char>(raw.size()), 0,
                                  static_cast<unsigned char>(~raw.size() & 0xff), 0xff};
  z.insert(z.end(), raw.begin(), raw.end());
  be32(z, (b << 16) | a);
  chunk("IDAT", z);
  chunk("IEND", {});
  return out;
}

inline GltfWriter TubeCharacter(const TubeOptions& o) {
  using nlohmann::json;
  GltfWriter w;
  const int n = o.rings * o.around, half = o.rings / 2 * o.around;
  const std::vector<float> pos = TubePositions(o);
  std::vector<float> nrm, uv, wts, col_f;
  std::vector<std::uint16_t> jnt;
  std::vector<std::uint8_t> col_b;
  const float seg = 2.0f / static_cast<float>(o.joints);
  for (int v = 0; v < n; ++v) {
    const float x = pos[3 * v], y = pos[3 * v + 1], z = pos[3 * v + 2];
    nrm.insert(nrm.end(), {x / 0.2f, 0.0f, z / 0.2f});
    uv.insert(uv.end(), {static_cast<float>(v % o.around) / static_cast<float>(o.around), y / 2.0f});
    // Hat weights between the two joints around y (joint k sits at y = k·seg).
    const float s = std::clamp(y / seg, 0.0f, static_cast<float>(o.joints - 1));
    const int j0 = std::min(static_cast<int>(s), o.joints - 2 < 0 ? 0 : o.joints - 2);
    const float t = o.joints > 1 ? std::clamp(s - static_cast<float>(j0), 0.0f, 1.0f) : 0.0f;
    jnt.insert(jnt.end(), {static_cast<std::uint16_t>(j0), static_cast<std::uint16_t>(std::min(j0 + 1, o.joints - 1)), 0, 0});
    wts.insert(wts.end(), {1.0f - t, t, 0.0f, 0.0f});
    col_b.insert(col_b.end(), {static_cast<std::uint8_t>(255 * (v % 2)), 128, static_cast<std::uint8_t>(v % 256), 255});
    col_f.insert(col_f.end(), {0.25f, 0.5f, y / 2.0f});
  }
  // Quantised positions: q = round((p − lo) / step), p = lo + step · q, folded into the IBMs.
  const float lo[3] = {-0.2f, 0.0f, -0.2f}, step = 2.2f / 32767.0f;
  std::vector<std::int16_t> qpos;
  for (int i = 0; i < 3 * n; ++i) qpos.push_back(static_cast<std::int16_t>(std::lround((pos[static_cast<std::size_t>(i)] - lo[i % 3]) / step)));
  auto slice = [](const auto& v, std::size_t k, std::size_t a, std::size_t b) {
    return std::vector<typename std::decay_t<decltype(v)>::value_type>(v.begin() + static_cast<std::ptrdiff_t>(a * k),
                                                                         v.begin() + static_cast<std::ptrdiff_t>(b * k));
  };
  auto snorm8 = [](float x) { return static_cast<std::int8_t>(std::lround(std::clamp(x, -1.0f, 1.0f) * 127.0f)); };
  json prims = json::array();
  for (int part = 0; part < 2; ++part) {
    const std::size_t a = part == 0 ? 0 : static_cast<std::size_t>(half) - static_cast<std::size_t>(o.around),
                      b = part == 0 ? static_cast<std::size_t>(half) : static_cast<std::size_t>(n);
    const std::size_t m = b - a;
    const std::size_t rings = m / static_cast<std::size_t>(o.around);
    std::vector<std::uint32_t> tri;
    for (std::size_t r = 0; r + 1 < rings; ++r)
      for (std::size_t k = 0; k < static_cast<std::size_t>(o.around); ++k) {
        const std::uint32_t i0 = static_cast<std::uint32_t>(r * o.around + k), i1 = static_cast<std::uint32_t>(r * o.around + (k + 1) % o.around);
        const std::uint32_t i2 = i0 + static_cast<std::uint32_t>(o.around), i3 = i1 + static_cast<std::uint32_t>(o.around);
        tri.insert(tri.end(), {i0, i2, i1, i1, i2, i3});
      }
    json attrs;
    if (o.quantized) {
      attrs["POSITION"] = w.Accessor(slice(qpos, 3, a, b), kGlShort, "VEC3", 3, true, false, true);
      std::vector<std::int8_t> qn;
      for (float x : slice(nrm, 3, a, b)) qn.push_back(snorm8(x));
      attrs["NORMAL"] = w.Accessor(qn, kGlByte, "VEC3", 3, true, true);
      std::vector<std::uint16_t> quv;
      for (float x : slice(uv, 2, a, b)) quv.push_back(static_cast<std::uint16_t>(std::lround(x * 65535.0f)));
      attrs["TEXCOORD_0"] = w.Accessor(quv, kGlUnsignedShort, "VEC2", 2, true, true);
      std::vector<std::uint8_t> qw;
      const auto ws = slice(wts, 4, a, b);
      for (std::size_t i = 0; i < ws.size(); i += 4) {
        const int w0 = static_cast<int>(std::lround(ws[i] * 255.0f));
        qw.insert(qw.end(), {static_cast<std::uint8_t>(w0), static_cast<std::uint8_t>(255 - w0), 0, 0});
      }
      attrs["WEIGHTS_0"] = w.Accessor(qw, kGlUnsignedByte, "VEC4", 4, true, true);
    } else {
      attrs["POSITION"] = w.Floats(slice(pos, 3, a, b), "VEC3", 3, true, true);
      attrs["NORMAL"] = w.Floats(slice(nrm, 3, a, b), "VEC3", 3, true);
      attrs["TEXCOORD_0"] = w.Floats(slice(uv, 2, a, b), "VEC2", 2, true);
      attrs["WEIGHTS_0"] = w.Floats(slice(wts, 4, a, b), "VEC4", 4, true);
    }
    attrs["JOINTS_0"] = w.Accessor(slice(jnt, 4, a, b), kGlUnsignedShort, "VEC4", 4, true);
    if (o.colors)
      attrs["COLOR_0"] = part == 0 ? w.Accessor(slice(col_b, 4, a, b), kGlUnsignedByte, "VEC4", 4, true, true)
                                   : w.Floats(slice(col_f, 3, a, b), "VEC3", 3, true);
    json p = {{"attributes", attrs}, {"material", part}, {"mode", 4}};
    p["indices"] = w.Accessor(tri, kGlUnsignedInt, "SCALAR", 1, false, false, false, true);
    if (o.morph) {
      // Bulge: every vertex pushed out radially by 0.1·sin(π·y/2).
      std::vector<float> d;
      for (std::size_t v = a; v < b; ++v) {
        const float s = 0.1f * std::sin(std::numbers::pi_v<float> * pos[3 * v + 1] / 2.0f);
        d.insert(d.end(), {s * pos[3 * v] / 0.2f, 0.0f, s * pos[3 * v + 2] / 0.2f});
      }
      if (o.quantized) {
        // A delta lives in the attribute's own (quantised) space: Δq = Δp / step, SHORT.
        std::vector<std::int16_t> qd;
        for (float x : d) qd.push_back(static_cast<std::int16_t>(std::lround(x / step)));
        p["targets"] = json::array({json{{"POSITION", w.Accessor(qd, kGlShort, "VEC3", 3, true, false, true)}}});
      } else {
        p["targets"] = json::array({json{{"POSITION", w.Floats(d, "VEC3", 3, true, true)}}});
      }
    }
    prims.push_back(p);
  }
  json mesh = {{"name", "tube"}, {"primitives", prims}};
  if (o.morph) {
    mesh["weights"] = {0.0};
    mesh["extras"] = {{"targetNames", {"bulge"}}};
  }
  w.doc["meshes"] = json::array({mesh});
  // Nodes: 0 the mesh, 1.. the joint chain (joint k at y = k·seg).
  json nodes = json::array({json{{"name", "body"}, {"mesh", 0}, {"skin", 0}}});
  for (int k = 0; k < o.joints; ++k) {
    json nd = {{"name", "joint" + std::to_string(k)}, {"translation", {0.0, k == 0 ? 0.0 : seg, 0.0}}};
    if (k + 1 < o.joints) nd["children"] = {k + 2};
    nodes.push_back(nd);
  }
  w.doc["nodes"] = nodes;
  w.doc["scenes"] = json::array({json{{"nodes", {0, 1}}}});
  w.doc["scene"] = 0;
  std::vector<float> ibm;
  for (int k = 0; k < o.joints; ++k) {
    // joint_from_bind = translate(0, −k·seg, 0) (· the dequantisation when quantised).
    const float ty = -static_cast<float>(k) * seg;
    if (o.quantized)
      ibm.insert(ibm.end(), {step, 0, 0, 0, 0, step, 0, 0, 0, 0, step, 0, lo[0], lo[1] + ty, lo[2], 1});
    else
      ibm.insert(ibm.end(), {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, ty, 0, 1});
  }
  json joints = json::array();
  for (int k = 0; k < o.joints; ++k) joints.push_back(k + 1);
  w.doc["skins"] = json::array({json{{"joints", joints}, {"inverseBindMatrices", w.Floats(ibm, "MAT4", 16, false)}, {"skeleton", 1}}});
  // Animation: joint k > 0 bends about z by 0.5·sin(2πt/T) and twists about y by 0.8·sin(2πt/T);
  // the root moves along x.
  std::vector<float> times, root;
  for (int i = 0; i < o.keys; ++i) times.push_back(o.duration * static_cast<float>(i) / static_cast<float>(o.keys - 1));
  const int input = w.Floats(times, "SCALAR", 1, false, true);
  json samplers = json::array(), channels = json::array();
  for (int k = 1; k < o.joints; ++k) {
    std::vector<float> q;
    for (float t : times) {
      const float s = std::sin(2.0f * std::numbers::pi_v<float> * t / o.duration);
      const Eigen::Quaternionf r = Eigen::AngleAxisf(0.5f * s, Eigen::Vector3f::UnitZ()) * Eigen::AngleAxisf(0.8f * s, Eigen::Vector3f::UnitY());
      q.insert(q.end(), {r.x(), r.y(), r.z(), r.w()});
    }
    samplers.push_back({{"input", input}, {"output", w.Floats(q, "VEC4", 4, false)}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", k + 1}, {"path", "rotation"}}}});
  }
  for (float t : times) root.insert(root.end(), {0.3f * t / o.duration, 0.0f, 0.0f});
  samplers.push_back({{"input", input}, {"output", w.Floats(root, "VEC3", 3, false)}, {"interpolation", "LINEAR"}});
  channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", 1}, {"path", "translation"}}}});
  if (o.morph) {
    std::vector<float> mw;
    for (float t : times) mw.push_back(0.5f - 0.5f * std::cos(2.0f * std::numbers::pi_v<float> * t / o.duration));
    samplers.push_back({{"input", input}, {"output", w.Floats(mw, "SCALAR", 1, false)}, {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", samplers.size() - 1}, {"target", {{"node", 0}, {"path", "weights"}}}});
  }
  w.doc["animations"] = json::array({json{{"name", "bend"}, {"samplers", samplers}, {"channels", channels}}});
  // Materials.
  json m0 = {{"name", "red"},
             {"pbrMetallicRoughness", {{"baseColorFactor", {0.8, 0.1, 0.1, 1.0}}, {"metallicFactor", 0.0}}},
             {"emissiveFactor", {1.0, 0.2, 0.0}},
             {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 2.0}}}}}};
  json m1 = {{"name", "blue"},
             {"pbrMetallicRoughness", {{"baseColorFactor", {0.1, 0.2, 0.9, 0.5}}, {"roughnessFactor", 0.3}}},
             {"alphaMode", "MASK"}, {"alphaCutoff", 0.25}, {"doubleSided", true},
             {"extensions", {{"KHR_materials_clearcoat", {{"clearcoatFactor", 0.7}}}}}};
  w.Use("KHR_materials_emissive_strength", false);
  w.Use("KHR_materials_clearcoat", false);
  if (o.texture) {
    const std::vector<unsigned char> png = TinyPng();
    w.doc["images"] = json::array({json{{"bufferView", w.View(png.data(), png.size(), 1)}, {"mimeType", "image/png"}}});
    w.doc["samplers"] = json::array({json{{"magFilter", 9728}, {"wrapS", 33071}}});
    w.doc["textures"] = json::array({json{{"source", 0}, {"sampler", 0}}});
    m0["pbrMetallicRoughness"]["baseColorTexture"] = {
        {"index", 0}, {"texCoord", 0},
        {"extensions", {{"KHR_texture_transform", {{"offset", {0.5, 0.25}}, {"rotation", 0.5}, {"scale", {2.0, 3.0}}}}}}};
    w.Use("KHR_texture_transform", false);
  }
  w.doc["materials"] = json::array({m0, m1});
  if (o.quantized) w.Use("KHR_mesh_quantization", true);
  return w;
}

}  // namespace exo::test
