#include "app/gltf_texture.h"

#include <nlohmann/json.hpp>
#include <stb/stb_image.h>

#include <cstring>
#include <fstream>
#include <sstream>

namespace exo::viewer {

namespace {

using nlohmann::json;
namespace fs = std::filesystem;

bool ReadBytes(const fs::path& p, std::string* out) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return false;
  std::ostringstream ss;
  ss << in.rdbuf();
  *out = ss.str();
  return true;
}

std::string DecodeBase64(std::string_view s) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+' || c == '-') return 62;
    if (c == '/' || c == '_') return 63;
    return -1;
  };
  std::string out;
  int bits = 0, acc = 0;
  for (char c : s) {
    const int v = value(c);
    if (v < 0) continue;
    acc = (acc << 6) | v;
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((acc >> bits) & 0xff));
    }
  }
  return out;
}

/// The bytes a uri names: a data: URI or a file relative to the glTF's folder.
bool UriBytes(const std::string& uri, const fs::path& folder, std::string* out) {
  if (uri.rfind("data:", 0) == 0) {
    const auto comma = uri.find(',');
    if (comma == std::string::npos) return false;
    *out = DecodeBase64(std::string_view(uri).substr(comma + 1));
    return true;
  }
  return ReadBytes(folder / uri, out);
}

}  // namespace

BaseColor ReadBaseColor(const fs::path& file, int material) {
  BaseColor bc;
  std::string bytes;
  if (!ReadBytes(file, &bytes)) {
    bc.warning = file.string() + ": cannot read";
    return bc;
  }
  json doc;
  std::string bin;  // the GLB's BIN chunk
  try {
    if (bytes.size() >= 20 && bytes.compare(0, 4, "glTF") == 0) {
      // GLB: 12-byte header, then chunks (length, type, data), JSON first (glTF 2.0 §4.4).
      std::size_t at = 12;
      while (at + 8 <= bytes.size()) {
        std::uint32_t length = 0, type = 0;
        std::memcpy(&length, bytes.data() + at, 4);
        std::memcpy(&type, bytes.data() + at + 4, 4);
        if (at + 8 + length > bytes.size()) break;
        const std::string chunk = bytes.substr(at + 8, length);
        if (type == 0x4E4F534Au) doc = json::parse(chunk);
        if (type == 0x004E4942u) bin = chunk;
        at += 8 + length;
      }
    } else {
      doc = json::parse(bytes);
    }
    if (material < 0 || !doc.contains("materials") || material >= static_cast<int>(doc["materials"].size())) return bc;
    const json& pbr = doc["materials"][static_cast<std::size_t>(material)].value("pbrMetallicRoughness", json::object());
    if (pbr.contains("baseColorFactor") && pbr["baseColorFactor"].size() == 4)
      for (int c = 0; c < 4; ++c) bc.factor[c] = pbr["baseColorFactor"][static_cast<std::size_t>(c)].get<float>();
    if (!pbr.contains("baseColorTexture")) return bc;
    const int texture = pbr["baseColorTexture"].value("index", -1);
    const json& textures = doc.value("textures", json::array());
    if (texture < 0 || texture >= static_cast<int>(textures.size())) return bc;
    const int source = textures[static_cast<std::size_t>(texture)].value("source", -1);
    const json& images = doc.value("images", json::array());
    if (source < 0 || source >= static_cast<int>(images.size())) return bc;
    const json& image = images[static_cast<std::size_t>(source)];
    std::string encoded;
    if (image.contains("uri")) {
      if (!UriBytes(image["uri"].get<std::string>(), file.parent_path(), &encoded)) {
        bc.warning = file.string() + ": images[" + std::to_string(source) + "]: cannot read its uri";
        return bc;
      }
    } else if (image.contains("bufferView")) {
      const json& view = doc["bufferViews"].at(image["bufferView"].get<std::size_t>());
      const std::size_t buffer = view.value("buffer", 0u), offset = view.value("byteOffset", 0u),
                        length = view.at("byteLength").get<std::size_t>();
      const json& b = doc["buffers"].at(buffer);
      std::string data = bin;
      if (b.contains("uri") && !UriBytes(b["uri"].get<std::string>(), file.parent_path(), &data)) data.clear();
      if (offset + length > data.size()) {
        bc.warning = file.string() + ": images[" + std::to_string(source) + "]: bufferView outside its buffer";
        return bc;
      }
      encoded = data.substr(offset, length);
    }
    int w = 0, h = 0, n = 0;
    unsigned char* pixels = stbi_load_from_memory(reinterpret_cast<const unsigned char*>(encoded.data()),
                                                  static_cast<int>(encoded.size()), &w, &h, &n, 4);
    if (!pixels) {
      bc.warning = file.string() + ": images[" + std::to_string(source) + "]: cannot decode (" + stbi_failure_reason() + ")";
      return bc;
    }
    bc.width = w;
    bc.height = h;
    bc.rgba.assign(pixels, pixels + static_cast<std::size_t>(w) * h * 4);
    stbi_image_free(pixels);
  } catch (const std::exception& e) {
    bc.warning = file.string() + ": material " + std::to_string(material) + ": " + e.what();
  }
  return bc;
}

}  // namespace exo::viewer
