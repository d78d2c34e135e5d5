// exo/rig/offline/rig_asset_write.h — writing the compiled runtime rig (`.exo`, docs/asset.md;
// the reader is the runtime's exo/rig/rig_asset.h).
#pragma once

#include <cstddef>
#include <filesystem>
#include <vector>

#include "exo/rig/rig.h"
#include "exo/rig/rig_asset.h"
#include "exo/rig/scene.h"

namespace exo::rig {

/// The asset of a rig bound to `scene`: the rig, the scene's node indices of its joints, its
/// animations and its rest morph weights.
RigAsset MakeRigAsset(const Scene& scene, Rig rig);

/// The file's bytes: header, section table, sections (8-byte aligned), checksum. Writes what it
/// is given without validating it (tests write hostile files through it); compile validates first.
std::vector<std::byte> RigAssetBytes(const RigAsset& asset);

/// Validates the asset (RigAsset::IsValid) and writes it atomically.
/// @throws core::InputError naming the file (an invalid asset, or a failed write).
void WriteRigAsset(const std::filesystem::path& file, const RigAsset& asset);

/// Reads a compiled rig file: ReadRigAsset over the file memory-mapped (its bytes read into a
/// buffer when it cannot be mapped).
/// @throws core::InputError "file: section \"blend\": ..." when it is not a valid compiled rig.
RigAsset ReadRigAssetFile(const std::filesystem::path& file);

/// A scene with what posing a compiled rig needs (exo pose CHAR.exo): the skeleton, its node
/// maps, the animations and rest weights; no meshes or skins.
Scene RigAssetScene(const RigAsset& asset);

}  // namespace exo::rig
