#include "exo/rig/offline/gltf.h"

#include "exo/core/offline/error.h"

namespace exo::rig {

Scene LoadGltf(const std::filesystem::path& file, const GltfLoadOptions&) {
  throw core::InputError(file.string() + ": glTF loading is not implemented yet");
}

nlohmann::json SceneInfoJson(const Scene&) { return {}; }

}  // namespace exo::rig
