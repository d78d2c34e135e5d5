// exo/rig/rig_asset.h — the compiled runtime rig (`.exo`, docs/asset.md): everything an engine
// needs to animate and deform a character — skeleton, skin, every layer's bound table, drivers,
// muscles, contacts, the blend table and the animations — in one binary file, read without glTF
// or JSON.
//
// The file is a 64-byte header (magic, format version, endianness tag, sizes, one FNV-1a 64
// checksum of every other byte of the file), a section table, and the sections, each a sequence of
// little-endian scalars and counted arrays (docs/asset.md lists them field by field). The writer
// is offline (exo/rig/offline/rig_asset_write.h); the reader is here, in the runtime.
//
// ReadRigAsset reads from a span of bytes (a buffer the caller read, or a memory-mapped file) and
// trusts nothing in it: the checksum, the header and section table, every count against the bytes
// left before anything is allocated, every float finite, every index and offset in range (offsets
// never decreasing), and finally Rig::IsValid. A file that fails is rejected with a reason naming
// the section and the place (`section "blend": offsets decrease at 17`); no byte outside the span
// is ever read, no exception is thrown.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "exo/rig/animation.h"
#include "exo/rig/rig.h"

namespace exo::rig {

/// The file's first 8 bytes.
inline constexpr char kRigAssetMagic[8] = {'\x89', 'E', 'X', 'O', '\r', '\n', '\x1a', '\n'};
/// The format version this build reads and writes (a file of any other version is rejected,
/// naming both).
inline constexpr std::uint32_t kRigAssetVersion = 5;  // 2: pose-space correctives; 3: contacts' volume tolerance; 4: compressed cage tables; 5: their int16 regions
/// Written as a native u32 by a little-endian writer; read back as 0x04030201 on a big-endian
/// machine or from a byte-swapped file.
inline constexpr std::uint32_t kRigAssetEndianTag = 0x01020304u;
inline constexpr std::size_t kRigAssetHeaderSize = 64;

/// A compiled character: the rig and what the engine needs to pose it.
struct RigAsset {
  Rig rig;
  /// #J glTF node index of each joint (pose files and rig files refer to joints as `nodes[N]`).
  core::Table<std::int32_t> node_of_joint;
  /// The character's animations (channels address rig.skeleton's joints).
  core::Table<Animation> animations;
  /// Morph weights at rest, in the layout animations' `weights` channels address
  /// (AnimationChannel::weights_offset). The rig itself deforms no morph targets; sampling needs them.
  core::Table<float> rest_weights;

  /// Rig::IsValid plus the asset's own tables (node indices, animations against the skeleton and
  /// the weights).
  bool IsValid(std::string* error) const;
};

/// The checksum header bytes 56..63 hold (0 when size < 64): FNV-1a 64 (offset basis
/// 0xcbf29ce484222325, prime 0x100000001b3) over the file's little-endian 64-bit words except
/// word 7 (the checksum itself), the last word padded with zeros, in 4 interleaved lanes (stream
/// word w goes to lane w mod 4), then the 4 lane values and the file's length folded into one
/// hash the same way (docs/asset.md). Any change confined to one 64-bit word is detected.
std::uint64_t RigAssetChecksum(std::span<const std::byte> file);

/// The format version a file's header names (0 when the span is shorter than a header or the
/// magic differs).
std::uint32_t RigAssetFileVersion(std::span<const std::byte> file);

/// Reads and validates a compiled rig. On failure returns false, leaves *out unspecified, and
/// puts the reason in *error (when not null). Every table is placed in one block (Rig::storage,
/// one allocation; names longer than std::string keeps in place add one each) that the rig's
/// core::Tables view (docs/asset.md, "One allocation").
bool ReadRigAsset(std::span<const std::byte> file, RigAsset* out, std::string* error);

}  // namespace exo::rig
