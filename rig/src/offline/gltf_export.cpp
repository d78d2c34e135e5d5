// Baking an animation into a glTF that needs no skinning (see exo/rig/offline/gltf_export.h).
// The JSON is written with nlohmann::json, the binary chunk by hand; materials, textures,
// samplers and images are copied from the source file.
#include "exo/rig/offline/gltf_export.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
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
  /// Appends a tightly packed bufferView (4-byte aligned) and returns its index.
  int View(const void* data, std::size_t bytes, int target) {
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
    const int view = View(xyz, n * 12, kArrayBuffer);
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

CopiedMaterials CopyMaterials(const std::filesystem::path& source, BinaryWriter& bin) {
  CopiedMaterials out;
  try {
    std::vector<std::string> warnings;
    gltf::Document doc = gltf::ReadDocument(source, true, &warnings);
    if (!doc.json.contains("materials")) return out;
    gltf::Decompress(doc, source.string());
    gltf::LoadImageBytes(doc, &warnings);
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
  const bool sparse = options.mode == BakeMode::kSparse;

  // Frames are streamed: each is posed, encoded into the binary chunk and dropped; only the base
  // (frame 0) and the current frame of every (instance, primitive) stay in memory.
  struct Baked {
    std::int32_t instance, primitive;
    core::Points3f base_positions, base_normals, positions, normals;  // frame 0, frame k
    json attributes, targets = json::array();
  };
  std::vector<Baked> baked;
  std::vector<std::size_t> first_of_instance;  // baked[first_of_instance[i]...] are instance i's
  for (std::size_t i = 0; i < scene.instances.size(); ++i) {
    first_of_instance.push_back(baked.size());
    for (std::size_t p = 0; p < scene.meshes[static_cast<std::size_t>(scene.instances[i].mesh)].primitives.size(); ++p)
      baked.push_back({static_cast<std::int32_t>(i), static_cast<std::int32_t>(p), {}, {}, {}, {}, json(), json::array()});
  }
  first_of_instance.push_back(baked.size());
  ScenePose pose;
  pose.Resize(scene);
  DeformScratch scratch;
  RigBaker rig_baker(options.rig, scene, anim, pose, character.file.string(), baked.size());
  if (options.rig)
    for (std::size_t b = 0; b < baked.size(); ++b) rig_baker.Check(b, baked[b].instance, baked[b].primitive);

  BinaryWriter bin;
  const CopiedMaterials mats = CopyMaterials(character.file, bin);
  // Per instance, the weight of target k at frame k (1, or kSparse's scale s_k).
  std::vector<std::vector<float>> scales(scene.instances.size(), std::vector<float>(static_cast<std::size_t>(frames), 1.0f));
  double tolerance = 0.0;
  std::size_t deltas = 0;
  std::vector<std::uint32_t> kept;
  std::vector<std::int16_t> quantised;
  std::vector<float> normal_values;
  std::vector<std::int16_t> normal_shorts;
  for (int k = 0; k < frames; ++k) {
    if (options.rig) {
      rig_baker.Frame(std::min(static_cast<double>(k) / options.fps, std::max(0.0, duration)), BakeFrameTime(k, duration, options.fps),
                      runner);
    } else {
      EvaluatePose(scene, anim, BakeFrameTime(k, duration, options.fps), pose);
    }
    for (std::size_t bi = 0; bi < baked.size(); ++bi) {
      Baked& b = baked[bi];
      const Primitive& prim = scene.meshes[static_cast<std::size_t>(scene.instances[static_cast<std::size_t>(b.instance)].mesh)]
                                  .primitives[static_cast<std::size_t>(b.primitive)];
      if (options.rig) rig_baker.Copy(bi, b.positions, b.normals);
      else DeformPrimitive(scene, pose, b.instance, b.primitive, options.skinning, b.positions, &b.normals, runner, &scratch);
      if (b.normals.rows() != b.positions.rows()) TriangleNormals(b.positions, prim.triangles, b.normals);
      if (k == 0) {
        UnitNormals(b.normals);
        b.base_positions = b.positions;
        b.base_normals = b.normals;
        const std::size_t n = static_cast<std::size_t>(prim.vertex_count());
        b.attributes = {{"POSITION", bin.Vec3(b.base_positions.data(), n, true)}, {"NORMAL", bin.Vec3(b.base_normals.data(), n, false)}};
        if (prim.texcoords.rows() == static_cast<Eigen::Index>(n) && n > 0)
          b.attributes["TEXCOORD_0"] = bin.Accessor({{"bufferView", bin.View(prim.texcoords.data(), n * 8, kArrayBuffer)},
                                                     {"componentType", kFloat}, {"count", n}, {"type", "VEC2"}});
      }
    }
    if (k == 0 && sparse) {
      tolerance = options.tolerance;
      if (tolerance < 0) {
        Eigen::RowVector3f lo = Eigen::RowVector3f::Constant(INFINITY), hi = -lo;
        for (const Baked& b : baked)
          if (b.base_positions.rows() > 0) {
            lo = lo.cwiseMin(b.base_positions.colwise().minCoeff());
            hi = hi.cwiseMax(b.base_positions.colwise().maxCoeff());
          }
        tolerance = lo.x() <= hi.x() ? 1e-4 * static_cast<double>((hi - lo).norm()) : 0.0;
      }
    }
    if (frames > 1) {
      for (std::size_t i = 0; i < scene.instances.size(); ++i) {
        // kSparse: the instance's scale, the largest delta component of a kept vertex.
        // kSparse: the instance's scale s, the largest delta component of a kept vertex, raised to
        // the largest normal delta component when that keeps the rounding within the tolerance
        // (normals then quantised too, else stored as floats).
        float s = 0.0f, sn = 0.0f;
        if (sparse)
          for (std::size_t bi = first_of_instance[i]; bi < first_of_instance[i + 1]; ++bi) {
            const Baked& b = baked[bi];
            for (Eigen::Index v = 0; v < b.positions.rows(); ++v) {
              const Eigen::RowVector3f d = b.positions.row(v) - b.base_positions.row(v);
              if (!(static_cast<double>(d.norm()) > tolerance)) continue;
              s = std::max(s, d.cwiseAbs().maxCoeff());
              sn = std::max(sn, (b.normals.row(v) - b.base_normals.row(v)).cwiseAbs().maxCoeff());
            }
          }
        const double rounding = std::sqrt(3.0) / 65534.0;
        const bool quantise_normals = sparse && s > 0.0f && std::max(s, sn) * rounding <= std::max(tolerance, s * rounding);
        if (quantise_normals) s = std::max(s, sn);
        if (sparse) scales[i][static_cast<std::size_t>(k)] = s > 0.0f ? s : 1.0f;
        for (std::size_t bi = first_of_instance[i]; bi < first_of_instance[i + 1]; ++bi) {
          Baked& b = baked[bi];
          const std::size_t n = static_cast<std::size_t>(b.positions.rows());
          if (!sparse) {
            b.positions -= b.base_positions;
            b.normals -= b.base_normals;
            b.targets.push_back({{"POSITION", bin.Vec3(b.positions.data(), n, true)}, {"NORMAL", bin.Vec3(b.normals.data(), n, false)}});
            deltas += n;
            continue;
          }
          kept.clear();
          quantised.clear();
          normal_values.clear();
          normal_shorts.clear();
          int lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
          for (std::size_t v = 0; v < n; ++v) {
            const Eigen::Index r = static_cast<Eigen::Index>(v);
            const Eigen::RowVector3f d = b.positions.row(r) - b.base_positions.row(r);
            if (!(static_cast<double>(d.norm()) > tolerance)) continue;
            kept.push_back(static_cast<std::uint32_t>(v));
            const Eigen::RowVector3f dn = (b.normals.row(r) - b.base_normals.row(r)) / s;
            for (int c = 0; c < 3; ++c) {
              const int q = static_cast<int>(std::lround(std::clamp(d[c] / s, -1.0f, 1.0f) * 32767.0f));
              quantised.push_back(static_cast<std::int16_t>(q));
              if (quantise_normals)
                normal_shorts.push_back(static_cast<std::int16_t>(std::lround(std::clamp(dn[c], -1.0f, 1.0f) * 32767.0f)));
              else
                normal_values.push_back(dn[c]);
              lo[c] = std::min(lo[c], q);
              hi[c] = std::max(hi[c], q);
            }
          }
          if (kept.size() == n)  // no vertex keeps the implicit zero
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
          if (!kept.empty()) {
            int indices = 0, type = kUnsignedInt;
            if (n <= 65536) {
              std::vector<std::uint16_t> small(kept.begin(), kept.end());
              indices = bin.View(small.data(), small.size() * 2, 0);
              type = kUnsignedShort;
            } else {
              indices = bin.View(kept.data(), kept.size() * 4, 0);
            }
            const json idx = {{"bufferView", indices}, {"componentType", type}};
            position["sparse"] = {{"count", kept.size()}, {"indices", idx},
                                  {"values", {{"bufferView", bin.View(quantised.data(), quantised.size() * 2, 0)}}}};
            normal["sparse"] = {{"count", kept.size()}, {"indices", idx},
                                {"values", {{"bufferView", quantise_normals ? bin.View(normal_shorts.data(), normal_shorts.size() * 2, 0)
                                                                        : bin.View(normal_values.data(), normal_values.size() * 4, 0)}}}};
            deltas += kept.size();
          }
          b.targets.push_back({{"POSITION", bin.Accessor(std::move(position))}, {"NORMAL", bin.Accessor(std::move(normal))}});
        }
      }
    }
    if (options.progress) options.progress(k + 1, frames);
  }
  for (Baked& b : baked) {  // only the JSON is needed from here on
    b.base_positions = b.positions = b.base_normals = b.normals = core::Points3f();
  }

  json meshes = json::array(), nodes = json::array();
  // Times, shared by every channel, and the STEP weights (row k = s_k e_k): one accessor shared
  // by every channel when the weights are all 1, else one per instance.
  int times_acc = -1;
  std::vector<int> weights_acc(scene.instances.size(), -1);
  if (frames > 1) {
    std::vector<float> t(static_cast<std::size_t>(frames));
    for (int k = 0; k < frames; ++k) t[static_cast<std::size_t>(k)] = BakeFrameTime(k, duration, options.fps);
    times_acc = bin.Accessor({{"bufferView", bin.View(t.data(), t.size() * 4, 0)}, {"componentType", kFloat},
                              {"count", frames}, {"type", "SCALAR"}, {"min", {t.front()}}, {"max", {t.back()}}});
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
  int primitive_count = 0;
  for (std::size_t i = 0; i < scene.instances.size(); ++i) {
    const MeshInstance& inst = scene.instances[i];
    const SceneMesh& sm = scene.meshes[static_cast<std::size_t>(inst.mesh)];
    json prims = json::array();
    for (std::size_t p = 0; p < sm.primitives.size(); ++p, ++b) {
      const Primitive& prim = sm.primitives[p];
      Baked& bk = baked[b];
      json jp = {{"attributes", std::move(bk.attributes)}, {"mode", 4}};
      if (!prim.triangles.empty())
        jp["indices"] = bin.Accessor({{"bufferView", bin.View(prim.triangles.data(), prim.triangles.size() * 4, kElementArrayBuffer)},
                                      {"componentType", kUnsignedInt}, {"count", prim.triangles.size()}, {"type", "SCALAR"}});
      if (mats.ok && prim.material >= 0) jp["material"] = prim.material;
      if (frames > 1) jp["targets"] = std::move(bk.targets);
      prims.push_back(std::move(jp));
      ++primitive_count;
    }
    json mesh = {{"name", inst.name}, {"primitives", prims}};
    if (frames > 1) mesh["weights"] = std::vector<float>(static_cast<std::size_t>(frames), 0.0f);
    meshes.push_back(std::move(mesh));
    nodes.push_back({{"name", inst.name}, {"mesh", static_cast<int>(i)}});
  }
  json doc = {{"asset", {{"version", "2.0"}, {"generator", "exoskin exo bake"}}}, {"scene", 0}};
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
  if (mats.ok) {
    doc["materials"] = mats.materials;
    if (!mats.textures.empty()) doc["textures"] = mats.textures;
    if (!mats.samplers.empty()) doc["samplers"] = mats.samplers;
    if (!mats.images.empty()) doc["images"] = mats.images;
  }
  std::vector<std::string> required;
  if (sparse && frames > 1) required.push_back("KHR_mesh_quantization");
  DeclareExtensions(doc, mats.required, required);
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
  BakeSummary summary;
  summary.frames = frames;
  summary.primitives = primitive_count;
  summary.duration_in_seconds = duration;
  summary.bytes = bytes;
  summary.tolerance = tolerance;
  summary.deltas = deltas;
  return summary;
}

}  // namespace exo::rig
