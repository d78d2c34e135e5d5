// exo/rig/offline/gltf.h — glTF 2.0 import (.gltf with external or embedded buffers, .glb).
//
// LoadGltf reads the whole file into a rig::Scene (exo/rig/scene.h): every node (parents first,
// the default scene's depth-first order first), all meshes with all primitives, skins (inverse
// bind matrices default to the identity), animations and morph targets. It checks what the
// runtime relies on and throws core::InputError naming the file and the glTF element for
// anything else: `CesiumMan.gltf: skins[0].joints[40]: node 97 does not exist`, cycles in the node
// graph, accessors outside their buffers, bad JSON, truncated buffers. Weights that do not sum to
// 1 are normalised with one warning per primitive counting the vertices; all-zero weights bind the
// vertex to its first joint (also a warning). Warnings go to Scene::warnings.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>

#include "exo/rig/scene.h"

namespace exo::rig {

struct GltfLoadOptions {
  /// Decode images (not needed by the rig; off keeps loading fast and independent of codecs).
  bool load_images = false;
};

/// @throws core::InputError naming the file and the element.
Scene LoadGltf(const std::filesystem::path& file, const GltfLoadOptions& options = {});

/// The facts `exo info --json` prints: scenes, nodes, meshes (per primitive: vertices, triangles,
/// morph_targets), skins (joints, root), animations (name, duration, channels, interpolations).
nlohmann::json SceneInfoJson(const Scene& scene);

}  // namespace exo::rig
