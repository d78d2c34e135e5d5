// viewer/app/gltf_texture.h — the base colour of a glTF material, for display.
//
// exo_rig's loader does not decode images (the rig has no use for them), so the viewer reads
// materials[m].pbrMetallicRoughness (baseColorFactor, baseColorTexture → textures → images) from
// the file itself (glTF 2.0 §3.9.2): an image by `uri` (a file beside the glTF or a base64 data:
// URI) or by `bufferView` (the GLB's BIN chunk or a buffer's uri), decoded with stb_image.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace exo::viewer {

struct BaseColor {
  Eigen::Vector4f factor = Eigen::Vector4f::Ones();  ///< baseColorFactor, linear RGBA
  int width = 0, height = 0;                         ///< 0 when there is no texture
  std::vector<std::uint8_t> rgba;                    ///< width by height by 4, rows top first
  std::string warning;                               ///< why a texture named by the file is missing
};

/// The base colour of material `material` of a .gltf/.glb file; an untextured white base colour
/// when anything is missing (the reason in `warning`; never throws).
BaseColor ReadBaseColor(const std::filesystem::path& file, int material);

}  // namespace exo::viewer
