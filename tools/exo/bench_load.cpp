// The rig-load suite of `exo bench --character CHAR.glb`: loading a character's rig from its
// sources (glTF + rig file JSON + binding, what `exo pose CHAR.glb --rig R.json` does) against
// loading its compiled rig (`.exo`, docs/asset.md). The rig is `exo rig init`'s, written with the
// compiled file into a temporary folder.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "bench.h"
#include "exo/core/offline/atomic_file.h"
#include "exo/core/parallel.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/rig_asset_write.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"
#include "exo/rig/rig_asset.h"

namespace exo::cli {

void RunRigLoadBenchmarks(const BenchOptions& o, std::vector<nlohmann::json>& results) {
  if (o.character.empty()) {
    if (o.verbose) std::fprintf(stderr, "rig-load: skipped (give a character: exo bench --filter rig-load --character CHAR.glb)\n");
    return;
  }
  namespace fs = std::filesystem;
  const fs::path glb = fs::absolute(o.character);
  const fs::path dir = fs::temp_directory_path() / ("exo-bench-rig-load-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path rig_file = dir / "character.rig.json", exo = dir / "character.exo";
  core::ThreadPool setup_pool(0);
  {
    const rig::LoadedCharacter c = rig::LoadGltf(glb);
    rig::RigDefinition def = rig::InitRig(c.scene, {}, nullptr, setup_pool);
    def.character = glb;
    def.character_sha256 = rig::Sha256FileHex(glb);
    rig::WriteRigFile(rig_file, def);
    rig::LoadedRig loaded = rig::LoadRigFile(rig_file, {}, setup_pool);
    rig::WriteRigAsset(exo, rig::MakeRigAsset(loaded.character.scene, std::move(loaded.rig)));
  }
  const std::string bytes = core::ReadFile(exo);
  rig::RigAsset probe;
  std::string why;
  if (!rig::ReadRigAsset(std::as_bytes(std::span<const char>(bytes.data(), bytes.size())), &probe, &why))
    throw std::runtime_error("rig-load: the compiled rig does not read back: " + why);
  // The compiled rig: the file read and validated, and from bytes already in memory (mmap-like).
  const double from_file = MedianSeconds(o.repeats, [&] { (void)rig::ReadRigAssetFile(exo); });
  const double from_memory = MedianSeconds(o.repeats, [&] {
    rig::RigAsset a;
    rig::ReadRigAsset(std::as_bytes(std::span<const char>(bytes.data(), bytes.size())), &a, nullptr);
  });
  for (int threads : o.threads) {
    core::ThreadPool pool(threads);
    const double source = MedianSeconds(o.repeats, [&] { (void)rig::LoadRigFile(rig_file, {}, pool); });
    nlohmann::json r = {{"kernel", "rig-load"},
                        {"character", glb.filename().string()},
                        {"vertices", probe.rig.vertex_count},
                        {"layers", probe.rig.layers.size()},
                        {"file_bytes", bytes.size()},
                        {"threads", threads},
                        {"source_ms", source * 1e3},
                        {"compiled_ms", from_file * 1e3},
                        {"compiled_from_memory_ms", from_memory * 1e3},
                        {"speedup", source / from_file}};
    if (o.verbose)
      std::fprintf(stderr, "%-40s glTF + rig JSON + bind %8.2f ms, compiled %6.3f ms (%.3f ms from memory): %.0f x\n",
                   ("rig-load " + glb.filename().string() + " threads=" + std::to_string(threads)).c_str(), source * 1e3,
                   from_file * 1e3, from_memory * 1e3, source / from_file);
    results.push_back(r);
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

}  // namespace exo::cli
