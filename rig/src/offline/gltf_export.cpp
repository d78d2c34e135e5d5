// Baking an animation into a glTF that needs no skinning (see exo/rig/offline/gltf_export.h).
// The JSON is written with nlohmann::json, the binary chunk by hand; materials, textures,
// samplers and images are copied from the source file.
#include "exo/rig/offline/gltf_export.h"

#include <meshoptimizer.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <optional>
#include <set>
#include <span>
#include <sstream>
#include <string>

#include "exo/core/job.h"
#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "gltf_model.h"

namespace exo::rig {

bool BakeOptions::IsValid(std::string* error) const {
  if (!(fps > 0.0) || !std::isfinite(fps) || fps > 10000.0) {
    if (error) *error = "fps must be a positive number (at most 10000)";
    return false;
  }
  if (!(normal_tolerance >= 0.0 && normal_tolerance <= 2.0)) {
    if (error) *error = "the normal tolerance must be a number in [0, 2]";
    return false;
  }
  return true;
}

namespace {
std::string LowerExtension(const std::filesystem::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}
}  // namespace

bool IsBakeOutputName(const std::filesystem::path& out) {
  const std::string e = LowerExtension(out);
  return e == ".glb" || e == ".gltf";
}

int BakeFrameCount(double duration, double fps) {
  if (!(duration > 0.0) || !(fps > 0.0)) return 1;
  const double frames = std::ceil(duration * fps - 1e-6) + 1;
  return frames < 1e9 ? static_cast<int>(frames) : 1000000000;  // the caller rejects that many
}

float BakeFrameTime(int frame, double duration, double fps) {
  return static_cast<float>(std::min(static_cast<double>(frame) / fps, std::max(0.0, duration)));
}

namespace {

using nlohmann::json;

constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;
constexpr int kFloat = 5126, kUnsignedInt = 5125, kUnsignedShort = 5123, kShort = 5122;

class BinaryWriter {
 public:
  /// From now on, views are EXT_meshopt_compression-encoded (ATTRIBUTES mode) when that makes
  /// them smaller; their decoded bytes live in buffer 1, a fallback buffer without data.
  void EnableMeshopt() { meshopt_ = true; }
  bool meshopt_used() const { return fallback_bytes_ > 0; }
  std::size_t fallback_bytes() const { return fallback_bytes_; }

  /// Appends a tightly packed bufferView (4-byte aligned) and returns its index. `stride`: the
  /// element size, a hint for the meshopt encoder (4 when it is not a multiple of 4).
  int View(const void* data, std::size_t bytes, int target, std::size_t stride = 4) {
    if (meshopt_ && bytes >= 64) {
      const std::size_t padded = (bytes + 3) / 4 * 4;
      if (stride % 4 != 0 || stride > 256 || padded % stride != 0) stride = 4;
      std::vector<unsigned char> raw(padded, 0);
      std::memcpy(raw.data(), data, bytes);
      const std::size_t count = padded / stride;
      std::vector<unsigned char> encoded(meshopt_encodeVertexBufferBound(count, stride));
      const std::size_t n = meshopt_encodeVertexBuffer(encoded.data(), encoded.size(), raw.data(), count, stride);
      if (n > 0 && n < padded) {
        while (bin_.size() % 4) bin_.push_back(0);
        json v = {{"buffer", 1}, {"byteOffset", fallback_bytes_}, {"byteLength", padded},
                  {"extensions", {{"EXT_meshopt_compression", {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", n},
                                                               {"byteStride", stride}, {"count", count}, {"mode", "ATTRIBUTES"}}}}}};
        if (target) v["target"] = target;
        bin_.insert(bin_.end(), encoded.begin(), encoded.begin() + static_cast<std::ptrdiff_t>(n));
        fallback_bytes_ += padded;
        views_.push_back(std::move(v));
        return static_cast<int>(views_.size()) - 1;
      }
    }
    while (bin_.size() % 4) bin_.push_back(0);
    json v = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes}};
    if (target) v["target"] = target;
    const auto* p = static_cast<const unsigned char*>(data);
    bin_.insert(bin_.end(), p, p + bytes);
    views_.push_back(std::move(v));
    return static_cast<int>(views_.size()) - 1;
  }
  /// A VEC3 float accessor over n points (min/max included: required for POSITION).
  int Vec3(const float* xyz, std::size_t n, bool bounds) {
    const int view = View(xyz, n * 12, kArrayBuffer, 12);
    json a = {{"bufferView", view}, {"componentType", kFloat}, {"count", n}, {"type", "VEC3"}};
    if (bounds && n > 0) {
      float lo[3] = {xyz[0], xyz[1], xyz[2]}, hi[3] = {xyz[0], xyz[1], xyz[2]};
      for (std::size_t i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) {
          lo[c] = std::min(lo[c], xyz[3 * i + static_cast<std::size_t>(c)]);
          hi[c] = std::max(hi[c], xyz[3 * i + static_cast<std::size_t>(c)]);
        }
      a["min"] = {lo[0], lo[1], lo[2]};
      a["max"] = {hi[0], hi[1], hi[2]};
    }
    return Accessor(std::move(a));
  }
  int Accessor(json a) {
    accessors_.push_back(std::move(a));
    return static_cast<int>(accessors_.size()) - 1;
  }
  std::vector<unsigned char>& bin() { return bin_; }
  json& views() { return views_; }
  json& accessors() { return accessors_; }

 private:
  std::vector<unsigned char> bin_;
  json views_ = json::array(), accessors_ = json::array();
  bool meshopt_ = false;
  std::size_t fallback_bytes_ = 0;
};

// Base64 of d[begin, end); begin a multiple of 3 so that chunks concatenate.
std::string Base64(const std::vector<unsigned char>& d, std::size_t begin, std::size_t end) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((end - begin + 2) / 3 * 4);
  for (std::size_t i = begin; i < end; i += 3) {
    const std::uint32_t b = (static_cast<std::uint32_t>(d[i]) << 16) |
                            (i + 1 < end ? static_cast<std::uint32_t>(d[i + 1]) << 8 : 0u) |
                            (i + 2 < end ? static_cast<std::uint32_t>(d[i + 2]) : 0u);
    out.push_back(k[(b >> 18) & 63]);
    out.push_back(k[(b >> 12) & 63]);
    out.push_back(i + 1 < end ? k[(b >> 6) & 63] : '=');
    out.push_back(i + 2 < end ? k[b & 63] : '=');
  }
  return out;
}

// Area-weighted vertex normals of a triangle list (for primitives that have none).
void TriangleNormals(const core::Points3f& p, const std::vector<std::uint32_t>& tris, core::Points3f& n) {
  n.setZero(p.rows(), 3);
  for (std::size_t f = 0; f + 2 < tris.size(); f += 3) {
    const Eigen::Index a = tris[f], b = tris[f + 1], c = tris[f + 2];
    const Eigen::RowVector3f an = (p.row(b) - p.row(a)).cross(p.row(c) - p.row(a));
    n.row(a) += an, n.row(b) += an, n.row(c) += an;
  }
  for (Eigen::Index v = 0; v < n.rows(); ++v) {
    const float len = n.row(v).norm();
    if (len > 0) n.row(v) /= len;
  }
}

// glTF requires unit normals; a degenerate one (no area around the vertex) becomes +Y.
void UnitNormals(core::Points3f& n) {
  for (Eigen::Index v = 0; v < n.rows(); ++v) {
    const float len = n.row(v).norm();
    if (!(len > 0.5f)) n.row(v) = Eigen::RowVector3f(0, 1, 0);
    else n.row(v) /= len;
  }
}

// Materials, textures, samplers and images of the source, or nothing when they cannot be copied;
// `required`: the source's extensionsRequired.
struct CopiedMaterials {
  json materials, textures, samplers, images, required = json::array();
  bool ok = false;
};

