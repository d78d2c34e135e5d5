// Writing the compiled rig (docs/asset.md).
#include "exo/rig/offline/rig_asset_write.h"

#include <algorithm>
#include <cstring>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "../rig_asset_format.h"
#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/error.h"

namespace exo::rig {

RigAsset MakeRigAsset(const Scene& scene, Rig rig) {
  RigAsset a;
  a.rig = std::move(rig);
  const std::size_t J = static_cast<std::size_t>(a.rig.skeleton.joint_count());
  a.node_of_joint.resize(J);
  for (std::size_t j = 0; j < J; ++j)
    a.node_of_joint[j] = scene.node_of_joint.size() == J ? scene.node_of_joint[j] : static_cast<std::int32_t>(j);
  a.animations = scene.animations;
  a.rest_weights = scene.rest_weights;
  return a;
}

std::vector<std::byte> RigAssetBytes(const RigAsset& asset) {
  RigAsset& x = const_cast<RigAsset&>(asset);  // the writer only reads it
  std::vector<asset::AssetWriter> sections(asset::kSectionCount);
  for (std::size_t i = 0; i < asset::kSectionCount; ++i) asset::IoSection(sections[i], i, x);
  const std::size_t table_end = kRigAssetHeaderSize + asset::kSectionCount * asset::kSectionEntrySize;
  std::vector<std::byte> out(table_end);
  auto put = [&](std::size_t at, const void* p, std::size_t n) { std::memcpy(out.data() + at, p, n); };
  for (std::size_t i = 0; i < asset::kSectionCount; ++i) {
    out.resize((out.size() + 7) / 8 * 8);  // zero padding to 8 bytes
    const std::uint64_t offset = out.size(), size = sections[i].bytes.size();
    out.insert(out.end(), sections[i].bytes.begin(), sections[i].bytes.end());
    const std::uint32_t tag = asset::TagValue(asset::kSections[i].tag), reserved = 0;
    const std::size_t e = kRigAssetHeaderSize + i * asset::kSectionEntrySize;
    put(e, &tag, 4);
    put(e + 4, &reserved, 4);
    put(e + 8, &offset, 8);
    put(e + 16, &size, 8);
  }
  put(0, kRigAssetMagic, 8);
  const std::uint32_t version = kRigAssetVersion, endian = kRigAssetEndianTag, header = kRigAssetHeaderSize,
                      count = asset::kSectionCount;
  const std::uint64_t size = out.size();
  put(8, &version, 4);
  put(12, &endian, 4);
  put(16, &header, 4);
  put(20, &count, 4);
  put(24, &size, 8);
  const std::uint64_t checksum = RigAssetChecksum(out);
  put(56, &checksum, 8);
  return out;
}

void WriteRigAsset(const std::filesystem::path& file, const RigAsset& asset) {
  std::string why;
  if (!asset.IsValid(&why)) throw core::InputError(file.string() + ": the compiled rig would be invalid: " + why);
  const std::vector<std::byte> bytes = RigAssetBytes(asset);
  core::WriteFileAtomically(file, std::string(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

RigAsset ReadRigAssetFile(const std::filesystem::path& file) {
  RigAsset a;
  std::string why;
  // Memory-mapped (what an engine would do); read into a buffer when the file cannot be mapped.
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  struct stat st {};
  if (fd >= 0 && ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0) {
    const std::size_t n = static_cast<std::size_t>(st.st_size);
    void* map = ::mmap(nullptr, n, PROT_READ, MAP_PRIVATE, fd, 0);
    ::close(fd);
    if (map != MAP_FAILED) {
      const bool ok = ReadRigAsset(std::span<const std::byte>(static_cast<const std::byte*>(map), n), &a, &why);
      ::munmap(map, n);
      if (!ok) throw core::InputError(file.string() + ": " + why);
      return a;
    }
  } else if (fd >= 0) {
    ::close(fd);
  }
  const std::string bytes = core::ReadFile(file);
  if (!ReadRigAsset(std::as_bytes(std::span<const char>(bytes.data(), bytes.size())), &a, &why))
    throw core::InputError(file.string() + ": " + why);
  return a;
}

Scene RigAssetScene(const RigAsset& asset) {
  Scene s;
  s.skeleton = asset.rig.skeleton;
  s.node_of_joint = asset.node_of_joint;
  std::int32_t nodes = 0;
  for (std::int32_t n : asset.node_of_joint) nodes = std::max(nodes, n + 1);
  s.joint_of_node.assign(static_cast<std::size_t>(nodes), -1);
  for (std::size_t j = 0; j < asset.node_of_joint.size(); ++j)
    s.joint_of_node[static_cast<std::size_t>(asset.node_of_joint[j])] = static_cast<std::int32_t>(j);
  s.animations = asset.animations;
  s.rest_weights = asset.rest_weights;
  return s;
}

}  // namespace exo::rig
