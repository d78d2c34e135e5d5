// exo/rig/offline/gltf.h — glTF 2.0 import (.gltf with external or embedded buffers, .glb).
//
// LoadGltf reads the whole file into a LoadedCharacter: the runtime rig::Scene (exo/rig/scene.h:
// every node, parents first, the default scene's depth-first order first; all meshes with all
// primitives, skins, animations and morph targets), and beside it what only loading knows: the
// file, the warnings, and the materials, textures and images as plain structs for drawing.
// It checks what the runtime relies on and throws core::InputError naming the file and the glTF
// element for anything else: `CesiumMan.gltf: skins[0].joints[40]: node 97 does not exist`,
// cycles in the node graph, accessors outside their buffers, bad JSON, truncated buffers. Weights
// that do not sum to 1 are normalised with one warning per primitive counting the vertices;
// all-zero weights bind the vertex to its first joint (also a warning).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "exo/core/offline/obj.h"
#include "exo/rig/scene.h"

namespace exo::rig {

struct GltfLoadOptions {
  /// Keep the encoded bytes of images (GltfImage::bytes; not needed by the rig).
  bool load_images = false;
};

/// How a material reads one texture: glTF's textureInfo, with KHR_texture_transform applied as
///   uv' = offset + R(rotation) · (scale ∘ uv),   R(r) = [cos r, sin r; −sin r, cos r]
/// (the extension's matrix T · R · S; identity when the extension is absent).
struct GltfTextureRef {
  std::int32_t texture = -1;  ///< index into LoadedCharacter::textures, -1: none
  std::int32_t texcoord = 0;  ///< the TEXCOORD_n set it samples (the transform's texCoord when given)
  Eigen::Vector2f offset = Eigen::Vector2f::Zero();
  float rotation = 0.0f;  ///< radians
  Eigen::Vector2f scale = Eigen::Vector2f::Ones();
  bool has_transform = false;  ///< KHR_texture_transform was given
};

enum class AlphaMode { kOpaque, kMask, kBlend };

/// What drawing a primitive as authored needs from its glTF material (metallic-roughness core
/// plus KHR_texture_transform and KHR_materials_unlit; other material extensions are not read).
struct GltfMaterial {
  std::string name;
  Eigen::Vector4f base_color_factor = Eigen::Vector4f::Ones();  ///< linear RGBA
  GltfTextureRef base_color_texture;  ///< sRGB RGBA, multiplied by the factor
  float metallic_factor = 1.0f, roughness_factor = 1.0f;
  GltfTextureRef normal_texture;      ///< tangent-space normal map, or texture −1
  float normal_scale = 1.0f;
  Eigen::Vector3f emissive_factor = Eigen::Vector3f::Zero();
  AlphaMode alpha_mode = AlphaMode::kOpaque;
  float alpha_cutoff = 0.5f;  ///< used by kMask
  bool double_sided = false;
  bool unlit = false;         ///< KHR_materials_unlit
};

/// A glTF texture: an image and its sampler (GL enums as glTF stores them; −1: unset, which
/// glTF leaves to the viewer; wraps default to REPEAT 10497).
struct GltfTexture {
  std::int32_t image = -1;  ///< index into LoadedCharacter::images, -1: none usable
  std::int32_t mag_filter = -1, min_filter = -1;
  std::int32_t wrap_s = 10497, wrap_t = 10497;
};

struct GltfImage {
  std::string name;
  std::string mime_type;              ///< "image/png", "image/jpeg", ... (from the uri's suffix when absent)
  std::vector<unsigned char> bytes;   ///< encoded bytes, when GltfLoadOptions::load_images (empty if unreadable)
};

/// A loaded glTF file: the runtime scene and what only the loader knows.
struct LoadedCharacter {
  Scene scene;
  std::filesystem::path file;             ///< where it was loaded from
  std::vector<GltfMaterial> materials;    ///< glTF materials in file order (Primitive::material)
  std::vector<GltfTexture> textures;      ///< glTF textures in file order
  std::vector<GltfImage> images;          ///< glTF images in file order
  std::vector<std::string> warnings;      ///< what the loader fixed (normalised weights, ...)
};

/// @throws core::InputError naming the file and the element.
LoadedCharacter LoadGltf(const std::filesystem::path& file, const GltfLoadOptions& options = {});

/// The facts `exo info --json` prints: scenes, nodes, meshes (per primitive: vertices, triangles,
/// morph_targets, attributes, material), materials, skins (joints, root), animations (name,
/// duration, channels, interpolations), warnings.
nlohmann::json SceneInfoJson(const LoadedCharacter& character);

/// `mesh` (PosedMesh's layout: the primitives of every instance one after the other) as an OBJ
/// file holds it: an `o NODE_pK` group at the first face of each primitive K of each instance.
core::ObjMesh SceneObjMesh(const Scene& scene, core::Mesh mesh);

}  // namespace exo::rig