// The names of every extension `j` carries: the keys of each "extensions" object anywhere in it
// (extensions inside extensions too, like a texture transform in a clearcoat texture), outside
// "extras", whose content is free-form.
void CollectExtensions(const json& j, std::set<std::string>& names) {
  if (j.is_array()) {
    for (const json& e : j) CollectExtensions(e, names);
    return;
  }
  if (!j.is_object()) return;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "extras") continue;
    if (it.key() == "extensions" && it->is_object())
      for (auto e = it->begin(); e != it->end(); ++e) names.insert(e.key());
    CollectExtensions(it.value(), names);
  }
}

// extensionsUsed lists every extension the document carries and extensionsRequired those of them
// the source required (an extension the bake decoded, like Draco or quantisation, is neither);
// empty lists are left out, as the spec asks.
// `own_required`: extensions the bake's own encoding needs (KHR_mesh_quantization), declared in
// both lists though they leave no "extensions" object.
void DeclareExtensions(json& doc, const json& source_required, const std::vector<std::string>& own_required) {
  std::set<std::string> used;
  CollectExtensions(doc, used);
  used.insert(own_required.begin(), own_required.end());
  doc.erase("extensionsUsed");
  doc.erase("extensionsRequired");
  if (used.empty()) return;
  doc["extensionsUsed"] = used;
  json required = json::array();
  for (const std::string& r : own_required) required.push_back(r);
  for (const json& r : source_required)
    if (r.is_string() && used.count(r.get<std::string>()) && std::find(required.begin(), required.end(), r) == required.end())
      required.push_back(r);
  if (!required.empty()) doc["extensionsRequired"] = std::move(required);
}

