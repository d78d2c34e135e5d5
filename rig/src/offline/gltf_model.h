// Internal to exo_rig_offline: reading a tinygltf::Model and its accessors with checked bounds.
// tinygltf appears only in exo_rig_offline's .cpp files and this private header.
#pragma once

#include <tiny_gltf.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace exo::rig::gltf {

/// Parses a .gltf or .glb (told apart by the GLB magic). Images are not decoded: with
/// keep_image_bytes their encoded bytes are kept in Image::image (as_is), else dropped.
/// @throws core::InputError "<file>: <tinygltf's message>".
tinygltf::Model ReadModel(const std::filesystem::path& file, bool keep_image_bytes,
                          std::vector<std::string>* warnings);

/// An accessor's elements as floats (normalised integers mapped to [0,1] / [-1,1] as glTF says),
/// sparse substitution applied. `count` elements of `components` floats.
struct Floats {
  std::vector<float> values;
  std::size_t count = 0;
  int components = 0;
};

class AccessorReader {
 public:
  AccessorReader(const tinygltf::Model& model, std::string file) : model_(model), file_(std::move(file)) {}

  /// `where` names the referring element in errors ("meshes[0].primitives[1].attributes.POSITION").
  /// `types` lists the accepted TINYGLTF_TYPE_* (empty: any).
  Floats ReadFloats(int accessor, const std::string& where, std::initializer_list<int> types) const;
  /// Integer elements (indices, joints): unsigned byte/short/int only.
  std::vector<std::uint32_t> ReadUints(int accessor, const std::string& where, std::initializer_list<int> types,
                                       int* components = nullptr) const;
  std::size_t Count(int accessor, const std::string& where) const;

  [[noreturn]] void Fail(const std::string& where, const std::string& message) const;

 private:
  const tinygltf::Accessor& Get(int accessor, const std::string& where) const;
  // Calls fn(element index, pointer to its first component) for every element, after checking bounds.
  template <class Fn>
  void ForEachElement(int accessor, const std::string& where, Fn&& fn) const;

  const tinygltf::Model& model_;
  std::string file_;
};

}  // namespace exo::rig::gltf
