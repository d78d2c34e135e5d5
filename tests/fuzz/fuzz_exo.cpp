// libFuzzer target: the compiled rig (`.exo`, exo/rig/rig_asset.h): ReadRigAsset trusts nothing.
// The checksum in the header is recomputed over the mutated bytes first (a random change would
// otherwise stop at the checksum), then a file the reader accepts is used the way an engine does:
// one instance, every animation sampled, one evaluation.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <vector>

#include "exo/core/parallel.h"
#include "exo/rig/rig.h"
#include "exo/rig/rig_asset.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // An exact-size heap copy, so ASan sees a read past the end of the file.
  std::vector<std::byte> bytes(size);
  if (size > 0) std::memcpy(bytes.data(), data, size);
  if (size >= exo::rig::kRigAssetHeaderSize) {
    const std::uint64_t sum = exo::rig::RigAssetChecksum(bytes);
    for (int i = 0; i < 8; ++i) bytes[56 + i] = static_cast<std::byte>(sum >> (8 * i));
  }
  exo::rig::RigAsset asset;
  std::string why;
  if (!exo::rig::ReadRigAsset(bytes, &asset, &why)) {
    if (why.empty()) __builtin_trap();  // a rejection always names a reason
    return 0;
  }
  exo::core::SerialRunner serial;
  exo::rig::RigInstance instance;
  instance.Resize(asset.rig);
  std::vector<float> weights = asset.rest_weights;
  for (const exo::rig::Animation& a : asset.animations) {
    instance.SetRest(asset.rig);
    for (float t : {0.0f, 0.5f * a.duration, a.duration})
      (void)exo::rig::SamplingJob{&a, t, nullptr, instance.locals, weights}.Run();
  }
  instance.SetRest(asset.rig);
  (void)exo::rig::EvaluateRig(asset.rig, instance, 1.0 / 30.0, serial);
  return 0;
}
