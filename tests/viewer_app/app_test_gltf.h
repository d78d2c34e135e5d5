// tests/viewer_app/app_test_gltf.h — a small skinned glTF written by hand (JSON + a .bin beside
// it), for tests that must not depend on the glTF builder's compression libraries: a square
// column of 5 rings along z (20 vertices, 32 triangles), skinned to joints "root" (z = 0) and
// "tip" (z = 1) by w_tip = z / 2, and one animation "squash" that scales the root along z from 1
// (t = 0) to 0 (t = 0.5 .. 1): from t = 0.5 on the column is flat along z.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace exo::test {

/// Writes `dir`/column.gltf and `dir`/column.bin; returns the .gltf path.
inline std::filesystem::path WriteColumnGltf(const std::filesystem::path& dir) {
  std::vector<unsigned char> bin;
  auto put = [&bin](const void* data, std::size_t bytes) {
    const std::size_t at = bin.size();
    bin.resize(at + bytes);
    std::memcpy(bin.data() + at, data, bytes);
    return at;
  };
  std::vector<float> positions, weights;
  std::vector<std::uint16_t> joints, indices;
  const float corner[4][2] = {{0.2f, 0.2f}, {-0.2f, 0.2f}, {-0.2f, -0.2f}, {0.2f, -0.2f}};
  for (int r = 0; r < 5; ++r) {
    const float z = 0.5f * static_cast<float>(r);
    for (int k = 0; k < 4; ++k) {
      positions.insert(positions.end(), {corner[k][0], corner[k][1], z});
      joints.insert(joints.end(), {0, 1, 0, 0});
      weights.insert(weights.end(), {1.0f - z / 2.0f, z / 2.0f, 0.0f, 0.0f});
    }
  }
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) {
      const auto a = static_cast<std::uint16_t>(r * 4 + k), b = static_cast<std::uint16_t>(r * 4 + (k + 1) % 4);
      const auto c = static_cast<std::uint16_t>(b + 4), d = static_cast<std::uint16_t>(a + 4);
      indices.insert(indices.end(), {a, b, c, a, c, d});
    }
  // Inverse bind matrices, column-major: root identity, tip translate(0, 0, -1).
  const float ibm[32] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1,
                         1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, -1, 1};
  const float times[3] = {0.0f, 0.5f, 1.0f};
  const float scales[9] = {1, 1, 1, 1, 1, 0, 1, 1, 0};

  nlohmann::json views = nlohmann::json::array(), accessors = nlohmann::json::array();
  auto accessor = [&](const void* data, std::size_t bytes, int component, const char* type, std::size_t count) {
    const std::size_t offset = put(data, bytes);
    views.push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", bytes}});
    accessors.push_back({{"bufferView", views.size() - 1}, {"componentType", component}, {"type", type}, {"count", count}});
    return static_cast<int>(accessors.size()) - 1;
  };
  const int pos = accessor(positions.data(), positions.size() * 4, 5126, "VEC3", 20);
  accessors[static_cast<std::size_t>(pos)]["min"] = {-0.2, -0.2, 0.0};
  accessors[static_cast<std::size_t>(pos)]["max"] = {0.2, 0.2, 2.0};
  const int jnt = accessor(joints.data(), joints.size() * 2, 5123, "VEC4", 20);
  const int wgt = accessor(weights.data(), weights.size() * 4, 5126, "VEC4", 20);
  const int idx = accessor(indices.data(), indices.size() * 2, 5123, "SCALAR", indices.size());
  const int inv = accessor(ibm, sizeof(ibm), 5126, "MAT4", 2);
  const int tim = accessor(times, sizeof(times), 5126, "SCALAR", 3);
  accessors[static_cast<std::size_t>(tim)]["min"] = {0.0};
  accessors[static_cast<std::size_t>(tim)]["max"] = {1.0};
  const int scl = accessor(scales, sizeof(scales), 5126, "VEC3", 3);

  const nlohmann::json doc = {
      {"asset", {{"version", "2.0"}, {"generator", "exoskin tests"}}},
      {"scene", 0},
      {"scenes", {{{"nodes", {0, 2}}}}},
      {"nodes",
       {{{"name", "root"}, {"children", {1}}},
        {{"name", "tip"}, {"translation", {0.0, 0.0, 1.0}}},
        {{"name", "column"}, {"mesh", 0}, {"skin", 0}}}},
      {"meshes",
       {{{"name", "column"},
         {"primitives",
          {{{"attributes", {{"POSITION", pos}, {"JOINTS_0", jnt}, {"WEIGHTS_0", wgt}}}, {"indices", idx}}}}}}},
      {"skins", {{{"joints", {0, 1}}, {"inverseBindMatrices", inv}}}},
      {"animations",
       {{{"name", "squash"},
         {"samplers", {{{"input", tim}, {"output", scl}, {"interpolation", "LINEAR"}}}},
         {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "scale"}}}}}}}}},
      {"buffers", {{{"uri", "column.bin"}, {"byteLength", bin.size()}}}},
      {"bufferViews", views},
      {"accessors", accessors},
  };
  std::ofstream(dir / "column.bin", std::ios::binary).write(reinterpret_cast<const char*>(bin.data()),
                                                            static_cast<std::streamsize>(bin.size()));
  std::ofstream(dir / "column.gltf", std::ios::binary) << doc.dump(1) << "\n";
  return dir / "column.gltf";
}

}  // namespace exo::test
