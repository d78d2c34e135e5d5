// tools/exo/character_args.h — what the character commands (pose, bake, quality) share: reading
// the character (and its rig), choosing the animation and the skinning from the arguments.
// Defined in cmd_pose.cpp.
#pragma once

#include <cstdint>
#include <string>

#include "exo/core/parallel.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/rig_file.h"

namespace exo::cli {

/// The index of animation `key` (a name or an index); `given` false: the first animation, or -1
/// when there is none. @throws core::InputError listing the animations when there is no `key`.
std::int32_t ResolveAnimation(const rig::LoadedCharacter& character, const std::string& key, bool given);
/// The same for a scene read from `file` (a compiled rig's).
std::int32_t ResolveAnimation(const rig::Scene& scene, const std::string& file, const std::string& key, bool given);

/// "dqs" → dual quaternion skinning, anything else → linear blend skinning.
rig::SkinningMethod ParseSkinning(const std::string& s);

/// The character of `file` and, when `rig_file` is not empty, the rig of that file bound to it
/// (`allow_changed`: bind even when the character's SHA-256 differs). Load warnings are printed
/// on stderr. @throws core::InputError.
rig::LoadedRig LoadCharacterAndRig(const std::string& file, const std::string& rig_file, bool allow_changed,
                                   core::TaskRunner& runner);

/// True for a compiled rig's file name (NAME.exo, docs/asset.md). Defined in cmd_rig.cpp.
bool IsCompiledRig(const std::string& file);

}  // namespace exo::cli
