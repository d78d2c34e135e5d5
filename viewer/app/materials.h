// viewer/app/materials.h — the glTF materials of a loaded character, ready to draw.
//
// exo_rig's loader reads every material (rig::GltfMaterial: base colour factor and texture with
// KHR_texture_transform, alpha mode and cutoff, double-sidedness), texture (image + sampler) and,
// with GltfLoadOptions::load_images, the encoded bytes of every image. This decodes the images
// that base colour textures use (stb_image) and turns each material into what the renderer takes:
// a linear RGBA factor, a texture, the texture transform as a 3×3 matrix, the alpha mode.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "exo/rig/offline/gltf.h"

namespace exo::viewer {

/// A decoded base colour texture with its glTF sampler (GL enums; −1: unset).
struct DisplayTexture {
  int width = 0, height = 0;       ///< 0 when the image is missing or could not be decoded
  std::vector<std::uint8_t> rgba;  ///< width by height by 4, sRGB, rows top first
  int mag_filter = -1, min_filter = -1, wrap_s = 10497, wrap_t = 10497;
};

struct DisplayMaterial {
  Eigen::Vector4f base_color = Eigen::Vector4f::Ones();  ///< baseColorFactor, linear RGBA
  int texture = -1;  ///< index into DisplayMaterials::textures, or −1
  int texcoord = 0;  ///< the TEXCOORD_n set the texture samples
  /// uv' = M · (uv, 1): KHR_texture_transform's T · R · S (identity without it).
  Eigen::Matrix3f uv_transform = Eigen::Matrix3f::Identity();
  rig::AlphaMode alpha_mode = rig::AlphaMode::kOpaque;
  float alpha_cutoff = 0.5f;
  bool double_sided = false;
  bool unlit = false;  ///< KHR_materials_unlit: the base colour as is, no lighting
};

struct DisplayMaterials {
  std::vector<DisplayMaterial> materials;  ///< one per glTF material, in file order
  std::vector<DisplayTexture> textures;    ///< one per glTF texture (empty ones unused or unreadable)
  std::vector<std::string> warnings;       ///< images that could not be read or decoded, once each
};

/// glTF's default material (§3.9.6): white, opaque, single-sided.
inline DisplayMaterial DefaultMaterial() { return {}; }

/// The drawing form of `character`'s materials (loaded with images for their textures). Never
/// throws: a texture that cannot be read is drawn untextured, the reason in `warnings`.
DisplayMaterials ReadDisplayMaterials(const rig::LoadedCharacter& character);

/// The matrix of uv' = offset + R(rotation) · (scale ∘ uv), R(r) = [cos r, sin r; −sin r, cos r].
Eigen::Matrix3f TextureTransform(const rig::GltfTextureRef& ref);

}  // namespace exo::viewer
