// Reading glTF through tinygltf with every index and byte range checked.
#include "gltf_model.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/spec_node.h"

namespace exo::rig::gltf {
namespace {

bool KeepImageBytes(tinygltf::Image* image, const int, std::string*, std::string*, int, int,
                    const unsigned char* bytes, int size, void* keep) {
  image->as_is = true;
  if (keep && bytes && size > 0) image->image.assign(bytes, bytes + size);
  return true;
}

int ComponentSize(int type) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
  }
}

int ComponentCount(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    case TINYGLTF_TYPE_MAT2: return 4;
    case TINYGLTF_TYPE_MAT3: return 9;
    case TINYGLTF_TYPE_MAT4: return 16;
    default: return 0;
  }
}

const char* TypeName(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return "SCALAR";
    case TINYGLTF_TYPE_VEC2: return "VEC2";
    case TINYGLTF_TYPE_VEC3: return "VEC3";
    case TINYGLTF_TYPE_VEC4: return "VEC4";
    case TINYGLTF_TYPE_MAT2: return "MAT2";
    case TINYGLTF_TYPE_MAT3: return "MAT3";
    case TINYGLTF_TYPE_MAT4: return "MAT4";
    default: return "?";
  }
}

float ReadComponent(const unsigned char* p, int type, bool normalized) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
      float f;
      std::memcpy(&f, p, 4);
      return f;
    }
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      const auto v = static_cast<std::int8_t>(*p);
      return normalized ? std::max(static_cast<float>(v) / 127.0f, -1.0f) : static_cast<float>(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      return normalized ? static_cast<float>(*p) / 255.0f : static_cast<float>(*p);
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      std::int16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? std::max(static_cast<float>(v) / 32767.0f, -1.0f) : static_cast<float>(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      std::uint16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? static_cast<float>(v) / 65535.0f : static_cast<float>(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      std::uint32_t v;
      std::memcpy(&v, p, 4);
      return static_cast<float>(v);
    }
    case TINYGLTF_COMPONENT_TYPE_INT: {
      std::int32_t v;
      std::memcpy(&v, p, 4);
      return static_cast<float>(v);
    }
    default: return 0.0f;
  }
}

std::uint32_t ReadUint(const unsigned char* p, int type) {
  switch (type) {
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return *p;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      std::uint16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    default: {
      std::uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
  }
}

// Checks the JSON before tinygltf sees it, for errors that name the place: syntax errors with
// line:column, and external buffers that are missing or shorter than their byteLength.
void PrecheckJson(std::string_view text, const std::filesystem::path& file, const std::filesystem::path& shown) {
  const core::SpecNode root = core::ParseSpecText(text, shown);
  const nlohmann::json& doc = root.json();
  if (!doc.is_object()) throw core::InputError(shown.string() + ": the glTF JSON must be an object");
  const auto it = doc.find("buffers");
  if (it == doc.end() || !it->is_array()) return;
  for (std::size_t i = 0; i < it->size(); ++i) {
    const nlohmann::json& b = (*it)[i];
    if (!b.is_object() || !b.contains("uri") || !b["uri"].is_string()) continue;
    const std::string uri = b["uri"].get<std::string>();
    if (uri.rfind("data:", 0) == 0) continue;
    const std::string where = shown.string() + ": buffers[" + std::to_string(i) + "]";
    std::error_code ec;
    const std::filesystem::path path = file.parent_path() / uri;
    const auto size = std::filesystem::file_size(path, ec);
    if (ec) throw core::InputError(where + ": cannot open \"" + uri + "\"");
    if (b.contains("byteLength") && b["byteLength"].is_number_unsigned() && b["byteLength"].get<std::uint64_t>() > size)
      throw core::InputError(where + ": \"" + uri + "\" has " + std::to_string(size) + " bytes, byteLength is " +
                             std::to_string(b["byteLength"].get<std::uint64_t>()) + " (truncated)");
  }
}

}  // namespace

