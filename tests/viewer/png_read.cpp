// The PNG reader of the viewer tests: stb_image (the Debian libstb-dev header), compiled here.
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#include <stb/stb_image.h>

#include "viewer_test_util.h"

namespace exo::test {

Image ReadPng(const std::filesystem::path& path) {
  Image im;
  int n = 0;
  unsigned char* data = stbi_load(path.string().c_str(), &im.width, &im.height, &n, 4);
  if (!data) return {};
  im.rgba.assign(data, data + static_cast<std::size_t>(im.width) * im.height * 4);
  stbi_image_free(data);
  return im;
}

}  // namespace exo::test
