// libFuzzer target: glTF loading through exoskin's loader (exo/rig/offline/gltf.h: the document
// reader, required extensions, Draco/meshopt decompression and every check of LoadGltf). The
// input is written to a temporary file, `.glb` when it starts with the binary magic "glTF", else
// `.gltf`; external buffers it names are looked up beside it (an empty folder).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::filesystem::path dir = [] {
    std::filesystem::path d = std::filesystem::temp_directory_path() / ("exo-fuzz-gltf-" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  const bool glb = size >= 4 && std::memcmp(data, "glTF", 4) == 0;
  const std::filesystem::path file = dir / (glb ? "in.glb" : "in.gltf");
  if (std::FILE* f = std::fopen(file.c_str(), "wb")) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  } else {
    __builtin_trap();
  }
  try {
    exo::rig::GltfLoadOptions options;
    options.load_images = true;
    const exo::rig::LoadedCharacter c = exo::rig::LoadGltf(file, options);
    (void)exo::rig::SceneInfoJson(c);
  } catch (const exo::core::InputError&) {
  }
  std::filesystem::remove(file);
  return 0;
}