tinygltf::Model ReadModel(const std::filesystem::path& file, bool keep_image_bytes,
                          std::vector<std::string>* warnings) {
  const std::string bytes = core::ReadFile(file);
  if (bytes.size() > std::numeric_limits<unsigned int>::max() / 2)
    throw core::InputError(file.string() + ": file too large");
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(KeepImageBytes, keep_image_bytes ? &loader : nullptr);
  tinygltf::Model model;
  std::string err, warn;
  const std::string base = file.parent_path().string();
  const bool binary = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  if (binary) {
    // Name what is cut short before tinygltf's generic "Invalid glTF binary".
    auto u32 = [&](std::size_t at) {
      std::uint32_t v = 0;
      std::memcpy(&v, bytes.data() + at, 4);
      return v;
    };
    const std::string f = file.string();
    if (bytes.size() < 20) throw core::InputError(f + ": GLB header: truncated (" + std::to_string(bytes.size()) + " bytes)");
    if (u32(8) > bytes.size())
      throw core::InputError(f + ": GLB header: length " + std::to_string(u32(8)) + " but the file has " +
                             std::to_string(bytes.size()) + " bytes (truncated)");
    if (static_cast<std::uint64_t>(u32(12)) + 20 > bytes.size())
      throw core::InputError(f + ": GLB chunk 0 (JSON): " + std::to_string(u32(12)) + " bytes do not fit in the file (truncated)");
    PrecheckJson(std::string_view(bytes).substr(20, u32(12)), file, f + " (JSON chunk)");
  } else {
    PrecheckJson(bytes, file, file);
  }
  bool ok;
  if (binary) {
    ok = loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                     static_cast<unsigned int>(bytes.size()), base);
  } else {
    ok = loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(), static_cast<unsigned int>(bytes.size()), base);
  }
  auto clean = [](std::string s) {
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    for (char& c : s)
      if (c == '\n') c = ';';
    return s;
  };
  if (!ok || !err.empty())
    throw core::InputError(file.string() + ": " + (err.empty() ? std::string("cannot parse glTF") : clean(err)));
  if (warnings && !warn.empty()) warnings->push_back(clean(warn));
  return model;
}

void AccessorReader::Fail(const std::string& where, const std::string& message) const {
  throw core::InputError(file_ + ": " + where + ": " + message);
}

const tinygltf::Accessor& AccessorReader::Get(int accessor, const std::string& where) const {
  if (accessor < 0 || static_cast<std::size_t>(accessor) >= model_.accessors.size())
    Fail(where, "accessor " + std::to_string(accessor) + " does not exist");
  return model_.accessors[static_cast<std::size_t>(accessor)];
}

std::size_t AccessorReader::Count(int accessor, const std::string& where) const {
  return Get(accessor, where).count;
}

