// Reading a glTF document (JSON or GLB) with every field, index and byte range checked.
#include "gltf_model.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <limits>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/json_syntax.h"
#include "exo/core/offline/spec_node.h"

namespace exo::rig::gltf {

int ComponentSize(int type) {
  switch (type) {
    case kByte:
    case kUnsignedByte: return 1;
    case kShort:
    case kUnsignedShort: return 2;
    case kUnsignedInt:
    case kFloat: return 4;
    default: return 0;
  }
}

int ComponentCount(Type type) {
  switch (type) {
    case Type::kScalar: return 1;
    case Type::kVec2: return 2;
    case Type::kVec3: return 3;
    case Type::kVec4: return 4;
    case Type::kMat2: return 4;
    case Type::kMat3: return 9;
    case Type::kMat4: return 16;
  }
  return 0;
}

const char* TypeName(Type type) {
  switch (type) {
    case Type::kScalar: return "SCALAR";
    case Type::kVec2: return "VEC2";
    case Type::kVec3: return "VEC3";
    case Type::kVec4: return "VEC4";
    case Type::kMat2: return "MAT2";
    case Type::kMat3: return "MAT3";
    case Type::kMat4: return "MAT4";
  }
  return "?";
}

std::string Printable(std::string_view s) { return core::PrintableText(s); }

namespace {

using core::SpecNode;

// glTF's JSON shapes, read through SpecNode so errors carry the element's path.
int Index(const SpecNode& n) {
  const long long v = n.Integer();
  if (v < 0 || v > std::numeric_limits<int>::max()) n.Fail("expected an index (a non-negative integer), got " + n.json().dump());
  return static_cast<int>(v);
}
int Index(const SpecNode& obj, std::string_view key, int fallback = -1) {
  auto n = obj.Find(key);
  return n ? Index(*n) : fallback;
}
std::uint64_t Size(const SpecNode& obj, std::string_view key, std::uint64_t fallback, bool required = false) {
  auto n = required ? std::optional<SpecNode>(obj[key]) : obj.Find(key);
  if (!n) return fallback;
  const long long v = n->Integer();
  if (v < 0) n->Fail("expected a non-negative integer, got " + n->json().dump());
  return static_cast<std::uint64_t>(v);
}
std::string Name(const SpecNode& obj) {
  auto n = obj.Find("name");
  return n ? n->String() : std::string();
}
std::vector<int> Indices(const std::optional<SpecNode>& n) {
  std::vector<int> out;
  if (!n) return out;
  for (std::size_t i = 0; i < n->ArraySize(); ++i) out.push_back(Index(n->At(i)));
  return out;
}
std::vector<double> Numbers(const std::optional<SpecNode>& n) { return n ? n->Numbers() : std::vector<double>(); }
AttributeMap Attributes(const SpecNode& n) {
  n.ExpectObject();
  AttributeMap out;
  for (auto it = n.json().begin(); it != n.json().end(); ++it) out[it.key()] = Index(n[it.key()]);
  return out;
}
// The elements of a top-level array such as "nodes" (none when absent), each an object.
template <class Fn>
void ForEach(const SpecNode& root, std::string_view key, Fn&& fn) {
  auto arr = root.Find(key);
  if (!arr) return;
  for (std::size_t i = 0; i < arr->ArraySize(); ++i) {
    const SpecNode e = arr->At(i);
    e.ExpectObject();
    fn(e);
  }
}

std::vector<unsigned char> DecodeBase64(std::string_view s, bool* ok) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+' || c == '-') return 62;
    if (c == '/' || c == '_') return 63;
    return -1;
  };
  std::vector<unsigned char> out;
  out.reserve(s.size() / 4 * 3);
  int bits = 0;
  std::uint32_t acc = 0;
  *ok = true;
  for (char c : s) {
    if (c == '=') break;
    const int v = value(c);
    if (v < 0) {
      *ok = false;
      return out;
    }
    acc = (acc << 6) | static_cast<std::uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<unsigned char>((acc >> bits) & 0xff));
    }
  }
  return out;
}

std::string UrlDecode(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out.push_back(static_cast<char>(std::stoi(s.substr(i + 1, 2), nullptr, 16)));
      i += 2;
    } else {
      out.push_back(s[i]);
    }
  }
  return out;
}

