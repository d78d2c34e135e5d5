// tools/gen/gltf_writer.h — a small glTF 2.0 writer: a JSON document and one binary buffer, saved
// as .glb (JSON and BIN chunks) or as .gltf with the buffer embedded as a base64 data URI. The
// bytes depend only on what was added (nlohmann::json keeps object keys sorted), so a recipe that
// computes the same floats writes the same file. Used by exo-gen-assets for the bundled
// characters of assets/gltf/ and by the tests (tests/gltf_builder.h) for the files they make.
#pragma once

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

namespace exo::gen {

constexpr int kGlByte = 5120, kGlUnsignedByte = 5121, kGlShort = 5122, kGlUnsignedShort = 5123,
              kGlUnsignedInt = 5125, kGlFloat = 5126;
constexpr int kGlArrayBuffer = 34962, kGlElementArrayBuffer = 34963;

class GltfWriter {
 public:
  explicit GltfWriter(const std::string& generator) : doc{{"asset", {{"version", "2.0"}, {"generator", generator}}}} {}

  nlohmann::json doc;

  /// A bufferView over `bytes` (4-byte aligned). `stride`: its element size when it holds vertex
  /// attributes (written as byteStride when padded), `indices`: triangle indices.
  int View(const void* data, std::size_t bytes, int element_size, bool vertex = false, bool indices = false,
           int stride = 0) {
    while (bin_.size() % 4) bin_.push_back(0);
    nlohmann::json v = {{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes}};
    if (stride) v["byteStride"] = stride;
    if (vertex) v["target"] = kGlArrayBuffer;
    if (indices) v["target"] = kGlElementArrayBuffer;
    const auto* p = static_cast<const unsigned char*>(data);
    bin_.insert(bin_.end(), p, p + bytes);
    doc["bufferViews"].push_back(v);
    views_.push_back({bin_.size() - bytes, bytes, stride ? stride : element_size, indices});
    return static_cast<int>(doc["bufferViews"].size()) - 1;
  }

  /// An accessor over `count` elements of `components` values of `component_type`, packed (or
  /// padded to 4-byte vertex elements when `vertex`). `bounds`: min and max (POSITION needs them).
  template <class T>
  int Accessor(const std::vector<T>& values, int component_type, const char* type, int components, bool vertex,
               bool normalized = false, bool bounds = false, bool indices = false) {
    const std::size_t count = values.size() / static_cast<std::size_t>(components);
    const int esize = static_cast<int>(sizeof(T)) * components;
    const int stride = vertex && esize % 4 ? (esize + 3) / 4 * 4 : 0;
    int view;
    if (stride) {
      std::vector<unsigned char> padded(count * static_cast<std::size_t>(stride), 0);
      for (std::size_t i = 0; i < count; ++i)
        std::memcpy(padded.data() + i * static_cast<std::size_t>(stride),
                    values.data() + i * static_cast<std::size_t>(components), static_cast<std::size_t>(esize));
      view = View(padded.data(), padded.size(), esize, true, false, stride);
    } else {
      view = View(values.data(), values.size() * sizeof(T), esize, vertex, indices);
    }
    nlohmann::json a = {{"bufferView", view}, {"componentType", component_type}, {"count", count}, {"type", type}};
    if (normalized) a["normalized"] = true;
    if (bounds) {
      std::vector<double> lo(static_cast<std::size_t>(components), 1e300), hi(static_cast<std::size_t>(components), -1e300);
      for (std::size_t i = 0; i < values.size(); ++i) {
        const std::size_t c = i % static_cast<std::size_t>(components);
        lo[c] = std::min(lo[c], static_cast<double>(values[i]));
        hi[c] = std::max(hi[c], static_cast<double>(values[i]));
      }
      a["min"] = lo;
      a["max"] = hi;
    }
    doc["accessors"].push_back(a);
    return static_cast<int>(doc["accessors"].size()) - 1;
  }
  int Floats(const std::vector<float>& v, const char* type, int components, bool vertex, bool bounds = false) {
    return Accessor(v, kGlFloat, type, components, vertex, false, bounds);
  }

  /// Lists `extension` in extensionsUsed (and extensionsRequired when `required`), once.
  void Use(const std::string& extension, bool required) {
    auto add = [&](const char* key) {
      auto& list = doc[key];
      for (const auto& e : list)
        if (e == extension) return;
      list.push_back(extension);
    };
    add("extensionsUsed");
    if (required) add("extensionsRequired");
  }

  /// The file's bytes: a GLB when `glb`, else the JSON with the buffer as a data URI. A document
  /// that already has "buffers" keeps them (the binary chunk or URI is then not added).
  std::string Bytes(bool glb) const {
    nlohmann::json d = doc;
    std::vector<unsigned char> data = bin_;
    while (data.size() % 4) data.push_back(0);
    nlohmann::json buffer = {{"byteLength", data.size()}};
    if (!glb) buffer["uri"] = "data:application/octet-stream;base64," + Base64(data);
    if (!d.contains("buffers")) d["buffers"] = nlohmann::json::array({buffer});
    if (fallback_)
      d["buffers"].push_back({{"byteLength", fallback_}, {"extensions", {{"EXT_meshopt_compression", {{"fallback", true}}}}}});
    std::string text = d.dump();
    if (!glb) return text;
    while (text.size() % 4) text.push_back(' ');
    std::string out = "glTF";
    auto u32 = [&](std::uint32_t v) {
      for (int s = 0; s < 32; s += 8) out.push_back(static_cast<char>((v >> s) & 0xffu));  // little endian
    };
    u32(2);
    u32(static_cast<std::uint32_t>(12 + 8 + text.size() + 8 + data.size()));
    u32(static_cast<std::uint32_t>(text.size()));
    u32(0x4E4F534Au);  // "JSON"
    out += text;
    u32(static_cast<std::uint32_t>(data.size()));
    u32(0x004E4942u);  // "BIN\0"
    out.append(reinterpret_cast<const char*>(data.data()), data.size());
    return out;
  }

  const std::vector<unsigned char>& bin() const { return bin_; }

 protected:
  struct ViewInfo {
    std::size_t offset, length;
    int element;
    bool indices;
  };
  static std::string Base64(const std::vector<unsigned char>& d) {
    static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((d.size() + 2) / 3 * 4);
    for (std::size_t i = 0; i < d.size(); i += 3) {
      const std::uint32_t b = (std::uint32_t(d[i]) << 16) | (i + 1 < d.size() ? std::uint32_t(d[i + 1]) << 8 : 0u) |
                              (i + 2 < d.size() ? std::uint32_t(d[i + 2]) : 0u);
      out += k[(b >> 18) & 63];
      out += k[(b >> 12) & 63];
      out += i + 1 < d.size() ? k[(b >> 6) & 63] : '=';
      out += i + 2 < d.size() ? k[b & 63] : '=';
    }
    return out;
  }
  std::vector<unsigned char> bin_;
  std::vector<ViewInfo> views_;
  std::size_t fallback_ = 0;  ///< byteLength of the EXT_meshopt_compression fallback buffer, 0: none
};

}  // namespace exo::gen