template <class Fn>
void AccessorReader::ForEachElement(int index, const std::string& where, Fn&& fn) const {
  const tinygltf::Accessor& a = Get(index, where);
  const std::string self = "accessors[" + std::to_string(index) + "]";
  const int csize = ComponentSize(a.componentType), ncomp = ComponentCount(a.type);
  if (csize == 0) Fail(self, "componentType " + std::to_string(a.componentType) + " is not valid");
  if (ncomp == 0) Fail(self, "type is not valid");
  // 2^24 elements (16 M vertices or keys) is far beyond any character; larger counts are treated as
  // corrupt rather than risk allocating gigabytes of zeros for an accessor without a bufferView.
  if (a.count > (1u << 24)) Fail(self, "count " + std::to_string(a.count) + " is too large");
  const std::uint64_t elem = static_cast<std::uint64_t>(csize) * static_cast<std::uint64_t>(ncomp);
  auto view_bytes = [&](int view, std::uint64_t offset, std::uint64_t stride, std::uint64_t esize, std::uint64_t count,
                        const std::string& who) -> const unsigned char* {
    if (view < 0 || static_cast<std::size_t>(view) >= model_.bufferViews.size())
      Fail(who, "bufferView " + std::to_string(view) + " does not exist");
    const tinygltf::BufferView& bv = model_.bufferViews[static_cast<std::size_t>(view)];
    const std::string vname = "bufferViews[" + std::to_string(view) + "]";
    if (bv.buffer < 0 || static_cast<std::size_t>(bv.buffer) >= model_.buffers.size())
      Fail(vname, "buffer " + std::to_string(bv.buffer) + " does not exist");
    const auto& data = model_.buffers[static_cast<std::size_t>(bv.buffer)].data;
    if (static_cast<std::uint64_t>(bv.byteOffset) + bv.byteLength > data.size())
      Fail(vname, "bytes [" + std::to_string(bv.byteOffset) + ", " + std::to_string(bv.byteOffset + bv.byteLength) +
                      ") lie outside buffers[" + std::to_string(bv.buffer) + "] (" + std::to_string(data.size()) +
                      " bytes)");
    if (count > 0 && offset + stride * (count - 1) + esize > bv.byteLength)
      Fail(who, std::to_string(count) + " elements from byte " + std::to_string(offset) + " lie outside " + vname +
                    " (" + std::to_string(bv.byteLength) + " bytes)");
    return data.data() + bv.byteOffset;
  };
  if (a.bufferView >= 0) {
    const std::uint64_t stride =
        static_cast<std::size_t>(a.bufferView) < model_.bufferViews.size() &&
                model_.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride > 0
            ? model_.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride
            : elem;
    const unsigned char* base = view_bytes(a.bufferView, a.byteOffset, stride, elem, a.count, self);
    for (std::size_t i = 0; i < a.count; ++i) fn(i, base + a.byteOffset + stride * i, a.componentType, false);
  } else {
    for (std::size_t i = 0; i < a.count; ++i) fn(i, nullptr, a.componentType, false);
  }
  if (a.sparse.isSparse) {
    const std::string sname = self + ".sparse";
    if (a.sparse.count < 0 || static_cast<std::size_t>(a.sparse.count) > a.count)
      Fail(sname, "count " + std::to_string(a.sparse.count) + " exceeds the accessor's " + std::to_string(a.count));
    const int itype = a.sparse.indices.componentType;
    if (itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        itype != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
      Fail(sname + ".indices", "componentType must be an unsigned integer type");
    const std::uint64_t n = static_cast<std::uint64_t>(a.sparse.count);
    const std::uint64_t isz = static_cast<std::uint64_t>(ComponentSize(itype));
    if (a.sparse.indices.byteOffset < 0 || a.sparse.values.byteOffset < 0) Fail(sname, "negative byteOffset");
    const unsigned char* ib = view_bytes(a.sparse.indices.bufferView, static_cast<std::uint64_t>(a.sparse.indices.byteOffset),
                                         isz, isz, n, sname + ".indices");
    const unsigned char* vb = view_bytes(a.sparse.values.bufferView, static_cast<std::uint64_t>(a.sparse.values.byteOffset),
                                         elem, elem, n, sname + ".values");
    for (std::uint64_t s = 0; s < n; ++s) {
      const std::uint32_t at = ReadUint(ib + a.sparse.indices.byteOffset + isz * s, itype);
      if (at >= a.count) Fail(sname + ".indices", "index " + std::to_string(at) + " out of range (" + std::to_string(a.count) + " elements)");
      fn(at, vb + a.sparse.values.byteOffset + elem * s, a.componentType, true);
    }
  }
}

Floats AccessorReader::ReadFloats(int index, const std::string& where, std::initializer_list<int> types) const {
  const tinygltf::Accessor& a = Get(index, where);
  if (types.size() > 0 && std::find(types.begin(), types.end(), a.type) == types.end()) {
    std::string list;
    for (int t : types) list += std::string(list.empty() ? "" : " or ") + TypeName(t);
    Fail(where, "accessor " + std::to_string(index) + " is " + TypeName(a.type) + ", expected " + list);
  }
  Floats out;
  out.components = ComponentCount(a.type);
  out.count = a.count;
  const int csize = ComponentSize(a.componentType);
  const std::size_t nc = static_cast<std::size_t>(out.components);
  ForEachElement(index, where, [&](std::size_t i, const unsigned char* p, int ctype, bool) {
    if (out.values.empty()) out.values.assign(out.count * nc, 0.0f);
    if (!p) return;
    for (std::size_t c = 0; c < nc; ++c)
      out.values[i * nc + c] = ReadComponent(p + c * static_cast<std::size_t>(csize), ctype, a.normalized);
  });
  if (out.values.empty()) out.values.assign(out.count * nc, 0.0f);
  return out;
}

std::vector<std::uint32_t> AccessorReader::ReadUints(int index, const std::string& where,
                                                     std::initializer_list<int> types, int* components) const {
  const tinygltf::Accessor& a = Get(index, where);
  if (types.size() > 0 && std::find(types.begin(), types.end(), a.type) == types.end())
    Fail(where, "accessor " + std::to_string(index) + " is " + TypeName(a.type) + ", expected another type");
  if (a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
      a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
      a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
    Fail(where, "accessor " + std::to_string(index) + " must have an unsigned integer componentType");
  const std::size_t nc = static_cast<std::size_t>(ComponentCount(a.type));
  if (components) *components = static_cast<int>(nc);
  const std::size_t csize = static_cast<std::size_t>(ComponentSize(a.componentType));
  std::vector<std::uint32_t> out(a.count * nc, 0u);
  ForEachElement(index, where, [&](std::size_t i, const unsigned char* p, int ctype, bool) {
    if (!p) return;
    for (std::size_t c = 0; c < nc; ++c) out[i * nc + c] = ReadUint(p + c * csize, ctype);
  });
  return out;
}

}  // namespace exo::rig::gltf
