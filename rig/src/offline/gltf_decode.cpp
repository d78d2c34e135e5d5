// Required extensions, and decoding compressed glTF data: EXT_meshopt_compression bufferViews
// (meshoptimizer) and KHR_draco_mesh_compression primitives (Draco). Both libraries stay in this
// file.
#include <draco/compression/decode.h>
#include <meshoptimizer.h>

#include <cstring>
#include <set>

#include "exo/core/offline/error.h"
#include "exo/core/offline/spec_node.h"
#include "gltf_model.h"

namespace exo::rig::gltf {
namespace {

using core::SpecNode;

// Extensions that only concern appearance (or the scene around the character): the rig's
// geometry and animation are right without them, so a file that requires them still loads.
bool AppearanceOnly(const std::string& e) {
  return e.rfind("KHR_materials_", 0) == 0 || e == "KHR_texture_transform" || e == "KHR_texture_basisu" ||
         e == "EXT_texture_webp" || e == "EXT_texture_avif" || e == "KHR_lights_punctual";
}

[[noreturn]] void Fail(const std::string& file, const std::string& where, const std::string& message) {
  throw core::InputError(Printable(file + ": " + where + ": " + message));
}

std::uint64_t Unsigned(const SpecNode& obj, std::string_view key, std::uint64_t fallback, bool required) {
  auto n = required ? std::optional<SpecNode>(obj[key]) : obj.Find(key);
  if (!n) return fallback;
  const long long v = n->Integer();
  if (v < 0) n->Fail("expected a non-negative integer");
  return static_cast<std::uint64_t>(v);
}

// The bytes of a buffer range, checked.
const unsigned char* Range(const Document& doc, const std::string& file, const std::string& where, int buffer,
                           std::uint64_t offset, std::uint64_t length) {
  if (buffer < 0 || static_cast<std::size_t>(buffer) >= doc.buffers.size())
    Fail(file, where, "buffer " + std::to_string(buffer) + " does not exist");
  const Buffer& b = doc.buffers[static_cast<std::size_t>(buffer)];
  if (!b.has_data) Fail(file, where, "buffers[" + std::to_string(buffer) + "] has no data");
  if (offset + length > b.data.size())
    Fail(file, where, "bytes [" + std::to_string(offset) + ", " + std::to_string(offset + length) + ") lie outside buffers[" +
                          std::to_string(buffer) + "] (" + std::to_string(b.data.size()) + " bytes)");
  return b.data.data() + offset;
}

void DecodeMeshopt(Document& doc, const std::string& file, const SpecNode& root) {
  auto views = root.Find("bufferViews");
  if (!views) return;
  for (std::size_t i = 0; i < views->ArraySize(); ++i) {
    auto ext = views->At(i).Find("extensions");
    if (!ext) continue;
    auto mo = ext->Find("EXT_meshopt_compression");
    if (!mo) continue;
    mo->ExpectObject();
    const std::string where = mo->path();
    const int buffer = static_cast<int>(Unsigned(*mo, "buffer", 0, true));
    const std::uint64_t offset = Unsigned(*mo, "byteOffset", 0, false), length = Unsigned(*mo, "byteLength", 0, true);
    const std::uint64_t stride = Unsigned(*mo, "byteStride", 0, true), count = Unsigned(*mo, "count", 0, true);
    const std::string mode = (*mo)["mode"].Choice({"ATTRIBUTES", "TRIANGLES", "INDICES"});
    const std::string filter = mo->Choice("filter", {"NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL"}, "NONE");
    BufferView& view = doc.bufferViews[i];
    if (stride * count != view.byteLength)
      Fail(file, where, "byteStride " + std::to_string(stride) + " × count " + std::to_string(count) +
                            " is not the bufferView's byteLength " + std::to_string(view.byteLength));
    if (view.byteStride != 0 && static_cast<std::uint64_t>(view.byteStride) != stride)
      Fail(file, where + ".byteStride", std::to_string(stride) + " differs from the bufferView's byteStride " +
                                            std::to_string(view.byteStride));
    if (mode == "ATTRIBUTES" && (stride % 4 != 0 || stride == 0 || stride > 256))
      Fail(file, where + ".byteStride", std::to_string(stride) + " must be a multiple of 4 up to 256 in ATTRIBUTES mode");
    if (mode != "ATTRIBUTES" && stride != 2 && stride != 4)
      Fail(file, where + ".byteStride", std::to_string(stride) + " must be 2 or 4 in " + mode + " mode");
    if (mode == "TRIANGLES" && count % 3 != 0) Fail(file, where + ".count", "must be a multiple of 3 in TRIANGLES mode");
    if (mode != "ATTRIBUTES" && filter != "NONE") Fail(file, where + ".filter", "must be NONE in " + mode + " mode");
    if ((filter == "OCTAHEDRAL" && stride != 4 && stride != 8) || (filter == "QUATERNION" && stride != 8))
      Fail(file, where + ".filter", filter + " does not take byteStride " + std::to_string(stride));
    if (view.byteLength > (std::uint64_t(1) << 31)) Fail(file, where, "the decoded bufferView is too large");
    const unsigned char* src = Range(doc, file, where, buffer, offset, length);
    Buffer out;
    out.data.resize(view.byteLength);
    int rc = 0;
    if (mode == "ATTRIBUTES") rc = meshopt_decodeVertexBuffer(out.data.data(), count, stride, src, length);
    else if (mode == "TRIANGLES") rc = meshopt_decodeIndexBuffer(out.data.data(), count, stride, src, length);
    else rc = meshopt_decodeIndexSequence(out.data.data(), count, stride, src, length);
    if (rc != 0) Fail(file, where, "the compressed data is corrupt (meshopt error " + std::to_string(rc) + ")");
    if (filter == "OCTAHEDRAL") meshopt_decodeFilterOct(out.data.data(), count, stride);
    if (filter == "QUATERNION") meshopt_decodeFilterQuat(out.data.data(), count, stride);
    if (filter == "EXPONENTIAL") meshopt_decodeFilterExp(out.data.data(), count, stride);
    view.buffer = static_cast<int>(doc.buffers.size());
    view.byteOffset = 0;
    doc.buffers.push_back(std::move(out));
  }
}

template <class T>
void Put(std::vector<unsigned char>& out, std::size_t at, T v) {
  std::memcpy(out.data() + at, &v, sizeof(T));
}

// Points an accessor at freshly written bytes (its own buffer and bufferView).
void Rebind(Document& doc, int accessor, std::vector<unsigned char> bytes) {
  BufferView v;
  v.buffer = static_cast<int>(doc.buffers.size());
  v.byteLength = bytes.size();
  Buffer b;
  b.data = std::move(bytes);
  doc.buffers.push_back(std::move(b));
  doc.bufferViews.push_back(v);
  Accessor& a = doc.accessors[static_cast<std::size_t>(accessor)];
  a.bufferView = static_cast<int>(doc.bufferViews.size()) - 1;
  a.byteOffset = 0;
  a.sparse.reset();
}

void DecodeDraco(Document& doc, const std::string& file, const SpecNode& root) {
  auto meshes = root.Find("meshes");
  if (!meshes) return;
  std::set<int> rebound;
  for (std::size_t mi = 0; mi < meshes->ArraySize(); ++mi) {
    const SpecNode prims = meshes->At(mi)["primitives"];
    for (std::size_t pi = 0; pi < prims.ArraySize(); ++pi) {
      auto ext = prims.At(pi).Find("extensions");
      if (!ext) continue;
      auto dr = ext->Find("KHR_draco_mesh_compression");
      if (!dr) continue;
      dr->ExpectObject();
      const std::string where = dr->path();
      Primitive& prim = doc.meshes[mi].primitives[pi];
      if (prim.mode != 4)
        Fail(file, where, "only TRIANGLES primitives are read from Draco data (mode is " + std::to_string(prim.mode) + ")");
      const int view = static_cast<int>(Unsigned(*dr, "bufferView", 0, true));
      if (view >= static_cast<int>(doc.bufferViews.size()))
        Fail(file, where + ".bufferView", "bufferView " + std::to_string(view) + " does not exist");
      const BufferView& bv = doc.bufferViews[static_cast<std::size_t>(view)];
      const unsigned char* bytes = Range(doc, file, "bufferViews[" + std::to_string(view) + "]", bv.buffer, bv.byteOffset, bv.byteLength);
      draco::DecoderBuffer buffer;
      buffer.Init(reinterpret_cast<const char*>(bytes), bv.byteLength);
      draco::Decoder decoder;
      auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
      if (!decoded.ok()) Fail(file, where, "cannot decode the Draco data (" + decoded.status().error_msg_string() + ")");
      const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
      const std::uint64_t points = mesh->num_points();
      auto claim = [&](int accessor, const std::string& what) -> Accessor& {
        if (accessor < 0 || accessor >= static_cast<int>(doc.accessors.size()))
          Fail(file, what, "accessor " + std::to_string(accessor) + " does not exist");
        if (!rebound.insert(accessor).second)
          Fail(file, what, "accessor " + std::to_string(accessor) + " is used by two Draco-compressed primitives");
        return doc.accessors[static_cast<std::size_t>(accessor)];
      };
      const SpecNode attrs = (*dr)["attributes"];
      attrs.ExpectObject();
      for (auto it = attrs.json().begin(); it != attrs.json().end(); ++it) {
        const std::string name = it.key(), aw = attrs.path() + "." + name;
        const long long id = attrs[name].Integer();
        const auto found = prim.attributes.find(name);
        if (found == prim.attributes.end())
          Fail(file, aw, "the primitive has no " + name + " attribute");
        const draco::PointAttribute* pa = id >= 0 && id <= 0xffffffffll ? mesh->GetAttributeByUniqueId(static_cast<std::uint32_t>(id)) : nullptr;
        if (!pa) Fail(file, aw, "the Draco data has no attribute with id " + std::to_string(id));
        const std::string ap = "meshes[" + std::to_string(mi) + "].primitives[" + std::to_string(pi) + "].attributes." + name;
        Accessor& a = claim(found->second, ap);
        if (a.count != points)
          Fail(file, "accessors[" + std::to_string(found->second) + "]",
               "count " + std::to_string(a.count) + " but the Draco data of " + ap + " has " + std::to_string(points) + " points");
        const int nc = ComponentCount(a.type), cs = ComponentSize(a.componentType);
        std::vector<unsigned char> out(points * static_cast<std::size_t>(nc * cs));
        bool ok = true;
        for (std::uint32_t p = 0; ok && p < points; ++p) {
          const draco::AttributeValueIndex v = pa->mapped_index(draco::PointIndex(p));
          const std::size_t at = static_cast<std::size_t>(p) * static_cast<std::size_t>(nc * cs);
          auto convert = [&](auto tag) {
            using T = decltype(tag);
            T tmp[16] = {};
            ok = pa->ConvertValue<T>(v, static_cast<std::int8_t>(nc), tmp);
            for (int c = 0; c < nc; ++c) Put(out, at + static_cast<std::size_t>(c * cs), tmp[c]);
          };
          switch (a.componentType) {
            case kFloat: convert(float()); break;
            case kByte: convert(std::int8_t()); break;
            case kUnsignedByte: convert(std::uint8_t()); break;
            case kShort: convert(std::int16_t()); break;
            case kUnsignedShort: convert(std::uint16_t()); break;
            default: convert(std::uint32_t()); break;
          }
        }
        if (!ok) Fail(file, aw, "the Draco values do not convert to the accessor's componentType");
        Rebind(doc, found->second, std::move(out));
      }
      if (prim.indices >= 0) {
        const std::string iw = "meshes[" + std::to_string(mi) + "].primitives[" + std::to_string(pi) + "].indices";
        Accessor& a = claim(prim.indices, iw);
        const std::uint64_t n = static_cast<std::uint64_t>(mesh->num_faces()) * 3;
        if (a.count != n)
          Fail(file, "accessors[" + std::to_string(prim.indices) + "]",
               "count " + std::to_string(a.count) + " but the Draco data of " + iw + " has " + std::to_string(n) + " indices");
        const int cs = ComponentSize(a.componentType);
        if (a.componentType != kUnsignedByte && a.componentType != kUnsignedShort && a.componentType != kUnsignedInt)
          Fail(file, "accessors[" + std::to_string(prim.indices) + "].componentType", "must be an unsigned integer type");
        const std::uint64_t limit = cs == 1 ? 0xff : cs == 2 ? 0xffff : 0xffffffffull;
        std::vector<unsigned char> out(n * static_cast<std::size_t>(cs));
        for (draco::FaceIndex f(0); f < mesh->num_faces(); ++f)
          for (int c = 0; c < 3; ++c) {
            const std::uint32_t v = mesh->face(f)[c].value();
            if (v > limit || v >= points) Fail(file, iw, "the Draco data has index " + std::to_string(v) + " out of range");
            const std::size_t at = (static_cast<std::size_t>(f.value()) * 3 + static_cast<std::size_t>(c)) * static_cast<std::size_t>(cs);
            if (cs == 1) Put(out, at, static_cast<std::uint8_t>(v));
            else if (cs == 2) Put(out, at, static_cast<std::uint16_t>(v));
            else Put(out, at, v);
          }
        Rebind(doc, prim.indices, std::move(out));
      }
    }
  }
}

}  // namespace

void CheckRequiredExtensions(const Document& doc, const std::string& file) {
  for (std::size_t i = 0; i < doc.extensionsRequired.size(); ++i) {
    const std::string& e = doc.extensionsRequired[i];
    if (e == "KHR_draco_mesh_compression" || e == "EXT_meshopt_compression" || e == "KHR_mesh_quantization" ||
        AppearanceOnly(e))
      continue;
    Fail(file, "extensionsRequired[" + std::to_string(i) + "]", e + " is not supported");
  }
}

void Decompress(Document& doc, const std::string& file) {
  const SpecNode root(doc.json, file);
  try {
    DecodeMeshopt(doc, file, root);
    DecodeDraco(doc, file, root);
  } catch (const core::InputError& e) {
    throw core::InputError(Printable(e.what()));
  }
}

}  // namespace exo::rig::gltf
