#include "app/materials.h"

#include <stb/stb_image.h>

#include <algorithm>
#include <cmath>

namespace exo::viewer {

Eigen::Matrix3f TextureTransform(const rig::GltfTextureRef& ref) {
  const float c = std::cos(ref.rotation), s = std::sin(ref.rotation);
  Eigen::Matrix3f m;
  m << c * ref.scale.x(), s * ref.scale.y(), ref.offset.x(),  //
      -s * ref.scale.x(), c * ref.scale.y(), ref.offset.y(),  //
      0.0f, 0.0f, 1.0f;
  return m;
}

DisplayMaterials ReadDisplayMaterials(const rig::LoadedCharacter& character) {
  DisplayMaterials out;
  const std::string file = character.file.string();
  out.textures.resize(character.textures.size());
  std::vector<bool> decoded(character.textures.size(), false);
  auto decode = [&](int t) {
    if (t < 0 || t >= static_cast<int>(character.textures.size()) || decoded[static_cast<std::size_t>(t)]) return;
    decoded[static_cast<std::size_t>(t)] = true;
    const rig::GltfTexture& gt = character.textures[static_cast<std::size_t>(t)];
    DisplayTexture& dt = out.textures[static_cast<std::size_t>(t)];
    dt.mag_filter = gt.mag_filter;
    dt.min_filter = gt.min_filter;
    dt.wrap_s = gt.wrap_s;
    dt.wrap_t = gt.wrap_t;
    if (gt.image < 0 || gt.image >= static_cast<int>(character.images.size())) {
      out.warnings.push_back(file + ": textures[" + std::to_string(t) + "]: no image; drawn untextured");
      return;
    }
    const rig::GltfImage& im = character.images[static_cast<std::size_t>(gt.image)];
    const std::string where = file + ": images[" + std::to_string(gt.image) + "]: ";
    if (im.bytes.empty()) {
      // Said once: not again when the loader has said why (a missing file, say).
      const std::string image = "images[" + std::to_string(gt.image) + "]";
      const bool said = std::any_of(character.warnings.begin(), character.warnings.end(),
                                    [&](const std::string& w) { return w.find(image) != std::string::npos; });
      if (!said) out.warnings.push_back(where + "cannot be read; drawn untextured");
      return;
    }
    int w = 0, h = 0, n = 0;
    unsigned char* pixels =
        stbi_load_from_memory(im.bytes.data(), static_cast<int>(im.bytes.size()), &w, &h, &n, 4);
    if (!pixels) {
      out.warnings.push_back(where + "cannot be decoded (" + stbi_failure_reason() + "); drawn untextured");
      return;
    }
    dt.width = w;
    dt.height = h;
    dt.rgba.assign(pixels, pixels + static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 4);
    stbi_image_free(pixels);
  };
  for (const rig::GltfMaterial& m : character.materials) {
    DisplayMaterial d;
    d.base_color = m.base_color_factor;
    if (m.base_color_texture.texture >= 0) {
      decode(m.base_color_texture.texture);
      if (out.textures[static_cast<std::size_t>(m.base_color_texture.texture)].width > 0)
        d.texture = m.base_color_texture.texture;
      d.texcoord = m.base_color_texture.texcoord;
      d.uv_transform = TextureTransform(m.base_color_texture);
    }
    d.alpha_mode = m.alpha_mode;
    d.alpha_cutoff = m.alpha_cutoff;
    d.double_sided = m.double_sided;
    d.unlit = m.unlit;
    out.materials.push_back(d);
  }
  return out;
}

}  // namespace exo::viewer
