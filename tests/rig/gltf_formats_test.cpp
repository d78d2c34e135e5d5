// glTF as it is found in the wild, on generated files (tests/gltf_builder.h): Draco- and
// meshopt-compressed copies load as the original, KHR_mesh_quantization attributes pose as the
// floats they quantise, and every loader error has the form `FILE: element: what is wrong` in
// printable text.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"
#include "gltf_builder.h"
#include "test_util.h"

namespace exo::rig {
namespace {

namespace fs = std::filesystem;
using ::exo::test::TubeCharacter;
using ::exo::test::TubeOptions;

std::string LoadError(const fs::path& file) {
  try {
    LoadGltf(file);
  } catch (const core::InputError& e) {
    return e.what();
  }
  return "(no error)";
}

// Each triangle rotated to start at its smallest index (the winding kept): meshopt's index codec
// may rotate triangles.
std::vector<std::uint32_t> Canonical(std::vector<std::uint32_t> t) {
  for (std::size_t f = 0; f + 2 < t.size(); f += 3)
    while (t[f] > t[f + 1] || t[f] > t[f + 2]) std::rotate(t.begin() + static_cast<std::ptrdiff_t>(f), t.begin() + static_cast<std::ptrdiff_t>(f + 1),
                                                          t.begin() + static_cast<std::ptrdiff_t>(f + 3));
  return t;
}

// Every attribute, index and skin value of every primitive is the same, bit for bit (triangles
// up to rotation).
void ExpectSamePrimitives(const Scene& a, const Scene& b) {
  ASSERT_EQ(a.meshes.size(), b.meshes.size());
  for (std::size_t m = 0; m < a.meshes.size(); ++m) {
    ASSERT_EQ(a.meshes[m].primitives.size(), b.meshes[m].primitives.size());
    for (std::size_t k = 0; k < a.meshes[m].primitives.size(); ++k) {
      SCOPED_TRACE("primitive " + std::to_string(k));
      const Primitive& p = a.meshes[m].primitives[k];
      const Primitive& q = b.meshes[m].primitives[k];
      ASSERT_EQ(p.vertex_count(), q.vertex_count());
      EXPECT_EQ(p.positions, q.positions);
      EXPECT_EQ(p.normals, q.normals);
      EXPECT_EQ(p.texcoords, q.texcoords);
      EXPECT_EQ(p.colors, q.colors);
      EXPECT_EQ(Canonical(p.triangles), Canonical(q.triangles));
      EXPECT_EQ(p.joints, q.joints);
      EXPECT_EQ(p.weights, q.weights);
      EXPECT_EQ(p.material, q.material);
      EXPECT_EQ(p.morph_positions, q.morph_positions);
    }
  }
}

TEST(GltfFormats, DracoCopyLoadsAsTheOriginal) {
  const auto dir = ::exo::test::TempDir("gltf_draco");
  TubeOptions o;
  o.morph = true;  // targets stay plain accessors beside the Draco data; vertex order must hold
  TubeCharacter(o).Write(dir / "plain.glb");
  auto w = TubeCharacter(o);
  w.CompressWithDraco();
  w.Write(dir / "draco.glb");
  w.Write(dir / "draco.gltf");
  const Scene plain = LoadGltf(dir / "plain.glb").scene;
  for (const char* name : {"draco.glb", "draco.gltf"}) {
    SCOPED_TRACE(name);
    const LoadedCharacter c = LoadGltf(dir / name);
    ExpectSamePrimitives(plain, c.scene);
    EXPECT_EQ(c.materials.size(), 2u);
  }
  // The Draco file's accessors have no data of their own: what loaded came out of Draco.
  for (const auto& a : w.doc["accessors"])
    if (!a.contains("bufferView")) return;
  ADD_FAILURE() << "no accessor was left to the Draco data";
}

TEST(GltfFormats, MeshoptCopyLoadsAsTheOriginal) {
  const auto dir = ::exo::test::TempDir("gltf_meshopt");
  TubeOptions o;
  o.rings = 40;
  o.morph = true;
  TubeCharacter(o).Write(dir / "plain.glb");
  auto w = TubeCharacter(o);
  w.CompressWithMeshopt();
  w.Write(dir / "meshopt.glb");
  w.Write(dir / "meshopt.gltf");  // the fallback buffer has no uri, in .gltf as in .glb
  const LoadedCharacter plain = LoadGltf(dir / "plain.glb");
  for (const char* name : {"meshopt.glb", "meshopt.gltf"}) {
    SCOPED_TRACE(name);
    const LoadedCharacter c = LoadGltf(dir / name);
    ExpectSamePrimitives(plain.scene, c.scene);
    // Animation data went through the codec too.
    ASSERT_EQ(c.scene.animations.size(), 1u);
    ASSERT_EQ(c.scene.animations[0].samplers.size(), plain.scene.animations[0].samplers.size());
    for (std::size_t s = 0; s < c.scene.animations[0].samplers.size(); ++s)
      EXPECT_EQ(c.scene.animations[0].samplers[s].values, plain.scene.animations[0].samplers[s].values);
  }
  EXPECT_LT(fs::file_size(dir / "meshopt.glb"), fs::file_size(dir / "plain.glb"));
}

TEST(GltfFormats, CorruptCompressedDataIsAnErrorNamingTheElement) {
  const auto dir = ::exo::test::TempDir("gltf_corrupt");
  TubeOptions o;
  {
    auto w = TubeCharacter(o);
    w.CompressWithMeshopt();
    // Every compressed view cut short, one at a time: an error naming that view, never a crash.
    const std::size_t views = w.doc["bufferViews"].size();
    int checked = 0;
    for (std::size_t v = 0; v < views; ++v) {
      auto& ext = w.doc["bufferViews"][v]["extensions"];
      if (ext.is_null()) continue;
      auto cut = w;
      auto& e = cut.doc["bufferViews"][v]["extensions"]["EXT_meshopt_compression"];
      e["byteLength"] = e["byteLength"].get<int>() / 2;
      cut.Write(dir / "cut.glb");
      const std::string err = LoadError(dir / "cut.glb");
      EXPECT_NE(err.find("cut.glb: bufferViews[" + std::to_string(v) + "].extensions.EXT_meshopt_compression: "),
                std::string::npos) << err;
      ++checked;
    }
    EXPECT_GT(checked, 10);
  }
  {
    auto w = TubeCharacter(o);
    w.CompressWithDraco();
    const int view = w.doc["meshes"][0]["primitives"][1]["extensions"]["KHR_draco_mesh_compression"]["bufferView"];
    for (int len : {0, 7, 40}) {
      auto cut = w;
      cut.doc["bufferViews"][static_cast<std::size_t>(view)]["byteLength"] = len;
      cut.Write(dir / "cut.glb");
      const std::string err = LoadError(dir / "cut.glb");
      EXPECT_NE(err.find("cut.glb: meshes[0].primitives[1].extensions.KHR_draco_mesh_compression: cannot decode the Draco data"),
                std::string::npos) << len << ": " << err;
    }
    auto bad = w;
    bad.doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["attributes"]["NORMAL"] = 40;
    bad.Write(dir / "bad.glb");
    EXPECT_NE(LoadError(dir / "bad.glb").find("bad.glb: meshes[0].primitives[0].extensions.KHR_draco_mesh_compression.attributes.NORMAL: "
                                              "the Draco data has no attribute with id 40"),
              std::string::npos) << LoadError(dir / "bad.glb");
    bad = w;
    bad.doc["accessors"][static_cast<std::size_t>(w.doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"].get<int>())]["count"] = 5;
    bad.Write(dir / "bad.glb");
    EXPECT_NE(LoadError(dir / "bad.glb").find("points"), std::string::npos) << LoadError(dir / "bad.glb");
  }
}

// KHR_mesh_quantization: the same tube with SHORT positions (dequantised by the inverse bind
// matrices), BYTE normalised normals, USHORT normalised texture coordinates, UBYTE normalised
// weights and a SHORT morph target poses within the quantisation steps of the float tube.
TEST(GltfFormats, QuantizedAttributesPoseAsTheFloats) {
  const auto dir = ::exo::test::TempDir("gltf_quantized");
  TubeOptions o;
  o.morph = true;
  TubeCharacter(o).Write(dir / "float.glb");
  o.quantized = true;
  TubeCharacter(o).Write(dir / "quantized.glb");
  const Scene f = LoadGltf(dir / "float.glb").scene, q = LoadGltf(dir / "quantized.glb").scene;
  const float step = 2.2f / 32767.0f;
  ScenePose pf, pq;
  pf.Resize(f);
  pq.Resize(q);
  core::SerialRunner serial;
  for (float t : {0.0f, 0.3f, 0.55f}) {
    EvaluatePose(f, &f.animations[0], t, pf);
    EvaluatePose(q, &q.animations[0], t, pq);
    for (std::int32_t k = 0; k < 2; ++k) {
      core::Points3f a, b, na, nb;
      DeformPrimitive(f, pf, 0, k, SkinningMethod::kLinear, a, &na, serial);
      DeformPrimitive(q, pq, 0, k, SkinningMethod::kLinear, b, &nb, serial);
      // Positions: half a step per coordinate, plus the weights' 1/255 times the joints' spread.
      const double dp = (a - b).rowwise().norm().maxCoeff();
      EXPECT_LT(dp, 3e-3) << t;
      EXPECT_GT(dp, 0.0);  // the quantised file is really quantised
      EXPECT_LT((na - nb).rowwise().norm().maxCoeff(), 0.05) << t;
    }
  }
  // At rest, weights do not matter: the positions differ by the rounding alone.
  EvaluatePose(f, nullptr, 0.0f, pf);
  EvaluatePose(q, nullptr, 0.0f, pq);
  core::Points3f a, b;
  DeformPrimitive(f, pf, 0, 0, SkinningMethod::kLinear, a, nullptr, serial);
  DeformPrimitive(q, pq, 0, 0, SkinningMethod::kLinear, b, nullptr, serial);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 0.5 * step + 1e-6);
  const Primitive& pfl = f.meshes[0].primitives[0];
  const Primitive& pql = q.meshes[0].primitives[0];
  EXPECT_LT((pfl.texcoords - pql.texcoords).cwiseAbs().maxCoeff(), 0.5 / 65535 + 1e-7);
  EXPECT_LT((pfl.morph_positions - pql.morph_positions * step).cwiseAbs().maxCoeff(), 0.5 * step + 1e-6);
}

// One style for every loader error: `FILE: element: what is wrong`, printable text.
TEST(GltfFormats, EveryErrorNamesTheFileAndTheElementInPrintableText) {
  const auto dir = ::exo::test::TempDir("gltf_errors");
  TubeOptions o;
  auto good = TubeCharacter(o);
  good.Write(dir / "good.glb");
  const std::string glb = ::exo::test::ReadText(dir / "good.glb");
  auto printable = [](const std::string& s) {
    for (unsigned char c : s)
      if (c < 0x20 || c >= 0x7f) return false;  // the messages here are ASCII (non-ASCII is escaped)
    return true;
  };
  struct Case {
    std::string file, bytes, expected;
  };
  std::vector<Case> cases;
  auto edit = [&](const char* name, const std::function<void(nlohmann::json&)>& fn, const std::string& expected) {
    auto w = good;
    fn(w.doc);
    w.Write(dir / name);
    cases.push_back({name, "", expected});
  };
  std::string magic = glb;
  magic[3] = 'X';
  cases.push_back({"magic.glb", magic, "magic.glb: GLB header: magic is \"glTX\", expected \"glTF\""});
  std::string version = glb;
  version[4] = 1;
  cases.push_back({"version.glb", version, "version.glb: GLB header: version 1, expected 2"});
  cases.push_back({"long.glb", glb + "tail", "long.glb: GLB header: length " + std::to_string(glb.size()) +
                                                 " but the file has " + std::to_string(glb.size() + 4) + " bytes"});
  cases.push_back({"json.glb", "{\"asset\": {\"version\": \"2.0\"}}", "json.glb: GLB header: magic is \"{\"as\", expected \"glTF\""});
  std::string chunk = glb;
  chunk[12] = static_cast<char>(0xff);  // the JSON chunk's length runs past the file
  chunk[13] = static_cast<char>(0xff);
  cases.push_back({"chunk.glb", chunk, "chunk.glb: GLB chunk 0: "});
  cases.push_back({"utf8.gltf", std::string("{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [{\"name\": \"a\xff\x01\"}]}"),
                   "utf8.gltf:1:"});
  cases.push_back({"control.gltf", std::string("{\"asset\": {\"version\": \"2.0\"}, \x01}"), "control.gltf:1:"});
  edit("component.gltf", [](auto& d) { d["accessors"][1].erase("componentType"); }, "component.gltf: accessors[1].componentType: missing (required)");
  edit("type.gltf", [](auto& d) { d["accessors"][2]["type"] = "VEC5"; }, "type.gltf: accessors[2].type: \"VEC5\" is not one of");
  edit("view.gltf", [](auto& d) { d["bufferViews"][0]["byteStride"] = 7; }, "view.gltf: bufferViews[0].byteStride: 7 is not a multiple of 4");
  edit("buffer.gltf", [](auto& d) { d["buffers"] = nlohmann::json::array({{{"byteLength", 10}, {"uri", "data:application/octet-stream;base64,@@"}}}); },
       "buffer.gltf: buffers[0]: data URI has a character that is not base64");
  edit("name.gltf", [](auto& d) { d["animations"][0]["samplers"][0]["interpolation"] = "SMOOTH\x1b[31m"; },
       "name.gltf: animations[0].samplers[0].interpolation: \"SMOOTH\\x1b[31m\" is not STEP, LINEAR or CUBICSPLINE");
  edit("children.gltf", [](auto& d) { d["nodes"][1]["children"] = {-3}; }, "children.gltf: nodes[1].children[0]: expected an index");
  edit("asset.gltf", [](auto& d) { d["asset"]["version"] = "1.0"; }, "asset.gltf: asset.version: \"1.0\": only glTF 2.x is read");
  edit("sparse.gltf", [](auto& d) { d["accessors"][0]["sparse"] = {{"count", 1}}; }, "sparse.gltf: accessors[0].sparse.indices: missing (required)");
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    if (!c.bytes.empty()) ::exo::test::WriteText(dir / c.file, c.bytes);
    const std::string err = LoadError(dir / c.file);
    EXPECT_NE(err.find((dir / c.file).string()), std::string::npos) << err;
    EXPECT_NE(err.find(c.expected), std::string::npos) << c.expected << " | " << err;
    EXPECT_TRUE(printable(err)) << err;
    EXPECT_EQ(err.find("accessor["), std::string::npos) << err;
  }
}

}  // namespace
}  // namespace exo::rig