// The bytes a uri names: a data: URI or a file beside the glTF. Returns false (with *why) if they
// cannot be had.
bool UriBytes(const std::string& uri, const std::filesystem::path& folder, std::vector<unsigned char>* out,
              std::string* mime, std::string* why) {
  if (uri.rfind("data:", 0) == 0) {
    const auto comma = uri.find(',');
    const std::string head = uri.substr(5, comma == std::string::npos ? 0 : comma - 5);
    if (comma == std::string::npos || head.size() < 7 || head.substr(head.size() - 7) != ";base64") {
      *why = "data URI is not base64 (\"data:<type>;base64,...\")";
      return false;
    }
    if (mime) *mime = head.substr(0, head.size() - 7);
    bool ok = true;
    *out = DecodeBase64(std::string_view(uri).substr(comma + 1), &ok);
    if (!ok) *why = "data URI has a character that is not base64";
    return ok;
  }
  const std::filesystem::path path = folder / UrlDecode(uri);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    *why = "cannot open \"" + uri + "\"";
    return false;
  }
  const std::string bytes = core::ReadFile(path);
  out->assign(bytes.begin(), bytes.end());
  return true;
}

std::uint32_t U32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  std::memcpy(&v, b.data() + at, 4);
  return v;
}

std::string Magic(const std::string& bytes) {
  std::string m = bytes.substr(0, 4);
  return "\"" + Printable(m) + "\"";
}

