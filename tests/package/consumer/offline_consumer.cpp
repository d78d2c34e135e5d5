// A pipeline tool against the installed offline libraries: reads an OBJ and a deformer spec,
// binds and applies the stack (exoskin::core_offline: nlohmann-json, CGAL, OpenSubdiv), and loads a
// one-triangle glTF it writes itself (exoskin::rig_offline). Usage:
//   offline_consumer MESH.obj SPEC.json SCRATCH_DIR
#include <exo/core/offline/deformer.h>
#include <exo/core/offline/error.h>
#include <exo/core/offline/obj.h>
#include <exo/core/version.h>
#include <exo/rig/offline/gltf.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: offline_consumer MESH.obj SPEC.json SCRATCH_DIR\n");
    return 2;
  }
  int failures = 0;
  auto check = [&](bool ok, const char* what) {
    std::printf("%s: %s\n", ok ? "ok" : "FAILED", what);
    if (!ok) ++failures;
  };
  try {
    const exo::core::Mesh rest = exo::core::ReadObj(argv[1]);
    exo::core::DeformStack stack = exo::core::LoadDeformStack(argv[2]);
    exo::core::ThreadPool pool(2);
    const exo::core::Mesh deformed = stack.Run(rest, pool);
    check(deformed.positions.rows() == rest.positions.rows() && rest.positions.rows() > 0,
          "the deformed mesh keeps its vertices");
    const double moved = (deformed.positions - rest.positions).rowwise().norm().maxCoeff();
    check(moved > 1e-3, "the spec's deformers move the mesh");
    std::printf("%td vertices, %zu deformers, largest displacement %.4f\n", rest.positions.rows(),
                stack.deformers.size(), moved);

    // One triangle: positions (0,0,0), (1,0,0), (0,1,0) in an external buffer.
    const std::filesystem::path dir = argv[3];
    std::filesystem::create_directories(dir);
    const std::array<float, 9> xyz = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    std::ofstream(dir / "triangle.bin", std::ios::binary)
        .write(reinterpret_cast<const char*>(xyz.data()), sizeof(xyz));
    std::ofstream(dir / "triangle.gltf") << R"({
  "asset": {"version": "2.0"},
  "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"name": "tri", "mesh": 0}],
  "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
  "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                 "min": [0, 0, 0], "max": [1, 1, 0]}],
  "bufferViews": [{"buffer": 0, "byteLength": 36}],
  "buffers": [{"uri": "triangle.bin", "byteLength": 36}]
})";
    const exo::rig::Scene scene = exo::rig::LoadGltf(dir / "triangle.gltf").scene;
    check(scene.meshes.size() == 1 && scene.meshes[0].primitives.size() == 1 &&
              scene.meshes[0].primitives[0].positions.rows() == 3 &&
              scene.meshes[0].primitives[0].positions.row(1) == Eigen::RowVector3f(1, 0, 0),
          "the glTF loader reads the triangle");
  } catch (const exo::core::InputError& e) {
    std::fprintf(stderr, "offline consumer: %s\n", e.what());
    return 2;
  }
  std::printf("exoskin %s, %s\n", exo::kVersion, failures == 0 ? "offline consumer: all checks hold" : "offline consumer: checks failed");
  return failures == 0 ? 0 : 1;
}
