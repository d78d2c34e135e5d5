// exo/rig/offline/rig_file.h — the rig file `NAME.rig.json` (docs/rig.md): a RigDefinition on disk.
//
// The file names its character by a path relative to the rig file and the SHA-256 of that file's
// bytes, its joints by glTF node name or nodes[N] (node_names.h), and holds every field of every layer kind. Reading checks
// everything that can be checked without the character (types, finite numbers, ranges, unknown
// fields, closed cages, control point counts); LoadRigFile then loads the character, checks its
// hash and binds the rig, which checks the joints and the skin each layer reaches. Every error is a
// core::InputError naming the file and the JSON path (`rig.json: layers[3].joint: no node named
// "forearm_L"`).
#pragma once

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "exo/core/parallel.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_definition.h"
#include "exo/rig/rig.h"

namespace exo::rig {

/// SHA-256 (FIPS 180-4) of `bytes` as 64 lowercase hex digits.
std::string Sha256Hex(std::string_view bytes);
/// SHA-256 of a file's bytes; InputError naming the file when it cannot be read.
std::string Sha256FileHex(const std::filesystem::path& file);

/// The rig file's JSON text (2-space indented, numbers that read back to the same doubles).
/// Only the fields of each layer's kind are written; optional fields at their defaults are left out.
std::string RigDefinitionToJson(const RigDefinition& definition);
/// One layer's JSON as the rig file writes it (`layers[i]`).
std::string LayerDefinitionToJson(const LayerDef& layer);
/// Parses and checks a rig file's text; `source` names it in errors and becomes definition.source.
/// @throws core::InputError "source: json.path: message".
RigDefinition ParseRigDefinition(std::string_view text, const std::string& source);
/// Reads and checks a rig file (ParseRigDefinition of its bytes). The character path stays as
/// written (relative to the file's folder): see RigCharacterPath.
RigDefinition ReadRigFile(const std::filesystem::path& file);
/// Writes a rig file atomically (the old file stays when anything fails).
void WriteRigFile(const std::filesystem::path& file, const RigDefinition& definition);

/// The character's path: definition.character resolved against the rig file's folder.
std::filesystem::path RigCharacterPath(const std::filesystem::path& rig_file, const RigDefinition& definition);

/// Checks every joint name of the definition against the scene, enabled layers or not (layer joints,
/// end joints, chains, attachments, drivers, correctives).
/// @throws core::InputError naming definition.source and the JSON path.
void CheckRigJoints(const RigDefinition& definition, const Scene& scene);

struct RigFileOptions {
  /// Bind even when the character's SHA-256 differs from the one the rig file names (a warning).
  bool allow_changed_character = false;
  /// The character to bind instead of the one the file names (`exo pose CHAR.glb --rig R.json`);
  /// its hash is checked the same way. Empty: the file's.
  std::filesystem::path character;
};

/// A rig file bound to its character.
struct LoadedRig {
  RigDefinition definition;
  LoadedCharacter character;
  Rig rig;
  RigBuildSummary summary;
  std::vector<std::string> warnings;  ///< the glTF loader's, and a changed character's
};

/// Reads the rig file, loads its character, checks its SHA-256, checks the joints and binds.
/// @throws core::InputError naming the rig file (or the glTF) and the place.
LoadedRig LoadRigFile(const std::filesystem::path& file, const RigFileOptions& options, core::TaskRunner& runner);

}  // namespace exo::rig

namespace exo::rig {

/// What `exo rig init` builds (docs/rig.md, "An automatic rig").
struct RigInitOptions {
  /// Only these joints get layers (references: glTF node names or nodes[N]); empty: every joint.
  std::vector<std::string> joints;
  /// A layer needs at least this many skin vertices it owns (skin weight of its bones > ½).
  std::size_t min_vertices = 8;
  /// A Catmull-Clark cage at every joint with several skinned children (`exo rig init --no-cages`:
  /// false).
  bool cages = true;
};

/// An automatic rig of a character: a joint lattice at every joint between a skinned parent bone and
/// one skinned child bone, a bone lattice on every long bone (the middle of the bone; oriented
/// boxes around the vertices the bone dominates, with a margin), a polyline on every chain of ≥ 4
/// short bones (tails), and a cage (an oriented box, level 1) at every joint with several skinned children
/// around the skin the joint and the first part of its children dominate; resolution from the local
/// vertex spacing. Layers the builder refuses are
/// left out, each with a line in `report`. The character path and hash are left to the caller.
RigDefinition InitRig(const Scene& scene, const RigInitOptions& options, std::vector<std::string>* report,
                      core::TaskRunner& runner);

}  // namespace exo::rig