Document Parse(const std::filesystem::path& file, bool load_images, std::vector<std::string>* warnings) {
  const std::string f = file.string();
  const std::string bytes = core::ReadFile(file);
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  const bool magic = bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0;
  std::string_view json_text = bytes;
  std::string bin;
  bool has_bin = false;
  std::filesystem::path shown = file;
  // A GLB under another name, or with a damaged magic: version 2 and the file's length where the
  // header has them (no JSON text has NUL bytes there).
  const bool glb_header = bytes.size() >= 12 && U32(bytes, 4) == 2 && U32(bytes, 8) == bytes.size();
  if (magic || ext == ".glb" || glb_header) {
    // GLB (glTF 2.0 §4.4): a 12-byte header (magic, version, length), a JSON chunk, an optional
    // BIN chunk; chunks are (length, type, data).
    if (bytes.size() < 12)
      throw core::InputError(f + ": GLB header: truncated (" + std::to_string(bytes.size()) + " bytes, a GLB starts with 12)");
    if (!magic) throw core::InputError(f + ": GLB header: magic is " + Magic(bytes) + ", expected \"glTF\"");
    if (U32(bytes, 4) != 2)
      throw core::InputError(f + ": GLB header: version " + std::to_string(U32(bytes, 4)) + ", expected 2");
    const std::uint64_t length = U32(bytes, 8);
    if (length > bytes.size())
      throw core::InputError(f + ": GLB header: length " + std::to_string(length) + " but the file has " +
                             std::to_string(bytes.size()) + " bytes (truncated)");
    if (length < bytes.size())
      throw core::InputError(f + ": GLB header: length " + std::to_string(length) + " but the file has " +
                             std::to_string(bytes.size()) + " bytes");
    std::size_t at = 12;
    for (int chunk = 0; at < length; ++chunk) {
      const std::string name = "GLB chunk " + std::to_string(chunk);
      if (at + 8 > length) throw core::InputError(f + ": " + name + ": header truncated");
      const std::uint64_t size = U32(bytes, at), type = U32(bytes, at + 4);
      if (at + 8 + size > length)
        throw core::InputError(f + ": " + name + ": " + std::to_string(size) + " bytes do not fit in the file (truncated)");
      if (chunk == 0) {
        if (type != 0x4E4F534Au) throw core::InputError(f + ": " + name + ": the first chunk must be JSON");
        json_text = std::string_view(bytes).substr(at + 8, size);
      } else if (chunk == 1 && type == 0x004E4942u) {
        bin = bytes.substr(at + 8, size);
        has_bin = true;
      }  // other chunk types are ignored, as glTF says
      at += 8 + size;
    }
    if (json_text.size() == bytes.size()) throw core::InputError(f + ": GLB: no JSON chunk");
    shown = f + " (JSON chunk)";
  }

  const SpecNode root = core::ParseSpecText(json_text, shown);
  if (!root.json().is_object()) throw core::InputError(f + ": the glTF JSON must be an object");
  const SpecNode r(root.json(), file);  // paths from here on name the file itself
  Document doc;
  doc.json = root.json();
  {
    const SpecNode asset = r["asset"];
    asset.ExpectObject();
    const std::string version = asset["version"].String();
    if (version.rfind("2.", 0) != 0) asset["version"].Fail("\"" + version + "\": only glTF 2.x is read");
  }
  if (auto n = r.Find("extensionsUsed"))
    for (std::size_t i = 0; i < n->ArraySize(); ++i) doc.extensionsUsed.push_back(n->At(i).String());
  if (auto n = r.Find("extensionsRequired"))
    for (std::size_t i = 0; i < n->ArraySize(); ++i) doc.extensionsRequired.push_back(n->At(i).String());
  doc.scene = Index(r, "scene");

  ForEach(r, "buffers", [&](const SpecNode& e) {
    Buffer b;
    const std::uint64_t length = Size(e, "byteLength", 0, true);
    const std::size_t i = doc.buffers.size();
    if (auto uri = e.Find("uri")) {
      std::string why;
      if (!UriBytes(uri->String(), file.parent_path(), &b.data, nullptr, &why)) e.Fail(Printable(why));
      if (b.data.size() < length)
        e.Fail((uri->String().rfind("data:", 0) == 0 ? std::string("the data URI") : "\"" + uri->String() + "\"") + " has " +
               std::to_string(b.data.size()) + " bytes, byteLength is " + std::to_string(length) + " (truncated)");
    } else if (i == 0 && has_bin) {
      if (bin.size() < length)
        e.Fail("the GLB BIN chunk has " + std::to_string(bin.size()) + " bytes, byteLength is " + std::to_string(length) +
               " (truncated)");
      b.data.assign(bin.begin(), bin.end());
    } else {
      b.has_data = false;  // no data: only compressed bufferViews may refer to it
    }
    if (b.data.size() > length) b.data.resize(length);
    doc.buffers.push_back(std::move(b));
  });
  ForEach(r, "bufferViews", [&](const SpecNode& e) {
    BufferView v;
    v.buffer = Index(e["buffer"]);
    v.byteOffset = Size(e, "byteOffset", 0);
    v.byteLength = Size(e, "byteLength", 0, true);
    v.byteStride = static_cast<int>(std::min<std::uint64_t>(Size(e, "byteStride", 0), 1024));
    if (v.byteStride != 0 && (v.byteStride < 4 || v.byteStride > 252 || v.byteStride % 4 != 0))
      e["byteStride"].Fail(std::to_string(v.byteStride) + " is not a multiple of 4 in [4, 252]");
    doc.bufferViews.push_back(v);
  });
  ForEach(r, "accessors", [&](const SpecNode& e) {
    Accessor a;
    a.bufferView = Index(e, "bufferView");
    a.byteOffset = Size(e, "byteOffset", 0);
    a.componentType = static_cast<int>(e["componentType"].Integer());
    if (ComponentSize(a.componentType) == 0)
      e["componentType"].Fail(std::to_string(e["componentType"].Integer()) + " is not a glTF component type");
    a.normalized = e.Bool("normalized", false);
    a.count = Size(e, "count", 0, true);
    const std::string type = e["type"].Choice({"SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"});
    const char* names[] = {"SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"};
    for (int t = 0; t < 7; ++t)
      if (type == names[t]) a.type = static_cast<Type>(t);
    if (auto s = e.Find("sparse")) {
      s->ExpectObject();
      Accessor::Sparse sp;
      sp.count = Size(*s, "count", 0, true);
      const SpecNode idx = (*s)["indices"], val = (*s)["values"];
      idx.ExpectObject();
      val.ExpectObject();
      sp.indices_bufferView = Index(idx["bufferView"]);
      sp.indices_byteOffset = Size(idx, "byteOffset", 0);
      sp.indices_componentType = static_cast<int>(idx["componentType"].Integer());
      sp.values_bufferView = Index(val["bufferView"]);
      sp.values_byteOffset = Size(val, "byteOffset", 0);
      a.sparse = sp;
    }
    doc.accessors.push_back(a);
  });
  ForEach(r, "nodes", [&](const SpecNode& e) {
    Node n;
    n.name = Name(e);
    n.children = Indices(e.Find("children"));
    n.matrix = Numbers(e.Find("matrix"));
    n.translation = Numbers(e.Find("translation"));
    n.rotation = Numbers(e.Find("rotation"));
    n.scale = Numbers(e.Find("scale"));
    n.weights = Numbers(e.Find("weights"));
    n.mesh = Index(e, "mesh");
    n.skin = Index(e, "skin");
    doc.nodes.push_back(std::move(n));
  });
  ForEach(r, "meshes", [&](const SpecNode& e) {
    Mesh m;
    m.name = Name(e);
    m.weights = Numbers(e.Find("weights"));
    // extras are free-form: targetNames is taken when it is an array of strings, else ignored.
    if (const auto& x = e.json(); x.contains("extras") && x["extras"].is_object() && x["extras"].contains("targetNames")) {
      const auto& names = x["extras"]["targetNames"];
      if (names.is_array() && std::all_of(names.begin(), names.end(), [](const auto& n) { return n.is_string(); }))
        for (const auto& n : names) m.target_names.push_back(n.template get<std::string>());
    }
    const SpecNode prims = e["primitives"];
    for (std::size_t k = 0; k < prims.ArraySize(); ++k) {
      const SpecNode pe = prims.At(k);
      pe.ExpectObject();
      Primitive p;
      p.attributes = Attributes(pe["attributes"]);
      p.indices = Index(pe, "indices");
      p.material = Index(pe, "material");
      p.mode = static_cast<int>(pe.Integer("mode", 4));
      if (auto t = pe.Find("targets"))
        for (std::size_t ti = 0; ti < t->ArraySize(); ++ti) p.targets.push_back(Attributes(t->At(ti)));
      m.primitives.push_back(std::move(p));
    }
    doc.meshes.push_back(std::move(m));
  });
  ForEach(r, "skins", [&](const SpecNode& e) {
    Skin s;
    s.name = Name(e);
    s.joints = Indices(e["joints"]);
    s.skeleton = Index(e, "skeleton");
    s.inverseBindMatrices = Index(e, "inverseBindMatrices");
    doc.skins.push_back(std::move(s));
  });
  ForEach(r, "animations", [&](const SpecNode& e) {
    Animation a;
    a.name = Name(e);
    const SpecNode samplers = e["samplers"], channels = e["channels"];
    for (std::size_t k = 0; k < samplers.ArraySize(); ++k) {
      const SpecNode s = samplers.At(k);
      s.ExpectObject();
      AnimationSampler as;
      as.input = Index(s["input"]);
      as.output = Index(s["output"]);
      if (auto i = s.Find("interpolation")) as.interpolation = i->String();
      a.samplers.push_back(as);
    }
    for (std::size_t k = 0; k < channels.ArraySize(); ++k) {
      const SpecNode c = channels.At(k);
      c.ExpectObject();
      AnimationChannel ac;
      ac.sampler = Index(c["sampler"]);
      const SpecNode t = c["target"];
      t.ExpectObject();
      ac.target_node = Index(t, "node");
      ac.target_path = t["path"].String();
      a.channels.push_back(ac);
    }
    doc.animations.push_back(std::move(a));
  });
  ForEach(r, "scenes", [&](const SpecNode& e) {
    Scene s;
    s.name = Name(e);
    s.nodes = Indices(e.Find("nodes"));
    doc.scenes.push_back(std::move(s));
  });
  ForEach(r, "images", [&](const SpecNode& e) {
    Image im;
    im.name = Name(e);
    if (auto m = e.Find("mimeType")) im.mimeType = m->String();
    if (auto u = e.Find("uri")) im.uri = u->String();
    im.bufferView = Index(e, "bufferView");
    if (load_images && !im.uri.empty()) {
      std::string why, mime;
      if (!UriBytes(im.uri, file.parent_path(), &im.bytes, &mime, &why) && warnings)
        warnings->push_back(e.path() + ": " + why);
      if (im.mimeType.empty()) im.mimeType = mime;
    }
    doc.images.push_back(std::move(im));
  });
  for (const char* key : {"materials", "textures", "samplers"}) ForEach(r, key, [](const SpecNode&) {});
  return doc;
}

}  // namespace