// The source document read again (images loaded, compressed data decoded), or nothing when it
// cannot be read: what the bake copies from it (materials, vertex attributes) is then left out.
std::optional<gltf::Document> ReadSource(const std::filesystem::path& source) {
  try {
    std::vector<std::string> warnings;
    gltf::Document doc = gltf::ReadDocument(source, true, &warnings);
    gltf::Decompress(doc, source.string());
    gltf::LoadImageBytes(doc, &warnings);
    return doc;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

// Every vertex attribute of a source primitive but POSITION, NORMAL, JOINTS_n and WEIGHTS_n
// (TEXCOORD_n, COLOR_n, TANGENT, application-specific _NAME ones), read as floats (normalised
// integers mapped to [0, 1] / [−1, 1]), with its glTF type.
struct SourceAttribute {
  std::string name, type;
  std::vector<float> values;
};
// [mesh][primitive] → its attributes; empty when the source cannot be read again (the bake then
// keeps what the loader read: TEXCOORD_0, TEXCOORD_1, COLOR_0, TANGENT).
using SourceAttributes = std::vector<std::vector<std::vector<SourceAttribute>>>;

SourceAttributes ReadSourceAttributes(const gltf::Document* doc, const std::string& file, const Scene& scene) {
  SourceAttributes out;
  if (!doc || doc->meshes.size() != scene.meshes.size()) return out;
  try {
    const gltf::AccessorReader reader(*doc, file);
    out.resize(doc->meshes.size());
    for (std::size_t m = 0; m < doc->meshes.size(); ++m) {
      if (doc->meshes[m].primitives.size() != scene.meshes[m].primitives.size()) return {};
      out[m].resize(doc->meshes[m].primitives.size());
      for (std::size_t p = 0; p < doc->meshes[m].primitives.size(); ++p)
        for (const auto& [name, accessor] : doc->meshes[m].primitives[p].attributes) {
          if (name == "POSITION" || name == "NORMAL" || name.rfind("JOINTS_", 0) == 0 || name.rfind("WEIGHTS_", 0) == 0) continue;
          const std::string where = "meshes[" + std::to_string(m) + "].primitives[" + std::to_string(p) + "].attributes." + name;
          gltf::Floats f = reader.ReadFloats(accessor, where, {});
          if (f.count != static_cast<std::size_t>(scene.meshes[m].primitives[p].vertex_count())) return {};
          for (float x : f.values)
            if (!std::isfinite(x)) return {};
          out[m][p].push_back({name, gltf::TypeName(doc->accessors[static_cast<std::size_t>(accessor)].type), std::move(f.values)});
        }
    }
  } catch (const std::exception&) {
    return {};
  }
  return out;
}

CopiedMaterials CopyMaterials(const gltf::Document* source, BinaryWriter& bin) {
  CopiedMaterials out;
  if (!source) return out;
  try {
    const gltf::Document& doc = *source;
    if (!doc.json.contains("materials")) return out;
    json images = json::array();
    for (const gltf::Image& im : doc.images) {
      std::string mime = im.mimeType;
      const std::string uri = im.uri;
      auto ends = [&](const char* e) {
        const std::string s(e);
        return uri.size() >= s.size() && std::equal(s.rbegin(), s.rend(), uri.rbegin(),
                                                    [](char a, char b) { return a == std::tolower(b); });
      };
      if (mime.empty()) mime = ends(".png") ? "image/png" : (ends(".jpg") || ends(".jpeg")) ? "image/jpeg" : "";
      if (mime.rfind("image/png", 0) == 0) mime = "image/png";
      if (mime.rfind("image/jpeg", 0) == 0) mime = "image/jpeg";
      if (im.bytes.empty() || (mime != "image/png" && mime != "image/jpeg")) return out;
      json j = {{"bufferView", bin.View(im.bytes.data(), im.bytes.size(), 0)}, {"mimeType", mime}};
      if (!im.name.empty()) j["name"] = im.name;
      images.push_back(std::move(j));
    }
    out.materials = doc.json["materials"];
    out.textures = doc.json.value("textures", json::array());
    out.samplers = doc.json.value("samplers", json::array());
    out.images = std::move(images);
    if (doc.json.contains("extensionsRequired") && doc.json["extensionsRequired"].is_array())
      out.required = doc.json["extensionsRequired"];
    out.ok = true;
  } catch (const std::exception&) {
    out.ok = false;  // materials are a courtesy: bake without them
  }
  return out;
}

// The frames of a bake through a rig. Secondary motion runs at its own step h = kRigSecondaryStep,
// whatever the frame rate: step i (i = 0, 1, ...) samples the animation at i·h, poses the driven
// control points and steps the simulation (step 0, right after the reset, starts at the driven
// shape). A frame at t takes the driven shape at t plus the offsets interpolated between the
// steps ⌈t/h⌉ − 1 and ⌈t/h⌉, which is exactly step t/h when t is on the grid (within 1e-6 of a
// step, to absorb the rounding of k/fps).
class RigBaker {
 public:
  RigBaker(const Rig* rig, const Scene& scene, const Animation* anim, ScenePose& pose, std::string file, std::size_t primitives)
      : rig_(rig), scene_(scene), anim_(anim), pose_(pose), file_(std::move(file)) {
    if (!rig_) return;
    instance_.Resize(*rig_);
    instance_.ResetSimulation();
    for (const RigLayer& l : rig_->layers) simulate_ = simulate_ || l.secondary.enabled();
    previous_offset_.assign(rig_->point_count(), core::Vec3f::Zero());
    primitive_.assign(primitives, -1);
  }

  /// Baked primitive b is the rig's primitive of (instance, primitive), with as many vertices.
  void Check(std::size_t b, std::int32_t instance, std::int32_t primitive) {
    for (std::size_t p = 0; p < rig_->primitives.size(); ++p) {
      const RigPrimitive& rp = rig_->primitives[p];
      if (rp.instance != instance || rp.primitive != primitive) continue;
      const Primitive& prim = scene_.meshes[static_cast<std::size_t>(scene_.instances[static_cast<std::size_t>(instance)].mesh)]
                                  .primitives[static_cast<std::size_t>(primitive)];
      if (static_cast<Eigen::Index>(rp.vertex_count) == prim.vertex_count() &&
          static_cast<std::size_t>(rp.first_vertex) + rp.vertex_count <= rig_->vertex_count) {
        primitive_[b] = static_cast<std::int32_t>(p);
        return;
      }
    }
    throw core::InputError(file_ + ": the rig was not bound to this character (mesh instance " + std::to_string(instance) +
                           ", primitive " + std::to_string(primitive) + ")");
  }

  /// Evaluates the frame at `time` (double, for the step grid) sampled at `sample` (the frame's time
  /// as the animation sees it).
  void Frame(double time, float sample, core::TaskRunner& runner) {
    const double h = kRigSecondaryStep;
    double s = time / h;
    if (std::abs(s - std::round(s)) < 1e-6) s = std::round(s);
    if (simulate_) {
      const double target = std::max(0.0, std::ceil(s));
      while (static_cast<double>(steps_) <= target) {
        std::copy(instance_.offset.begin(), instance_.offset.end(), previous_offset_.begin());
        Pose(static_cast<float>(static_cast<double>(steps_) * h), runner);
        StepRigSecondary(*rig_, instance_);
        ++steps_;
      }
    }
    Pose(sample, runner);
    if (!simulate_) {
      SkipRigSecondary(*rig_, instance_);
    } else {
      // The offsets of the last step taken (steps_ − 1) and of the one before, weighted by where
      // the frame falls between them.
      const double w = std::clamp(s - static_cast<double>(steps_ - 2), 0.0, 1.0);
      const float wf = static_cast<float>(w);
      for (std::size_t k = 0; k < rig_->point_count(); ++k) {
        const core::Vec3f e = w == 1.0 ? instance_.offset[k]
                                       : core::Vec3f(previous_offset_[k] + wf * (instance_.offset[k] - previous_offset_[k]));
        instance_.points[k] = instance_.driven_points[k] + e;
      }
    }
    if (!DeformRigSkin(*rig_, instance_, runner)) throw core::InputError(file_ + ": the rig does not fit the character's skeleton");
  }

  /// The frame's positions and normals of baked primitive b (normals empty when the rig has none).
  void Copy(std::size_t b, core::Points3f& pos, core::Points3f& nrm) const {
    const RigPrimitive& rp = rig_->primitives[static_cast<std::size_t>(primitive_[b])];
    const std::span<const core::Vec3f> p = instance_.positions(), n = instance_.normals();
    const Eigen::Index count = static_cast<Eigen::Index>(rp.vertex_count);
    pos.resize(count, 3);
    for (Eigen::Index v = 0; v < count; ++v) pos.row(v) = p[rp.first_vertex + static_cast<std::size_t>(v)].transpose();
    if (n.size() == p.size()) {
      nrm.resize(count, 3);
      for (Eigen::Index v = 0; v < count; ++v) nrm.row(v) = n[rp.first_vertex + static_cast<std::size_t>(v)].transpose();
    } else {
      nrm.resize(0, 3);
    }
  }

 private:
  void Pose(float t, core::TaskRunner& runner) {
    EvaluatePose(scene_, anim_, t, pose_);
    if (instance_.locals.size() != pose_.locals.size()) throw core::InputError(file_ + ": the rig does not fit the character's skeleton");
    std::copy(pose_.locals.begin(), pose_.locals.end(), instance_.locals.begin());
    if (!PoseRigPoints(*rig_, instance_, runner)) throw core::InputError(file_ + ": the rig does not fit the character's skeleton");
  }

  const Rig* rig_;
  const Scene& scene_;
  const Animation* anim_;
  ScenePose& pose_;
  std::string file_;
  RigInstance instance_;
  bool simulate_ = false;
  std::int64_t steps_ = 0;  ///< steps taken (the next step's index)
  std::vector<core::Vec3f> previous_offset_;  ///< the offsets before the last step
  std::vector<std::int32_t> primitive_;       ///< per baked primitive, its rig primitive
};


// A frame's deltas of one baked primitive as a sparse target stores them: the delta of every
// vertex (rows of kept vertices only are read) and the vertices that keep one.
struct FrameDeltas {
  core::Points3f d, dn;
  std::vector<std::uint32_t> kept;
};

// The scale s of one instance's target at one frame: the largest delta component of a kept
// vertex, raised to the largest normal delta component when that keeps the rounding within the
// tolerance (normals then quantised too, else stored as floats). s = 0 when nothing is kept.
float TargetScale(const std::vector<const FrameDeltas*>& x, double tolerance, bool* quantise_normals) {
  float s = 0.0f, sn = 0.0f;
  for (const FrameDeltas* f : x)
    for (std::uint32_t v : f->kept) {
      const Eigen::Index r = static_cast<Eigen::Index>(v);
      s = std::max(s, f->d.row(r).cwiseAbs().maxCoeff());
      sn = std::max(sn, f->dn.row(r).cwiseAbs().maxCoeff());
    }
  const double rounding = std::sqrt(3.0) / 65534.0;
  *quantise_normals = s > 0.0f && std::max(s, sn) * rounding <= std::max(tolerance, s * rounding);
  if (*quantise_normals) s = std::max(s, sn);
  return s;
}

// One sparse morph target of n vertices: the kept rows of x.d as normalized int16 of d / s, the
// normals' x.dn / s as int16 too when quantise_normals, else as floats.
json SparseTarget(BinaryWriter& bin, const FrameDeltas& x, std::size_t n, float s, bool quantise_normals, std::size_t* deltas) {
  std::vector<std::int16_t> quantised, normal_shorts;
  std::vector<float> normal_values;
  quantised.reserve(3 * x.kept.size());
  int lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  for (std::uint32_t v : x.kept) {
    const Eigen::Index r = static_cast<Eigen::Index>(v);
    const Eigen::RowVector3f dn = x.dn.row(r) / s;
    for (int c = 0; c < 3; ++c) {
      const int q = static_cast<int>(std::lround(std::clamp(x.d(r, c) / s, -1.0f, 1.0f) * 32767.0f));
      quantised.push_back(static_cast<std::int16_t>(q));
      if (quantise_normals)
        normal_shorts.push_back(static_cast<std::int16_t>(std::lround(std::clamp(dn[c], -1.0f, 1.0f) * 32767.0f)));
      else
        normal_values.push_back(dn[c]);
      lo[c] = std::min(lo[c], q);
      hi[c] = std::max(hi[c], q);
    }
  }
  if (x.kept.size() == n && n > 0)  // no vertex keeps the implicit zero
    for (int c = 0; c < 3; ++c) {
      lo[c] = quantised[static_cast<std::size_t>(c)], hi[c] = lo[c];
      for (std::size_t v = 0; v < n; ++v) {
        lo[c] = std::min<int>(lo[c], quantised[3 * v + static_cast<std::size_t>(c)]);
        hi[c] = std::max<int>(hi[c], quantised[3 * v + static_cast<std::size_t>(c)]);
      }
    }
  json position = {{"componentType", kShort}, {"normalized", true}, {"count", n}, {"type", "VEC3"},
                   {"min", {lo[0], lo[1], lo[2]}}, {"max", {hi[0], hi[1], hi[2]}}};
  json normal = {{"componentType", quantise_normals ? kShort : kFloat}, {"count", n}, {"type", "VEC3"}};
  if (quantise_normals) normal["normalized"] = true;
  if (!x.kept.empty()) {
    int indices = 0, type = kUnsignedInt;
    if (n <= 65536) {
      std::vector<std::uint16_t> small(x.kept.begin(), x.kept.end());
      indices = bin.View(small.data(), small.size() * 2, 0);
      type = kUnsignedShort;
    } else {
      indices = bin.View(x.kept.data(), x.kept.size() * 4, 0);
    }
    const json idx = {{"bufferView", indices}, {"componentType", type}};
    position["sparse"] = {{"count", x.kept.size()}, {"indices", idx},
                          {"values", {{"bufferView", bin.View(quantised.data(), quantised.size() * 2, 0)}}}};
    normal["sparse"] = {{"count", x.kept.size()}, {"indices", idx},
                        {"values", {{"bufferView", quantise_normals ? bin.View(normal_shorts.data(), normal_shorts.size() * 2, 0)
                                                                    : bin.View(normal_values.data(), normal_values.size() * 4, 0)}}}};
    *deltas += x.kept.size();
  }
  return {{"POSITION", bin.Accessor(std::move(position))}, {"NORMAL", bin.Accessor(std::move(normal))}};
}

// Σ w_i world_from_bind_i of vertex v (the matrix LBS applies to it); `off`: its skin's first matrix.
Eigen::Matrix4f BlendedSkinMatrix(const ScenePose& pose, const Primitive& prim, std::size_t off, std::size_t v) {
  const std::size_t k = static_cast<std::size_t>(prim.influences), at = v * k;
  Eigen::Matrix4f m = Eigen::Matrix4f::Zero();
  for (std::size_t c = 0; c < k; ++c)
    if (const float w = prim.weights[at + c]; w != 0.0f) m += w * pose.skin_matrices[off + prim.joints[at + c]];
  return m;
}

// kSkin: the corrective of one primitive at one frame. For each vertex, L, t: its blended skin
// matrix (Σ w_i world_from_bind_i, as LBS blends them) or its node's world matrix when unskinned;
// a vertex whose result x is farther than the tolerance from LBS, L p + t, or whose result's unit
// normal is farther than normal_tolerance from LBS's, normalize(cof(L) n_p), keeps
// δ = L⁻¹ (x − t) − p and δn = sign(det L) · normalize(Lᵀ n_x) − n_p, so that LBS of p + δ is x
// and the cofactor of L maps n_p + δn along n_x (exoskin's and glTF's normal transform).
void SkinCorrective(const Scene& scene, const ScenePose& pose, const MeshInstance& inst, const Primitive& prim,
                    const core::Points3f& rest_p, const core::Points3f& rest_n, const core::Points3f& x, const core::Points3f& xn,
                    double tolerance, double normal_tolerance, FrameDeltas& out) {
  const Eigen::Index n = rest_p.rows();
  out.d.resize(n, 3);
  out.dn.resize(n, 3);
  out.kept.clear();
  const bool skinned = inst.skin >= 0 && prim.influences > 0;
  const std::size_t off = skinned ? static_cast<std::size_t>(scene.skins[static_cast<std::size_t>(inst.skin)].matrix_offset) : 0;
  const Eigen::Matrix4f rigid = pose.world_from_joint[static_cast<std::size_t>(inst.joint)];
  for (Eigen::Index v = 0; v < n; ++v) {
    const Eigen::Matrix4f m = skinned ? BlendedSkinMatrix(pose, prim, off, static_cast<std::size_t>(v)) : rigid;
    const Eigen::Matrix3d l = m.topLeftCorner<3, 3>().cast<double>();
    const Eigen::Vector3d t = m.topRightCorner<3, 1>().cast<double>();
    const Eigen::Vector3d p = rest_p.row(v).transpose().cast<double>(), target = x.row(v).transpose().cast<double>();
    const bool far = (target - (l * p + t)).norm() > tolerance;
    if (!far && !(normal_tolerance < 2.0)) continue;
    const double det = l.determinant(), size = l.norm();
    if (!(std::abs(det) > 1e-9 * size * size * size)) continue;  // a collapsed vertex cannot be corrected
    const Eigen::Vector3d nx = xn.row(v).transpose().cast<double>().normalized(), n0 = rest_n.row(v).transpose().cast<double>();
    if (!far) {  // LBS's normal, cof(L) n ∝ sign(det L) L⁻ᵀ n, against the result's
      const Eigen::Vector3d lbs = ((det > 0 ? 1.0 : -1.0) * l.inverse().transpose() * n0).normalized();
      if (!((lbs - nx).norm() > normal_tolerance)) continue;
    }
    out.d.row(v) = (l.inverse() * (target - t) - p).transpose().cast<float>();
    const Eigen::Vector3d np = (det > 0 ? 1.0 : -1.0) * (l.transpose() * nx).normalized();
    out.dn.row(v) = np.cast<float>().transpose() - rest_n.row(v);
    out.kept.push_back(static_cast<std::uint32_t>(v));
  }
}

// Writes doc and the binary chunk to `out` (.glb: binary; .gltf: JSON with the buffer as a data
// URI streamed in place), atomically; returns the bytes written.
std::size_t WriteBake(json doc, BinaryWriter& bin, const std::filesystem::path& out) {
  std::vector<unsigned char>& data = bin.bin();
  while (data.size() % 4) data.push_back(0);
  const bool glb = LowerExtension(out) == ".glb";
  // The .gltf's data URI is streamed in place of this placeholder.
  const std::string placeholder = "@exo-bake-buffer@";
  if (!data.empty()) {
    doc["bufferViews"] = std::move(bin.views());
    doc["accessors"] = std::move(bin.accessors());
    json buffer = {{"byteLength", data.size()}};
    if (!glb) buffer["uri"] = placeholder;
    doc["buffers"] = json::array({buffer});
    if (bin.meshopt_used())  // the decoded bytes of the compressed views: no data of its own
      doc["buffers"].push_back({{"byteLength", bin.fallback_bytes()}, {"extensions", {{"EXT_meshopt_compression", {{"fallback", true}}}}}});
  }
  std::string text = doc.dump(glb ? -1 : 1);
  doc = json();
  std::size_t bytes = 0;
  core::WriteFileAtomically(out, [&](std::ostream& os) {
    auto put = [&](const void* p, std::size_t n) {
      os.write(static_cast<const char*>(p), static_cast<std::streamsize>(n));
      bytes += n;
    };
    if (glb) {
      while (text.size() % 4) text.push_back(' ');
      const std::uint32_t total = static_cast<std::uint32_t>(12 + 8 + text.size() + (data.empty() ? 0 : 8 + data.size()));
      auto u32 = [&](std::uint32_t v) { put(&v, 4); };
      put("glTF", 4);
      u32(2);
      u32(total);
      u32(static_cast<std::uint32_t>(text.size()));
      u32(0x4E4F534Au);  // JSON
      put(text.data(), text.size());
      if (!data.empty()) {
        u32(static_cast<std::uint32_t>(data.size()));
        u32(0x004E4942u);  // BIN
        put(data.data(), data.size());
      }
    } else {
      const std::size_t at = data.empty() ? std::string::npos : text.find(placeholder);
      if (at == std::string::npos) {
        put(text.data(), text.size());
      } else {
        put(text.data(), at);
        const std::string prefix = "data:application/octet-stream;base64,";
        put(prefix.data(), prefix.size());
        for (std::size_t from = 0; from < data.size(); from += 3 * 65536) {  // base64 in chunks
          const std::string chunk = Base64(data, from, std::min(data.size(), from + 3 * 65536));
          put(chunk.data(), chunk.size());
        }
        put(text.data() + at + placeholder.size(), text.size() - at - placeholder.size());
      }
      put("\n", 1);
    }
  });
  return bytes;
}

json Floats(const Eigen::Vector3f& v) { return {v.x(), v.y(), v.z()}; }

}  // namespace

BakeSummary BakeGltf(const LoadedCharacter& character, const BakeOptions& options, const std::filesystem::path& out,
                     core::TaskRunner& runner) {
  const Scene& scene = character.scene;
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError(out.string() + ": " + why);
  if (!IsBakeOutputName(out))
    throw core::InputError(out.string() + ": a bake is written as .glb (binary) or .gltf (JSON with an embedded buffer)");
  if (options.animation >= static_cast<std::int32_t>(scene.animations.size()))
    throw core::InputError(character.file.string() + ": animation " + std::to_string(options.animation) + " does not exist");
  const Animation* anim = options.animation >= 0 ? &scene.animations[static_cast<std::size_t>(options.animation)] : nullptr;
  const double duration = anim ? anim->duration : 0.0;
  const int frames = anim ? BakeFrameCount(duration, options.fps) : 1;
  std::size_t vertices = 0;
  for (const MeshInstance& inst : scene.instances)
    for (const Primitive& p : scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives)
      vertices += static_cast<std::size_t>(p.vertex_count());
  if (frames > 100000 || static_cast<double>(frames) * static_cast<double>(vertices) > 5e7)
    throw core::InputError(character.file.string() + ": " + std::to_string(duration) + " s at " + std::to_string(options.fps) +
                           " fps is " + std::to_string(frames) + " frames of " + std::to_string(vertices) +
                           " vertices: too much to bake (at most 100000 frames and 5e7 vertex-frames)");
  const bool skin_mode = options.mode == BakeMode::kSkin;
  const bool sparse = options.mode != BakeMode::kDense;  // kSkin's correctives are sparse targets
  if (skin_mode)
    for (const MeshInstance& inst : scene.instances) {
      if (inst.skin < 0) continue;
      const SceneMesh& sm = scene.meshes[static_cast<std::size_t>(inst.mesh)];
      for (std::size_t p = 0; p < sm.primitives.size(); ++p)
        if (sm.primitives[p].influences == 0)
          throw core::InputError(character.file.string() + ": " + inst.name + ": primitive " + std::to_string(p) +
                                 " has no JOINTS_0 / WEIGHTS_0 though its node has a skin: it cannot be baked with its skin");
    }

  // Frames are streamed: each is posed, encoded into the binary chunk and dropped; only the base
  // (frame 0, or the bind pose for kSkin) and the current frame of every (instance, primitive)
  // stay in memory.
  struct Baked {
    std::int32_t instance, primitive;
    core::Points3f base_positions, base_normals, positions, normals;  // base, frame k
    FrameDeltas deltas;
    json attributes, targets = json::array();
    core::Points3f morphed_positions, morphed_normals;  // kSkin: the base with the source's morph targets at frame k
  };
  std::vector<Baked> baked;
  std::vector<std::size_t> first_of_instance;  // baked[first_of_instance[i]...] are instance i's
  for (std::size_t i = 0; i < scene.instances.size(); ++i) {
    first_of_instance.push_back(baked.size());
    for (std::size_t p = 0; p < scene.meshes[static_cast<std::size_t>(scene.instances[i].mesh)].primitives.size(); ++p)
      baked.push_back({static_cast<std::int32_t>(i), static_cast<std::int32_t>(p), {}, {}, {}, {}, {}, json(), json::array(), {}, {}});
  }
  first_of_instance.push_back(baked.size());
  ScenePose pose;
  pose.Resize(scene);
  DeformScratch scratch;
  RigBaker rig_baker(options.rig, scene, anim, pose, character.file.string(), baked.size());
  if (options.rig)
    for (std::size_t b = 0; b < baked.size(); ++b) rig_baker.Check(b, baked[b].instance, baked[b].primitive);

  BinaryWriter bin;
  SourceAttributes attributes;
  const CopiedMaterials mats = [&] {
    std::optional<gltf::Document> source = ReadSource(character.file);
    attributes = ReadSourceAttributes(source ? &*source : nullptr, character.file.string(), scene);
    return CopyMaterials(source ? &*source : nullptr, bin);
  }();
  if (options.meshopt) bin.EnableMeshopt();  // after the images, which stay as they are
  // Per instance, the weight of target k at frame k (1, or the sparse scale s_k).
  std::vector<std::vector<float>> scales(scene.instances.size(), std::vector<float>(static_cast<std::size_t>(frames), 1.0f));
  // kSkin: the joints' local transforms at every frame, and per instance the frames that have a
  // corrective target (target j is frame target_frames[i][j]).
  const std::size_t joints = static_cast<std::size_t>(scene.skeleton.joint_count());
  std::vector<Transform> sampled;
  if (skin_mode) sampled.reserve(static_cast<std::size_t>(frames) * joints);
  std::vector<std::vector<int>> target_frames(scene.instances.size());
  // kSkin: per instance, the source's morph targets kept as targets 0 … T − 1 (the correctives
  // follow them), and every frame's sampled morph weights (ScenePose::weights, frame-major).
  std::vector<std::size_t> morphs(scene.instances.size(), 0);
  for (std::size_t i = 0; i < scene.instances.size() && skin_mode; ++i) {
    const MeshInstance& inst = scene.instances[i];
    std::size_t t = static_cast<std::size_t>(std::max(0, inst.weight_count));
    for (const Primitive& p : scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives)
      t = std::min(t, static_cast<std::size_t>(std::max(0, p.target_count)));
    morphs[i] = t;
  }
  std::vector<float> sampled_weights;
  if (skin_mode) sampled_weights.reserve(static_cast<std::size_t>(frames) * scene.rest_weights.size());
  double tolerance = 0.0;
  std::size_t deltas = 0;
  for (int k = 0; k < frames; ++k) {
    if (options.rig) {
      rig_baker.Frame(std::min(static_cast<double>(k) / options.fps, std::max(0.0, duration)), BakeFrameTime(k, duration, options.fps),
                      runner);
    } else {
      EvaluatePose(scene, anim, BakeFrameTime(k, duration, options.fps), pose);
    }
    if (skin_mode) {
      sampled.insert(sampled.end(), pose.locals.begin(), pose.locals.end());
      sampled_weights.insert(sampled_weights.end(), pose.weights.begin(), pose.weights.end());
    }
    for (std::size_t bi = 0; bi < baked.size(); ++bi) {
      Baked& b = baked[bi];
      const MeshInstance& inst = scene.instances[static_cast<std::size_t>(b.instance)];
      const Primitive& prim = scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives[static_cast<std::size_t>(b.primitive)];
      if (options.rig) rig_baker.Copy(bi, b.positions, b.normals);
      else DeformPrimitive(scene, pose, b.instance, b.primitive, options.skinning, b.positions, &b.normals, runner, &scratch);
      if (b.normals.rows() != b.positions.rows()) TriangleNormals(b.positions, prim.triangles, b.normals);
      if (k == 0) {
        const std::size_t n = static_cast<std::size_t>(prim.vertex_count());
        if (skin_mode) {
          b.base_positions = prim.positions;
          if (prim.normals.rows() == prim.positions.rows()) b.base_normals = prim.normals;
          else TriangleNormals(prim.positions, prim.triangles, b.base_normals);
          UnitNormals(b.base_normals);
        } else {
          UnitNormals(b.normals);
          b.base_positions = b.positions;
          b.base_normals = b.normals;
        }
        b.attributes = {{"POSITION", bin.Vec3(b.base_positions.data(), n, true)}, {"NORMAL", bin.Vec3(b.base_normals.data(), n, false)}};
        // Every other attribute of the source primitive, as floats; TANGENT in the bind space
        // for kSkin, else turned with the vertex's LBS matrix at frame 0 (no tangent deltas).
        std::vector<SourceAttribute> fallback;
        const std::vector<SourceAttribute>* others = &fallback;
        if (!attributes.empty()) {
          others = &attributes[static_cast<std::size_t>(inst.mesh)][static_cast<std::size_t>(b.primitive)];
        } else {
          auto keep = [&](const char* name, const char* type, const float* data, Eigen::Index rows, std::size_t width) {
            if (rows == static_cast<Eigen::Index>(n) && n > 0) fallback.push_back({name, type, std::vector<float>(data, data + n * width)});
          };
          keep("TEXCOORD_0", "VEC2", prim.texcoords.data(), prim.texcoords.rows(), 2);
          keep("TEXCOORD_1", "VEC2", prim.texcoords1.data(), prim.texcoords1.rows(), 2);
          keep("COLOR_0", "VEC4", prim.colors.data(), prim.colors.rows(), 4);
          keep("TANGENT", "VEC4", prim.tangents.data(), prim.tangents.rows(), 4);
        }
        for (const SourceAttribute& a : *others) {
          const float* data = a.values.data();
          std::vector<float> turned;
          if (a.name == "TANGENT" && !skin_mode && a.values.size() == 4 * n) {
            turned = a.values;
            const bool skinned = inst.skin >= 0 && prim.influences > 0;
            const std::size_t off = skinned ? static_cast<std::size_t>(scene.skins[static_cast<std::size_t>(inst.skin)].matrix_offset) : 0;
            for (std::size_t v = 0; v < n; ++v) {
              const Eigen::Matrix4f m = skinned ? BlendedSkinMatrix(pose, prim, off, v) : pose.world_from_joint[static_cast<std::size_t>(inst.joint)];
              Eigen::Vector3f t = m.topLeftCorner<3, 3>() * Eigen::Vector3f(turned[4 * v], turned[4 * v + 1], turned[4 * v + 2]);
              t = t.norm() > 0.0f ? Eigen::Vector3f(t.normalized()) : Eigen::Vector3f::UnitX();
              turned[4 * v] = t.x(), turned[4 * v + 1] = t.y(), turned[4 * v + 2] = t.z();
            }
            data = turned.data();
          }
          b.attributes[a.name] = bin.Accessor({{"bufferView", bin.View(data, a.values.size() * 4, kArrayBuffer)},
                                               {"componentType", kFloat}, {"count", n}, {"type", a.type}});
        }
        // kSkin: the source's morph targets, as the source has them (bind space, floats); a
        // target without NORMAL deltas gets a zero NORMAL accessor, as the correctives have one.
        for (std::size_t t = 0; skin_mode && t < morphs[static_cast<std::size_t>(b.instance)] && n > 0; ++t) {
          json target = {{"POSITION", bin.Vec3(prim.morph_positions.data() + 3 * t * n, n, true)}};
          if (prim.morph_normals.rows() == prim.morph_positions.rows())
            target["NORMAL"] = bin.Vec3(prim.morph_normals.data() + 3 * t * n, n, false);
          else
            target["NORMAL"] = bin.Accessor({{"componentType", kFloat}, {"count", n}, {"type", "VEC3"}});
          b.targets.push_back(std::move(target));
        }
        if (skin_mode && inst.skin >= 0 && n > 0) {
          const std::size_t influences = static_cast<std::size_t>(prim.influences);
          std::vector<std::uint16_t> j4(4 * n);
          std::vector<float> w4(4 * n);
          for (std::size_t set = 0; 4 * set < influences; ++set) {
            for (std::size_t v = 0; v < n; ++v)
              for (std::size_t c = 0; c < 4; ++c) {
                j4[4 * v + c] = prim.joints[v * influences + 4 * set + c];
                w4[4 * v + c] = prim.weights[v * influences + 4 * set + c];
              }
            const std::string s = std::to_string(set);
            b.attributes["JOINTS_" + s] = bin.Accessor({{"bufferView", bin.View(j4.data(), j4.size() * 2, kArrayBuffer)},
                                                        {"componentType", kUnsignedShort}, {"count", n}, {"type", "VEC4"}});
            b.attributes["WEIGHTS_" + s] = bin.Accessor({{"bufferView", bin.View(w4.data(), w4.size() * 4, kArrayBuffer)},
                                                         {"componentType", kFloat}, {"count", n}, {"type", "VEC4"}});
          }
        }
      }
    }
    if (k == 0 && sparse) {
      tolerance = options.tolerance;
      if (tolerance < 0) {
        Eigen::RowVector3f lo = Eigen::RowVector3f::Constant(INFINITY), hi = -lo;
        for (const Baked& b : baked)
          if (b.positions.rows() > 0) {
            lo = lo.cwiseMin(b.positions.colwise().minCoeff());
            hi = hi.cwiseMax(b.positions.colwise().maxCoeff());
          }
        tolerance = lo.x() <= hi.x() ? 1e-4 * static_cast<double>((hi - lo).norm()) : 0.0;
      }
    }
    if (frames > 1 || skin_mode) {
      for (std::size_t i = 0; i < scene.instances.size(); ++i) {
        const MeshInstance& inst = scene.instances[i];
        const std::size_t first = first_of_instance[i], end = first_of_instance[i + 1];
        if (!sparse) {
          for (std::size_t bi = first; bi < end; ++bi) {
            Baked& b = baked[bi];
            const std::size_t n = static_cast<std::size_t>(b.positions.rows());
            b.positions -= b.base_positions;
            b.normals -= b.base_normals;
            b.targets.push_back({{"POSITION", bin.Vec3(b.positions.data(), n, true)}, {"NORMAL", bin.Vec3(b.normals.data(), n, false)}});
            deltas += n;
          }
          continue;
        }
        bool any = false;
        for (std::size_t bi = first; bi < end; ++bi) {
          Baked& b = baked[bi];
          FrameDeltas& x = b.deltas;
          if (skin_mode) {
            const Primitive& prim = scene.meshes[static_cast<std::size_t>(inst.mesh)].primitives[static_cast<std::size_t>(b.primitive)];
            // The base a player morphs: bind positions + Σ w_t Δ_t, normals n + Σ w_t Δn_t (not
            // normalised: the corrective's normal delta completes that sum).
            const core::Points3f* base_p = &b.base_positions;
            const core::Points3f* base_n = &b.base_normals;
            const Eigen::Index n = b.base_positions.rows();
            bool morphed = false;
            for (std::size_t t = 0; t < morphs[i]; ++t) {
              const float wt = pose.weights[static_cast<std::size_t>(inst.weights_offset) + t];
              if (wt == 0.0f) continue;
              if (!morphed) {
                b.morphed_positions = b.base_positions;
                b.morphed_normals = b.base_normals;
                morphed = true;
              }
              const Eigen::Index row = static_cast<Eigen::Index>(t) * n;
              b.morphed_positions += wt * prim.morph_positions.middleRows(row, n);
              if (prim.morph_normals.rows() == prim.morph_positions.rows()) b.morphed_normals += wt * prim.morph_normals.middleRows(row, n);
            }
            if (morphed) base_p = &b.morphed_positions, base_n = &b.morphed_normals;
            const double normal_tolerance = prim.normals.rows() == prim.positions.rows() ? options.normal_tolerance : 2.0;
            SkinCorrective(scene, pose, inst, prim, *base_p, *base_n, b.positions, b.normals, tolerance, normal_tolerance, x);
          } else {
            x.d = b.positions - b.base_positions;
            x.dn = b.normals - b.base_normals;
            x.kept.clear();
            for (Eigen::Index v = 0; v < x.d.rows(); ++v)
              if (static_cast<double>(x.d.row(v).norm()) > tolerance ||
                  static_cast<double>((b.normals.row(v).normalized() - b.base_normals.row(v)).norm()) > options.normal_tolerance)
                x.kept.push_back(static_cast<std::uint32_t>(v));
          }
          any = any || !x.kept.empty();
        }
        if (skin_mode && !any) continue;  // LBS is this frame's result: no corrective
        std::vector<const FrameDeltas*> parts;
        for (std::size_t bi = first; bi < end; ++bi) parts.push_back(&baked[bi].deltas);
        bool quantise_normals = false;
        const float s = TargetScale(parts, tolerance, &quantise_normals);
        const float weight = s > 0.0f ? s : 1.0f;
        scales[i][static_cast<std::size_t>(k)] = weight;
        if (skin_mode) target_frames[i].push_back(k);
        for (std::size_t bi = first; bi < end; ++bi) {
          Baked& b = baked[bi];
          b.targets.push_back(SparseTarget(bin, b.deltas, static_cast<std::size_t>(b.positions.rows()), weight, quantise_normals, &deltas));
        }
      }
    }
    if (options.progress) options.progress(k + 1, frames);
  }
  for (Baked& b : baked) {  // only the JSON is needed from here on
    b.base_positions = b.positions = b.base_normals = b.normals = b.morphed_positions = b.morphed_normals = core::Points3f();
    b.deltas = FrameDeltas();
  }

  const std::vector<float> times = [&] {
    std::vector<float> t(static_cast<std::size_t>(frames));
    for (int k = 0; k < frames; ++k) t[static_cast<std::size_t>(k)] = BakeFrameTime(k, duration, options.fps);
    return t;
  }();
  auto times_accessor = [&] {
    return bin.Accessor({{"bufferView", bin.View(times.data(), times.size() * 4, 0)}, {"componentType", kFloat},
                         {"count", frames}, {"type", "SCALAR"}, {"min", {times.front()}}, {"max", {times.back()}}});
  };
  json doc = {{"asset", {{"version", "2.0"}, {"generator", "exoskin exo bake"}}}, {"scene", 0}};
  int primitive_count = 0, target_count = 0, channel_count = 0, morph_count = 0;
  auto primitive_json = [&](const Primitive& prim, Baked& bk) {
    json jp = {{"attributes", std::move(bk.attributes)}, {"mode", 4}};
    if (!prim.triangles.empty())
      jp["indices"] = bin.Accessor({{"bufferView", bin.View(prim.triangles.data(), prim.triangles.size() * 4, kElementArrayBuffer)},
                                    {"componentType", kUnsignedInt}, {"count", prim.triangles.size()}, {"type", "SCALAR"}});
    if (mats.ok && prim.material >= 0) jp["material"] = prim.material;
    if (!bk.targets.empty()) jp["targets"] = std::move(bk.targets);
    ++primitive_count;
    return jp;
  };
  if (!skin_mode) {
    json meshes = json::array(), nodes = json::array();
    // Times, shared by every channel, and the STEP weights (row k = s_k e_k): one accessor shared
    // by every channel when the weights are all 1, else one per instance.
    int times_acc = -1;
    std::vector<int> weights_acc(scene.instances.size(), -1);
    if (frames > 1) {
      times_acc = times_accessor();
      std::vector<float> w(static_cast<std::size_t>(frames) * static_cast<std::size_t>(frames), 0.0f);
      for (std::size_t i = 0; i < scene.instances.size(); ++i) {
        if (i > 0 && !sparse) {
          weights_acc[i] = weights_acc[0];
          continue;
        }
        for (int k = 0; k < frames; ++k)
          w[static_cast<std::size_t>(k) * static_cast<std::size_t>(frames) + static_cast<std::size_t>(k)] = scales[i][static_cast<std::size_t>(k)];
        weights_acc[i] = bin.Accessor({{"bufferView", bin.View(w.data(), w.size() * 4, 0)}, {"componentType", kFloat},
                                       {"count", w.size()}, {"type", "SCALAR"}});
      }
    }
    std::size_t b = 0;
    for (std::size_t i = 0; i < scene.instances.size(); ++i) {
      const MeshInstance& inst = scene.instances[i];
      const SceneMesh& sm = scene.meshes[static_cast<std::size_t>(inst.mesh)];
      json prims = json::array();
      for (std::size_t p = 0; p < sm.primitives.size(); ++p, ++b) prims.push_back(primitive_json(sm.primitives[p], baked[b]));
      json mesh = {{"name", inst.name}, {"primitives", prims}};
      if (frames > 1) {
        mesh["weights"] = std::vector<float>(static_cast<std::size_t>(frames), 0.0f);
        target_count += frames;
      }
      meshes.push_back(std::move(mesh));
      nodes.push_back({{"name", inst.name}, {"mesh", static_cast<int>(i)}});
    }
    json roots = json::array();
    for (std::size_t i = 0; i < nodes.size(); ++i) roots.push_back(i);
    doc["scenes"] = json::array({json{{"nodes", roots}}});
    if (!nodes.empty()) {
      doc["nodes"] = std::move(nodes);
      doc["meshes"] = std::move(meshes);
    }
    if (frames > 1 && !scene.instances.empty()) {
      json samplers = json::array(), channels = json::array();
      for (std::size_t i = 0; i < scene.instances.size(); ++i) {
        samplers.push_back({{"input", times_acc}, {"output", weights_acc[i]}, {"interpolation", "STEP"}});
        channels.push_back({{"sampler", i}, {"target", {{"node", i}, {"path", "weights"}}}});
      }
      doc["animations"] = json::array({json{{"name", anim->name.empty() ? "baked" : anim->name},
                                            {"samplers", samplers}, {"channels", channels}}});
    }
  } else {
    // The node hierarchy is the skeleton's: output node j is joint j (parents before children,
    // the default scene's nodes first), with its rest transform.
    const Skeleton& sk = scene.skeleton;
    std::vector<int> instance_of_joint(joints, -1);
    for (std::size_t i = 0; i < scene.instances.size(); ++i) instance_of_joint[static_cast<std::size_t>(scene.instances[i].joint)] = static_cast<int>(i);
    std::vector<std::vector<std::size_t>> children(joints);
    for (std::size_t j = 0; j < joints; ++j)
      if (sk.parents[j] >= 0) children[static_cast<std::size_t>(sk.parents[j])].push_back(j);
    std::vector<char> skin_joint(joints, 0), rerooted(joints, 0);
    for (const Skin& s : scene.skins)
      for (std::int32_t j : s.joints) skin_joint[static_cast<std::size_t>(j)] = 1;
    for (const MeshInstance& inst : scene.instances) {
      const std::size_t j = static_cast<std::size_t>(inst.joint);
      if (inst.skin >= 0 && sk.parents[j] >= 0 && children[j].empty() && !skin_joint[j]) rerooted[j] = 1;
    }
    auto top = [&](std::size_t j) {
      while (sk.parents[j] >= 0) j = static_cast<std::size_t>(sk.parents[j]);
      return j;
    };
    // Roots in order, each followed by the skinned-mesh nodes moved out of its tree.
    json roots = json::array();
    for (std::size_t j = 0; j < joints; ++j) {
      if (sk.parents[j] >= 0) continue;
      roots.push_back(j);
      for (std::size_t m = 0; m < joints; ++m)
        if (rerooted[m] && top(m) == j) roots.push_back(m);
    }
    // Skins used by an instance, in file order.
    std::vector<int> skin_out(scene.skins.size(), -1);
    json skins = json::array();
    for (std::size_t s = 0; s < scene.skins.size(); ++s) {
      bool used = false;
      for (const MeshInstance& inst : scene.instances) used = used || inst.skin == static_cast<std::int32_t>(s);
      if (!used) continue;
      const Skin& skin = scene.skins[s];
      std::vector<float> ibm;
      for (const Eigen::Matrix4f& m : skin.joint_from_bind) ibm.insert(ibm.end(), m.data(), m.data() + 16);
      json js = {{"joints", skin.joints},
                 {"inverseBindMatrices", bin.Accessor({{"bufferView", bin.View(ibm.data(), ibm.size() * 4, 0)}, {"componentType", kFloat},
                                                        {"count", skin.joints.size()}, {"type", "MAT4"}})}};
      if (skin.skeleton >= 0) js["skeleton"] = skin.skeleton;
      if (!skin.name.empty()) js["name"] = skin.name;
      skin_out[s] = static_cast<int>(skins.size());
      skins.push_back(std::move(js));
    }
    json nodes = json::array(), meshes = json::array();
    std::size_t b = 0;
    for (std::size_t i = 0; i < scene.instances.size(); ++i) {
      const MeshInstance& inst = scene.instances[i];
      const SceneMesh& sm = scene.meshes[static_cast<std::size_t>(inst.mesh)];
      json prims = json::array();
      for (std::size_t p = 0; p < sm.primitives.size(); ++p, ++b) prims.push_back(primitive_json(sm.primitives[p], baked[b]));
      json mesh = {{"name", sm.name.empty() ? inst.name : sm.name}, {"primitives", prims}};
      const std::vector<int>& tf = target_frames[i];
      const std::size_t kept = morphs[i];
      if (kept + tf.size() > 0) {
        // The weights at frame 0, for a viewer that does not play: the source's, then the correctives'.
        std::vector<float> w0(kept + tf.size(), 0.0f);
        for (std::size_t t = 0; t < kept; ++t) w0[t] = sampled_weights[static_cast<std::size_t>(inst.weights_offset) + t];
        if (!tf.empty() && tf[0] == 0) w0[kept] = scales[i][0];
        mesh["weights"] = w0;
        target_count += static_cast<int>(tf.size());
        morph_count += static_cast<int>(kept);
      }
      meshes.push_back(std::move(mesh));
    }
    for (std::size_t j = 0; j < joints; ++j) {
      json node = json::object();
      const int i = instance_of_joint[j];
      if (!sk.names[j].empty()) node["name"] = sk.names[j];
      else if (i >= 0) node["name"] = scene.instances[static_cast<std::size_t>(i)].name;  // as `exo pose` names it
      json ch = json::array();
      for (std::size_t c : children[j])
        if (!rerooted[c]) ch.push_back(c);
      if (!ch.empty()) node["children"] = std::move(ch);
      const Transform& r = sk.rest[j];
      if (!rerooted[j]) {
        if (r.translation != Eigen::Vector3f::Zero()) node["translation"] = Floats(r.translation);
        if (r.rotation.coeffs() != Eigen::Quaternionf::Identity().coeffs())
          node["rotation"] = {r.rotation.x(), r.rotation.y(), r.rotation.z(), r.rotation.w()};
        if (r.scale != Eigen::Vector3f::Ones()) node["scale"] = Floats(r.scale);
      }
      if (i >= 0) {
        const MeshInstance& inst = scene.instances[static_cast<std::size_t>(i)];
        node["mesh"] = i;
        if (inst.skin >= 0) node["skin"] = skin_out[static_cast<std::size_t>(inst.skin)];
      }
      nodes.push_back(std::move(node));
    }
    doc["scenes"] = json::array({json{{"nodes", roots}}});
    if (!nodes.empty()) doc["nodes"] = std::move(nodes);
    if (!meshes.empty()) doc["meshes"] = std::move(meshes);
    if (!skins.empty()) doc["skins"] = std::move(skins);
    // LINEAR channels: the joints' sampled locals (those that move) and the correctives' weights.
    if (frames > 1) {
      const int times_acc = times_accessor();
      json samplers = json::array(), channels = json::array();
      auto channel = [&](std::size_t node, const char* path, const std::vector<float>& values, const char* type) {
        const std::size_t components = std::string(type) == "VEC4" ? 4 : std::string(type) == "VEC3" ? 3 : 1;
        const int acc = bin.Accessor({{"bufferView", bin.View(values.data(), values.size() * 4, 0)}, {"componentType", kFloat},
                                      {"count", values.size() / components}, {"type", type}});
        channels.push_back({{"sampler", samplers.size()}, {"target", {{"node", node}, {"path", path}}}});
        samplers.push_back({{"input", times_acc}, {"output", acc}, {"interpolation", "LINEAR"}});
      };
      std::vector<float> values;
      for (std::size_t j = 0; j < joints; ++j) {
        if (rerooted[j]) continue;  // glTF ignores a skinned mesh's node transform
        const Transform& r = sk.rest[j];
        bool t = false, q = false, s = false;
        for (int k = 0; k < frames; ++k) {
          const Transform& l = sampled[static_cast<std::size_t>(k) * joints + j];
          t = t || l.translation != r.translation;
          q = q || l.rotation.coeffs() != r.rotation.coeffs();
          s = s || l.scale != r.scale;
        }
        if (t) {
          values.clear();
          for (int k = 0; k < frames; ++k) {
            const Eigen::Vector3f& v = sampled[static_cast<std::size_t>(k) * joints + j].translation;
            values.insert(values.end(), {v.x(), v.y(), v.z()});
          }
          channel(j, "translation", values, "VEC3");
        }
        if (q) {
          values.clear();
          Eigen::Quaternionf previous = r.rotation;
          for (int k = 0; k < frames; ++k) {
            Eigen::Quaternionf v = sampled[static_cast<std::size_t>(k) * joints + j].rotation;
            if (v.dot(previous) < 0.0f) v.coeffs() = -v.coeffs();  // the shorter way to the next key
            previous = v;
            values.insert(values.end(), {v.x(), v.y(), v.z(), v.w()});
          }
          channel(j, "rotation", values, "VEC4");
        }
        if (s) {
          values.clear();
          for (int k = 0; k < frames; ++k) {
            const Eigen::Vector3f& v = sampled[static_cast<std::size_t>(k) * joints + j].scale;
            values.insert(values.end(), {v.x(), v.y(), v.z()});
          }
          channel(j, "scale", values, "VEC3");
        }
      }
      channel_count = static_cast<int>(channels.size());
      // Per instance: the source's morph weights sampled at every frame (when they change), then
      // each corrective's (s_k at its frame, 0 elsewhere).
      const std::size_t all_weights = scene.rest_weights.size();
      for (std::size_t i = 0; i < scene.instances.size(); ++i) {
        const std::vector<int>& tf = target_frames[i];
        const std::size_t kept = morphs[i], width = kept + tf.size();
        const std::size_t off = static_cast<std::size_t>(scene.instances[i].weights_offset);
        bool varies = !tf.empty();
        for (int k = 1; k < frames && !varies; ++k)
          for (std::size_t t = 0; t < kept; ++t)
            varies = varies || sampled_weights[static_cast<std::size_t>(k) * all_weights + off + t] != sampled_weights[off + t];
        if (width == 0 || !varies) continue;
        values.assign(static_cast<std::size_t>(frames) * width, 0.0f);
        for (int k = 0; k < frames; ++k)
          for (std::size_t t = 0; t < kept; ++t)
            values[static_cast<std::size_t>(k) * width + t] = sampled_weights[static_cast<std::size_t>(k) * all_weights + off + t];
        for (std::size_t t = 0; t < tf.size(); ++t)
          values[static_cast<std::size_t>(tf[t]) * width + kept + t] = scales[i][static_cast<std::size_t>(tf[t])];
        channel(static_cast<std::size_t>(scene.instances[i].joint), "weights", values, "SCALAR");
      }
      if (!channels.empty())
        doc["animations"] = json::array({json{{"name", anim->name.empty() ? "baked" : anim->name},
                                              {"samplers", std::move(samplers)}, {"channels", std::move(channels)}}});
    }
  }
  if (mats.ok) {
    doc["materials"] = mats.materials;
    if (!mats.textures.empty()) doc["textures"] = mats.textures;
    if (!mats.samplers.empty()) doc["samplers"] = mats.samplers;
    if (!mats.images.empty()) doc["images"] = mats.images;
  }
  std::vector<std::string> required;
  if (sparse && target_count > 0) required.push_back("KHR_mesh_quantization");
  if (bin.meshopt_used()) required.push_back("EXT_meshopt_compression");
  DeclareExtensions(doc, mats.required, required);
  BakeSummary summary;
  summary.bytes = WriteBake(std::move(doc), bin, out);
  summary.frames = frames;
  summary.primitives = primitive_count;
  summary.duration_in_seconds = duration;
  summary.tolerance = tolerance;
  summary.deltas = deltas;
  summary.targets = target_count;
  summary.channels = channel_count;
  summary.morph_targets = morph_count;
  return summary;
}

}  // namespace exo::rig
