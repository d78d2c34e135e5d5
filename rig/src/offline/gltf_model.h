// Internal to exo_rig_offline: a glTF 2.0 document read from .gltf or .glb, with every field
// type-checked as it is read (errors name the element as glTF's JSON does: `accessors[3].count:
// expected an integer`), buffers loaded, and compressed data decoded (EXT_meshopt_compression
// bufferViews, KHR_draco_mesh_compression primitives) so that what follows reads plain accessors.
// Field names follow the glTF JSON.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace exo::rig::gltf {

constexpr int kByte = 5120, kUnsignedByte = 5121, kShort = 5122, kUnsignedShort = 5123, kUnsignedInt = 5125,
              kFloat = 5126;
enum class Type { kScalar, kVec2, kVec3, kVec4, kMat2, kMat3, kMat4 };
int ComponentSize(int component_type);  ///< bytes, 0 if not a glTF component type
int ComponentCount(Type type);
const char* TypeName(Type type);

using AttributeMap = std::map<std::string, int>;

struct Node {
  std::string name;
  std::vector<int> children;
  std::vector<double> matrix, translation, rotation, scale, weights;
  int mesh = -1, skin = -1;
};

struct Primitive {
  AttributeMap attributes;
  int indices = -1, material = -1, mode = 4;
  std::vector<AttributeMap> targets;
};

struct Mesh {
  std::string name;
  std::vector<Primitive> primitives;
  std::vector<double> weights;
  std::vector<std::string> target_names;  ///< extras.targetNames (the common convention), or empty
};

struct Skin {
  std::string name;
  std::vector<int> joints;
  int skeleton = -1, inverseBindMatrices = -1;
};

struct AnimationSampler {
  int input = -1, output = -1;
  std::string interpolation = "LINEAR";
};
struct AnimationChannel {
  int sampler = -1;
  int target_node = -1;  ///< -1: the target is given by an extension
  std::string target_path;
};
struct Animation {
  std::string name;
  std::vector<AnimationSampler> samplers;
  std::vector<AnimationChannel> channels;
};

struct Scene {
  std::string name;
  std::vector<int> nodes;
};

struct Accessor {
  int bufferView = -1;
  std::uint64_t byteOffset = 0;
  int componentType = 0;
  bool normalized = false;
  std::uint64_t count = 0;
  Type type = Type::kScalar;
  struct Sparse {
    std::uint64_t count = 0;
    int indices_bufferView = -1, indices_componentType = 0, values_bufferView = -1;
    std::uint64_t indices_byteOffset = 0, values_byteOffset = 0;
  };
  std::optional<Sparse> sparse;
};

struct BufferView {
  int buffer = -1;
  std::uint64_t byteOffset = 0, byteLength = 0;
  int byteStride = 0;
};

struct Buffer {
  std::vector<unsigned char> data;
  bool has_data = true;  ///< false: a buffer without uri outside a GLB's first (a compression fallback)
};

struct Image {
  std::string name, mimeType, uri;
  int bufferView = -1;
  std::vector<unsigned char> bytes;  ///< encoded, when images were asked for and could be read
};

struct Document {
  nlohmann::json json;  ///< the whole JSON (materials, textures, samplers are read from it)
  std::vector<std::string> extensionsUsed, extensionsRequired;
  int scene = -1;
  std::vector<Node> nodes;
  std::vector<Mesh> meshes;
  std::vector<Skin> skins;
  std::vector<Animation> animations;
  std::vector<Scene> scenes;
  std::vector<Accessor> accessors;
  std::vector<BufferView> bufferViews;
  std::vector<Buffer> buffers;
  std::vector<Image> images;
};

/// Parses a .gltf or .glb (a .glb by its name, its "glTF" magic, or a GLB header's version 2 and
/// length) and loads its buffers.
/// Compressed data is not decoded yet: call CheckRequiredExtensions, then Decompress.
/// With load_images, image bytes are read too (an unreadable image is a warning).
/// @throws core::InputError "<file>: <element>: <what is wrong>", in printable text.
Document ReadDocument(const std::filesystem::path& file, bool load_images, std::vector<std::string>* warnings);

/// Throws for an extension in extensionsRequired that exoskin cannot honour.
void CheckRequiredExtensions(const Document& doc, const std::string& file);

/// Decodes EXT_meshopt_compression bufferViews and KHR_draco_mesh_compression primitives in
/// place: afterwards their bufferViews and accessors point to decoded data in new buffers.
void Decompress(Document& doc, const std::string& file);

/// Fills Image::bytes of images stored in bufferViews (after Decompress); a view outside its
/// buffer is a warning.
void LoadImageBytes(Document& doc, std::vector<std::string>* warnings);

/// `s` with control characters and bytes that are not UTF-8 written as \xNN.
std::string Printable(std::string_view s);

/// An accessor's elements as floats (normalised integers mapped to [0,1] / [-1,1] as glTF says),
/// sparse substitution applied. `count` elements of `components` floats.
struct Floats {
  std::vector<float> values;
  std::size_t count = 0;
  int components = 0;
};

class AccessorReader {
 public:
  AccessorReader(const Document& doc, std::string file) : doc_(doc), file_(std::move(file)) {}

  /// `where` names the referring element in errors ("meshes[0].primitives[1].attributes.POSITION").
  /// `types` lists the accepted types (empty: any).
  Floats ReadFloats(int accessor, const std::string& where, std::initializer_list<Type> types) const;
  /// Integer elements (indices, joints): unsigned byte/short/int only.
  std::vector<std::uint32_t> ReadUints(int accessor, const std::string& where, std::initializer_list<Type> types,
                                       int* components = nullptr) const;
  std::size_t Count(int accessor, const std::string& where) const;

  [[noreturn]] void Fail(const std::string& where, const std::string& message) const;

 private:
  const Accessor& Get(int accessor, const std::string& where) const;
  // Calls fn(element index, pointer to its first component) for every element, after checking bounds.
  template <class Fn>
  void ForEachElement(int accessor, const std::string& where, Fn&& fn) const;

  const Document& doc_;
  std::string file_;
};

}  // namespace exo::rig::gltf