Document ReadDocument(const std::filesystem::path& file, bool load_images, std::vector<std::string>* warnings) {
  try {
    return Parse(file, load_images, warnings);
  } catch (const core::InputError& e) {
    throw core::InputError(Printable(e.what()));
  }
}

void LoadImageBytes(Document& doc, std::vector<std::string>* warnings) {
  for (std::size_t i = 0; i < doc.images.size(); ++i) {
    Image& im = doc.images[i];
    if (im.bufferView < 0) continue;
    const BufferView* v = static_cast<std::size_t>(im.bufferView) < doc.bufferViews.size()
                              ? &doc.bufferViews[static_cast<std::size_t>(im.bufferView)] : nullptr;
    const Buffer* b = v && v->buffer >= 0 && static_cast<std::size_t>(v->buffer) < doc.buffers.size()
                          ? &doc.buffers[static_cast<std::size_t>(v->buffer)] : nullptr;
    if (!b || v->byteOffset + v->byteLength > b->data.size()) {
      if (warnings) warnings->push_back("images[" + std::to_string(i) + "].bufferView: outside its buffer; image not read");
      continue;
    }
    im.bytes.assign(b->data.begin() + static_cast<std::ptrdiff_t>(v->byteOffset),
                    b->data.begin() + static_cast<std::ptrdiff_t>(v->byteOffset + v->byteLength));
  }
}

