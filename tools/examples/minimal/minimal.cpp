// The smallest engine integration of the exoskin runtime (exoskin::rig alone: no glTF, no JSON):
// load a compiled rig (`exo rig compile`, docs/asset.md), make one instance, sample an animation
// at a time, evaluate the frame, print a few positions and a checksum of all of them.
//   minimal CHAR.exo [ANIMATION_INDEX [SECONDS [POSITIONS.obj]]]   (an index past the last: the rest pose)
// POSITIONS.obj gets every position as an OBJ `v` line, as `exo pose CHAR.exo` writes them.
#include <exo/core/parallel.h>
#include <exo/rig/rig_asset.h>

#include <charconv>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <span>
#include <string>
#include <string_view>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) return std::fprintf(stderr, "usage: minimal CHAR.exo [ANIMATION [SECONDS [OUT.obj]]]\n"), 2;
  // Once per character: read and validate the file (every count and index checked), then share
  // asset.rig read-only between any number of instances and threads.
  std::ifstream file(argv[1], std::ios::binary);
  const std::vector<char> bytes{std::istreambuf_iterator<char>(file), std::istreambuf_iterator<char>()};
  exo::rig::RigAsset asset;
  std::string why;
  if (!exo::rig::ReadRigAsset(std::as_bytes(std::span(bytes)), &asset, &why))
    return std::fprintf(stderr, "%s: %s\n", argv[1], why.c_str()), 2;
  // Once per instance: size its buffers; a frame allocates nothing after this.
  exo::rig::RigInstance instance;
  instance.Resize(asset.rig);
  std::vector<float> weights = asset.rest_weights;
  exo::core::ThreadPool pool(2);  // or the engine's job system behind exo::core::TaskRunner
  // Per frame: the rest pose, the animation sampled over it, then the rig (dt: seconds since the
  // last frame, 0 here: no secondary motion history).
  const std::size_t a = argc > 2 ? std::strtoul(argv[2], nullptr, 10) : 0;
  const float t = argc > 3 ? std::strtof(argv[3], nullptr) : 0.0f;
  instance.SetRest(asset.rig);
  if (a < asset.animations.size() && !exo::rig::SamplingJob{&asset.animations[a], t, nullptr, instance.locals, weights}.Run())
    return std::fprintf(stderr, "animation %zu does not fit the skeleton\n", a), 1;
  if (!exo::rig::EvaluateRig(asset.rig, instance, 0.0, pool)) return std::fprintf(stderr, "evaluation failed\n"), 1;
  // instance.positions() and instance.normals(): #V world-space results, ready to upload.
  std::uint64_t hash = 0xcbf29ce484222325ull;  // FNV-1a 64 over the positions' bytes
  for (const exo::core::Vec3f& p : instance.positions())
    for (std::size_t i = 0; i < sizeof p; ++i) hash = (hash ^ reinterpret_cast<const unsigned char*>(p.data())[i]) * 0x100000001b3ull;
  std::printf("%zu vertices, animation %zu at %g s, checksum %016llx\n", instance.positions().size(), a, t,
              static_cast<unsigned long long>(hash));
  for (std::size_t v = 0; v < 3 && v < instance.positions().size(); ++v)
    std::printf("v%zu %g %g %g\n", v, instance.positions()[v].x(), instance.positions()[v].y(), instance.positions()[v].z());
  if (argc > 4) {  // every position in the shortest form that reads back to the same float
    std::ofstream out(argv[4]);
    char s[32];
    for (const exo::core::Vec3f& p : instance.positions()) {
      out << 'v';
      for (float c : {p.x(), p.y(), p.z()}) out << ' ' << std::string_view(s, std::to_chars(s, s + sizeof s, c).ptr);
      out << '\n';
    }
  }
  return 0;
}