void AccessorReader::Fail(const std::string& where, const std::string& message) const {
  throw core::InputError(Printable(file_ + ": " + where + ": " + message));
}

const Accessor& AccessorReader::Get(int accessor, const std::string& where) const {
  if (accessor < 0 || static_cast<std::size_t>(accessor) >= doc_.accessors.size())
    Fail(where, "accessor " + std::to_string(accessor) + " does not exist");
  return doc_.accessors[static_cast<std::size_t>(accessor)];
}

std::size_t AccessorReader::Count(int accessor, const std::string& where) const {
  return Get(accessor, where).count;
}

namespace {

float ReadComponent(const unsigned char* p, int type, bool normalized) {
  switch (type) {
    case kFloat: {
      float f;
      std::memcpy(&f, p, 4);
      return f;
    }
    case kByte: {
      const auto v = static_cast<std::int8_t>(*p);
      return normalized ? std::max(static_cast<float>(v) / 127.0f, -1.0f) : static_cast<float>(v);
    }
    case kUnsignedByte: return normalized ? static_cast<float>(*p) / 255.0f : static_cast<float>(*p);
    case kShort: {
      std::int16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? std::max(static_cast<float>(v) / 32767.0f, -1.0f) : static_cast<float>(v);
    }
    case kUnsignedShort: {
      std::uint16_t v;
      std::memcpy(&v, p, 2);
      return normalized ? static_cast<float>(v) / 65535.0f : static_cast<float>(v);
    }
    case kUnsignedInt: {
      std::uint32_t v;
      std::memcpy(&v, p, 4);
      return static_cast<float>(v);
    }
    default: return 0.0f;
  }
}

std::uint32_t ReadUint(const unsigned char* p, int type) {
  switch (type) {
    case kUnsignedByte: return *p;
    case kUnsignedShort: {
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

}  // namespace

template <class Fn>
void AccessorReader::ForEachElement(int index, const std::string& where, Fn&& fn) const {
  const Accessor& a = Get(index, where);
  const std::string self = "accessors[" + std::to_string(index) + "]";
  const int csize = ComponentSize(a.componentType), ncomp = ComponentCount(a.type);
  // 2^24 elements (16 M vertices or keys) is far beyond any character; larger counts are treated as
  // corrupt rather than risk allocating gigabytes of zeros for an accessor without a bufferView.
  if (a.count > (1u << 24)) Fail(self, "count " + std::to_string(a.count) + " is too large");
  const std::uint64_t elem = static_cast<std::uint64_t>(csize) * static_cast<std::uint64_t>(ncomp);
  auto view_bytes = [&](int view, std::uint64_t offset, std::uint64_t stride, std::uint64_t esize, std::uint64_t count,
                        const std::string& who) -> const unsigned char* {
    if (view < 0 || static_cast<std::size_t>(view) >= doc_.bufferViews.size())
      Fail(who, "bufferView " + std::to_string(view) + " does not exist");
    const BufferView& bv = doc_.bufferViews[static_cast<std::size_t>(view)];
    const std::string vname = "bufferViews[" + std::to_string(view) + "]";
    if (bv.buffer < 0 || static_cast<std::size_t>(bv.buffer) >= doc_.buffers.size())
      Fail(vname, "buffer " + std::to_string(bv.buffer) + " does not exist");
    const Buffer& buffer = doc_.buffers[static_cast<std::size_t>(bv.buffer)];
    if (!buffer.has_data)
      Fail(vname, "buffers[" + std::to_string(bv.buffer) + "] has no data (no uri; only compressed bufferViews may use it)");
    const auto& data = buffer.data;
    if (bv.byteOffset + bv.byteLength > data.size())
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
        static_cast<std::size_t>(a.bufferView) < doc_.bufferViews.size() &&
                doc_.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride > 0
            ? static_cast<std::uint64_t>(doc_.bufferViews[static_cast<std::size_t>(a.bufferView)].byteStride)
            : elem;
    const unsigned char* base = view_bytes(a.bufferView, a.byteOffset, stride, elem, a.count, self);
    for (std::size_t i = 0; i < a.count; ++i) fn(i, base + a.byteOffset + stride * i, a.componentType);
  } else {
    for (std::size_t i = 0; i < a.count; ++i) fn(i, nullptr, a.componentType);
  }
  if (a.sparse) {
    const Accessor::Sparse& sp = *a.sparse;
    const std::string sname = self + ".sparse";
    if (sp.count > a.count)
      Fail(sname + ".count", std::to_string(sp.count) + " exceeds the accessor's count " + std::to_string(a.count));
    const int itype = sp.indices_componentType;
    if (itype != kUnsignedByte && itype != kUnsignedShort && itype != kUnsignedInt)
      Fail(sname + ".indices.componentType", std::to_string(itype) + " is not an unsigned integer type");
    const std::uint64_t isz = static_cast<std::uint64_t>(ComponentSize(itype));
    const unsigned char* ib = view_bytes(sp.indices_bufferView, sp.indices_byteOffset, isz, isz, sp.count, sname + ".indices");
    const unsigned char* vb = view_bytes(sp.values_bufferView, sp.values_byteOffset, elem, elem, sp.count, sname + ".values");
    for (std::uint64_t s = 0; s < sp.count; ++s) {
      const std::uint32_t at = ReadUint(ib + sp.indices_byteOffset + isz * s, itype);
      if (at >= a.count)
        Fail(sname + ".indices", "index " + std::to_string(at) + " out of range (" + std::to_string(a.count) + " elements)");
      fn(at, vb + sp.values_byteOffset + elem * s, a.componentType);
    }
  }
}

Floats AccessorReader::ReadFloats(int index, const std::string& where, std::initializer_list<Type> types) const {
  const Accessor& a = Get(index, where);
  if (types.size() > 0 && std::find(types.begin(), types.end(), a.type) == types.end()) {
    std::string list;
    for (Type t : types) list += std::string(list.empty() ? "" : " or ") + TypeName(t);
    Fail(where, "accessor " + std::to_string(index) + " is " + TypeName(a.type) + ", expected " + list);
  }
  Floats out;
  out.components = ComponentCount(a.type);
  out.count = a.count;
  const std::size_t csize = static_cast<std::size_t>(ComponentSize(a.componentType));
  const std::size_t nc = static_cast<std::size_t>(out.components);
  out.values.assign(out.count * nc, 0.0f);
  ForEachElement(index, where, [&](std::size_t i, const unsigned char* p, int ctype) {
    if (!p) return;
    for (std::size_t c = 0; c < nc; ++c) out.values[i * nc + c] = ReadComponent(p + c * csize, ctype, a.normalized);
  });
  return out;
}

std::vector<std::uint32_t> AccessorReader::ReadUints(int index, const std::string& where, std::initializer_list<Type> types,
                                                     int* components) const {
  const Accessor& a = Get(index, where);
  if (types.size() > 0 && std::find(types.begin(), types.end(), a.type) == types.end())
    Fail(where, "accessor " + std::to_string(index) + " is " + TypeName(a.type) + ", expected another type");
  if (a.componentType != kUnsignedByte && a.componentType != kUnsignedShort && a.componentType != kUnsignedInt)
    Fail(where, "accessor " + std::to_string(index) + " must have an unsigned integer componentType");
  const std::size_t nc = static_cast<std::size_t>(ComponentCount(a.type));
  if (components) *components = static_cast<int>(nc);
  const std::size_t csize = static_cast<std::size_t>(ComponentSize(a.componentType));
  std::vector<std::uint32_t> out(a.count * nc, 0u);
  ForEachElement(index, where, [&](std::size_t i, const unsigned char* p, int ctype) {
    if (!p) return;
    for (std::size_t c = 0; c < nc; ++c) out[i * nc + c] = ReadUint(p + c * csize, ctype);
  });
  return out;
}

}  // namespace exo::rig::gltf
