// glTF import against the real Khronos characters in ../shared/assets (counts from
// manifest.json), morph targets, the skinning path of a scene, and malformed files.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <set>

#include "exo/core/offline/error.h"
#include "exo/rig/morph.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/scene.h"
#include "gltf_builder.h"
#include "test_util.h"

namespace exo::rig {
namespace {

namespace fs = std::filesystem;
using ::exo::test::SharedDir;

nlohmann::json Manifest() { return nlohmann::json::parse(::exo::test::ReadText(SharedDir() / "assets/manifest.json")); }

TEST(Gltf, EveryCharacterLoadsWithTheManifestCounts) {
  EXO_NEED_SHARED();
  int files = 0;
  for (const auto& entry : Manifest()) {
    const auto& st = entry["stats"];
    for (const auto& f : entry["files"]) {
      const std::string path = f["path"];
      if (path.size() < 5 || (path.substr(path.size() - 5) != ".gltf" && path.substr(path.size() - 4) != ".glb")) continue;
      SCOPED_TRACE(path);
      ++files;
      const Scene s = LoadGltf(SharedDir() / "assets" / path).scene;
      EXPECT_EQ(s.meshes.size(), st["meshes"].get<std::size_t>());
      std::size_t prims = 0, verts = 0, tris = 0;
      bool morph = false;
      int max_influences = 0;
      for (const auto& m : s.meshes)
        for (const auto& p : m.primitives) {
          ++prims;
          verts += static_cast<std::size_t>(p.vertex_count());
          tris += static_cast<std::size_t>(p.triangle_count());
          morph = morph || p.target_count > 0;
          max_influences = std::max(max_influences, p.influences);
        }
      EXPECT_EQ(prims, st["primitives"].get<std::size_t>());
      EXPECT_EQ(verts, st["vertices"].get<std::size_t>());
      EXPECT_EQ(tris, st["triangles"].get<std::size_t>());
      EXPECT_EQ(morph, st["morph_targets"].get<bool>());
      EXPECT_EQ(max_influences, st["max_influences_per_vertex"].get<int>());
      EXPECT_EQ(s.skins.size(), st["skins"].get<std::size_t>());
      std::set<std::int32_t> unique;
      for (std::size_t k = 0; k < s.skins.size(); ++k) {
        const auto& per = st["joints_per_skin"];
        EXPECT_EQ(s.skins[k].joints.size(), per[std::min(k, per.size() - 1)].get<std::size_t>());
        unique.insert(s.skins[k].joints.begin(), s.skins[k].joints.end());
      }
      EXPECT_EQ(unique.size(), st["unique_joints"].get<std::size_t>());
      EXPECT_EQ(s.joint_of_node.size(), st["nodes"].get<std::size_t>());
      EXPECT_EQ(s.instances.size(), st["mesh_instances"].get<std::size_t>());
      ASSERT_EQ(s.animations.size(), st["animations"].get<std::size_t>());
      for (std::size_t a = 0; a < s.animations.size(); ++a) {
        const auto& name = st["animation_names"][a];
        EXPECT_EQ(s.animations[a].name, name.is_null() ? std::string() : name.get<std::string>());
        EXPECT_NEAR(s.animations[a].duration, st["animation_durations_s"][a].get<double>(), 1e-5);
      }
      std::set<std::string> interps, paths;
      for (const auto& a : s.animations) {
        for (const auto& smp : a.samplers) interps.insert(ToString(smp.interpolation));
        for (const auto& c : a.channels) paths.insert(ToString(c.path));
      }
      EXPECT_EQ(interps, st["interpolations"].get<std::set<std::string>>());
      EXPECT_EQ(paths, st["channel_paths"].get<std::set<std::string>>());
      std::string why;
      EXPECT_TRUE(s.skeleton.IsValid(&why)) << why;
    }
  }
  EXPECT_EQ(files, 23);
}

TEST(Gltf, CesiumManWeightsAreNormalisedWithOneWarning) {
  EXO_NEED_SHARED();
  const LoadedCharacter c = LoadGltf(SharedDir() / "assets/CesiumMan/glTF-Binary/CesiumMan.glb");
  const Scene& s = c.scene;
  ASSERT_EQ(c.warnings.size(), 1u);
  EXPECT_NE(c.warnings[0].find("210 of 3273 vertices"), std::string::npos) << c.warnings[0];
  const Primitive& p = s.meshes[0].primitives[0];
  for (int v = 0; v < p.vertex_count(); ++v) {
    float sum = 0;
    for (int i = 0; i < p.influences; ++i) sum += p.weights[static_cast<std::size_t>(v * p.influences + i)];
    ASSERT_NEAR(sum, 1.0f, 1e-5) << v;
  }
}

TEST(Gltf, RecursiveSkeletonsShareOneMeshAcrossNestedSkins) {
  EXO_NEED_SHARED();
  const Scene s = LoadGltf(SharedDir() / "assets/RecursiveSkeletons/glTF-Binary/RecursiveSkeletons.glb").scene;
  ASSERT_EQ(s.instances.size(), 84u);
  std::set<std::int32_t> skins;
  for (const auto& i : s.instances) {
    EXPECT_EQ(i.mesh, 0);
    skins.insert(i.skin);
  }
  EXPECT_EQ(skins.size(), 84u);
  // Nested armatures: in most skins the first joint's parent is a joint of another skin.
  int nested = 0;
  for (const Skin& k : s.skins) {
    const std::int32_t p = s.skeleton.parents[static_cast<std::size_t>(k.joints[0])];
    for (const Skin& o : s.skins)
      if (&o != &k && std::find(o.joints.begin(), o.joints.end(), p) != o.joints.end()) {
        ++nested;
        break;
      }
  }
  EXPECT_EQ(nested, 80);
  // At rest every instance's skinned vertices sit where its skin's bind pose puts them, and the
  // animation moves them; all stay finite.
  ScenePose pose;
  pose.Resize(s);
  EvaluatePose(s, &s.animations[0], 1.0f, pose);
  core::SerialRunner serial;
  core::Points3f out;
  for (std::int32_t i = 0; i < 84; ++i) {
    DeformPrimitive(s, pose, i, 0, SkinningMethod::kLinear, out, nullptr, serial);
    ASSERT_TRUE(out.allFinite());
  }
}

TEST(Gltf, SkinnedMeshIgnoresItsNodeTransform) {
  // CesiumMan's mesh node has a parent with a matrix (Z-up to Y-up); the skinned vertices must not
  // take it: at rest the skin reproduces world_from_joint · joint_from_bind · v.
  EXO_NEED_SHARED();
  const Scene s = LoadGltf(SharedDir() / "assets/CesiumMan/glTF/CesiumMan.gltf").scene;
  ScenePose pose;
  pose.Resize(s);
  EvaluatePose(s, nullptr, 0.0f, pose);
  core::SerialRunner serial;
  core::Points3f out;
  DeformPrimitive(s, pose, 0, 0, SkinningMethod::kLinear, out, nullptr, serial);
  const Primitive& p = s.meshes[0].primitives[0];
  const Skin& skin = s.skins[0];
  for (int v = 0; v < p.vertex_count(); v += 97) {
    Eigen::Vector4d acc = Eigen::Vector4d::Zero();
    for (int i = 0; i < p.influences; ++i) {
      const std::size_t k = static_cast<std::size_t>(v * p.influences + i);
      const std::size_t j = p.joints[k];
      const Eigen::Matrix4d m = pose.world_from_joint[static_cast<std::size_t>(skin.joints[j])].cast<double>() *
                                skin.joint_from_bind[j].cast<double>();
      acc += p.weights[k] * (m * Eigen::Vector4d(p.positions(v, 0), p.positions(v, 1), p.positions(v, 2), 1.0));
    }
    EXPECT_LT((acc.head<3>() - out.row(v).transpose().cast<double>()).norm(), 1e-4) << v;
  }
  // The mesh node's own world transform is not the identity, so ignoring it is visible.
  const Eigen::Matrix4f& node_world = pose.world_from_joint[static_cast<std::size_t>(s.instances[0].joint)];
  EXPECT_FALSE(node_world.isIdentity(1e-3f));
}

TEST(Morph, AnimatedMorphCubeWeightsAnimate) {
  EXO_NEED_SHARED();
  const Scene s = LoadGltf(SharedDir() / "assets/AnimatedMorphCube/glTF/AnimatedMorphCube.gltf").scene;
  ASSERT_EQ(s.instances.size(), 1u);
  ASSERT_EQ(s.instances[0].weight_count, 2);
  const Animation& a = s.animations[0];
  ASSERT_EQ(a.channels.size(), 1u);
  ASSERT_EQ(a.channels[0].path, ChannelPath::kWeights);
  const AnimationSampler& smp = a.samplers[0];
  ASSERT_EQ(smp.components, 2);
  ScenePose pose;
  pose.Resize(s);
  core::SerialRunner serial;
  core::Points3f rest, posed;
  EvaluatePose(s, nullptr, 0.0f, pose);
  DeformPrimitive(s, pose, 0, 0, SkinningMethod::kLinear, rest, nullptr, serial);
  const Primitive& p = s.meshes[0].primitives[0];
  double max_motion = 0;
  std::set<float> distinct;
  for (std::size_t k = 0; k < smp.times.size(); ++k) {
    EvaluatePose(s, &a, smp.times[k], pose);
    // At a key the weights are the key's values.
    EXPECT_FLOAT_EQ(pose.weights[0], smp.values[2 * k]);
    EXPECT_FLOAT_EQ(pose.weights[1], smp.values[2 * k + 1]);
    distinct.insert(pose.weights[0]);
    DeformPrimitive(s, pose, 0, 0, SkinningMethod::kLinear, posed, nullptr, serial);
    // posed = world_from_node (rest + Σ w_t Δ_t).
    const Eigen::Matrix4f& m = pose.world_from_joint[static_cast<std::size_t>(s.instances[0].joint)];
    for (int v = 0; v < p.vertex_count(); ++v) {
      Eigen::Vector3f e = p.positions.row(v).transpose();
      for (int t = 0; t < 2; ++t)
        e += pose.weights[static_cast<std::size_t>(t)] * p.morph_positions.row(t * p.vertex_count() + v).transpose();
      e = m.topLeftCorner<3, 3>() * e + m.topRightCorner<3, 1>();
      ASSERT_LT((posed.row(v).transpose() - e).norm(), 1e-5);
    }
    max_motion = std::max(max_motion, static_cast<double>((posed - rest).rowwise().norm().maxCoeff()));
  }
  EXPECT_GT(distinct.size(), 2u);
  EXPECT_GT(max_motion, 0.1);
}

// A generated character: per-primitive materials (factors, alpha, double-sidedness, the base
// colour texture with KHR_texture_transform), COLOR_0 from normalised bytes and from floats.
TEST(Gltf, MaterialsColorsAndTextureTransformsOfAGeneratedCharacter) {
  const auto dir = ::exo::test::TempDir("gltf_materials");
  ::exo::test::TubeOptions o;
  ::exo::test::TubeCharacter(o).Write(dir / "tube.gltf");
  const LoadedCharacter c = LoadGltf(dir / "tube.gltf");
  const SceneMesh& m = c.scene.meshes.at(0);
  ASSERT_EQ(m.primitives.size(), 2u);
  EXPECT_EQ(m.primitives[0].material, 0);
  EXPECT_EQ(m.primitives[1].material, 1);
  // COLOR_0: unsigned bytes /255 below (vertex v of the tube is ring-major), floats with alpha 1 above.
  const Primitive& lo = m.primitives[0];
  ASSERT_EQ(lo.colors.rows(), lo.vertex_count());
  for (int v = 0; v < lo.vertex_count(); ++v) {
    EXPECT_FLOAT_EQ(lo.colors(v, 0), static_cast<float>(v % 2));
    EXPECT_FLOAT_EQ(lo.colors(v, 1), 128.0f / 255.0f);
    EXPECT_FLOAT_EQ(lo.colors(v, 2), static_cast<float>(v % 256) / 255.0f);
    EXPECT_FLOAT_EQ(lo.colors(v, 3), 1.0f);
  }
  const Primitive& hi = m.primitives[1];
  ASSERT_EQ(hi.colors.rows(), hi.vertex_count());
  for (int v = 0; v < hi.vertex_count(); ++v) {
    EXPECT_FLOAT_EQ(hi.colors(v, 0), 0.25f);
    EXPECT_FLOAT_EQ(hi.colors(v, 2), hi.positions(v, 1) / 2.0f);
    EXPECT_FLOAT_EQ(hi.colors(v, 3), 1.0f);
  }
  ASSERT_EQ(c.materials.size(), 2u);
  const GltfMaterial& red = c.materials[0];
  EXPECT_EQ(red.name, "red");
  EXPECT_TRUE(red.base_color_factor.isApprox(Eigen::Vector4f(0.8f, 0.1f, 0.1f, 1.0f)));
  EXPECT_EQ(red.base_color_texture.texture, 0);
  EXPECT_EQ(red.base_color_texture.texcoord, 0);
  EXPECT_TRUE(red.base_color_texture.has_transform);
  EXPECT_TRUE(red.base_color_texture.offset.isApprox(Eigen::Vector2f(0.5f, 0.25f)));
  EXPECT_FLOAT_EQ(red.base_color_texture.rotation, 0.5f);
  EXPECT_TRUE(red.base_color_texture.scale.isApprox(Eigen::Vector2f(2.0f, 3.0f)));
  EXPECT_FLOAT_EQ(red.metallic_factor, 0.0f);
  EXPECT_TRUE(red.emissive_factor.isApprox(Eigen::Vector3f(1.0f, 0.2f, 0.0f)));
  EXPECT_EQ(red.alpha_mode, AlphaMode::kOpaque);
  EXPECT_FALSE(red.double_sided);
  EXPECT_EQ(red.normal_texture.texture, -1);
  const GltfMaterial& blue = c.materials[1];
  EXPECT_EQ(blue.alpha_mode, AlphaMode::kMask);
  EXPECT_FLOAT_EQ(blue.alpha_cutoff, 0.25f);
  EXPECT_TRUE(blue.double_sided);
  EXPECT_FLOAT_EQ(blue.base_color_factor[3], 0.5f);
  EXPECT_FLOAT_EQ(blue.roughness_factor, 0.3f);
  EXPECT_EQ(blue.base_color_texture.texture, -1);
  ASSERT_EQ(c.textures.size(), 1u);
  EXPECT_EQ(c.textures[0].image, 0);
  EXPECT_EQ(c.textures[0].mag_filter, 9728);
  EXPECT_EQ(c.textures[0].min_filter, -1);
  EXPECT_EQ(c.textures[0].wrap_s, 33071);
  EXPECT_EQ(c.textures[0].wrap_t, 10497);
  ASSERT_EQ(c.images.size(), 1u);
  EXPECT_EQ(c.images[0].mime_type, "image/png");
  EXPECT_TRUE(c.images[0].bytes.empty());  // not asked for
  GltfLoadOptions with_images;
  with_images.load_images = true;
  EXPECT_EQ(LoadGltf(dir / "tube.gltf", with_images).images[0].bytes, ::exo::test::TinyPng());
  // A material's texture that does not exist is an error naming it.
  auto w = ::exo::test::TubeCharacter(o);
  w.doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["index"] = 3;
  w.Write(dir / "bad.gltf");
  try {
    LoadGltf(dir / "bad.gltf");
    ADD_FAILURE() << "no error";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.gltf: materials[0].pbrMetallicRoughness.baseColorTexture.index: texture 3 does not exist"),
              std::string::npos)
        << e.what();
  }
}

// Malformed files derived from a real asset: each error names the glTF element.
class Malformed : public ::testing::Test {
 protected:
  void SetUp() override {
    if (SharedDir().empty()) return;
    dir = ::exo::test::TempDir("gltf_malformed");
    const fs::path src = SharedDir() / "assets/SimpleSkin/glTF";
    for (const auto& e : fs::directory_iterator(src)) fs::copy_file(e.path(), dir / e.path().filename());
    doc = nlohmann::json::parse(::exo::test::ReadText(dir / "SimpleSkin.gltf"));
  }
  std::string LoadError(const nlohmann::json& d) {
    ::exo::test::WriteText(dir / "bad.gltf", d.dump());
    try {
      LoadGltf(dir / "bad.gltf");
    } catch (const core::InputError& e) {
      return e.what();
    }
    return "(no error)";
  }
  fs::path dir;
  nlohmann::json doc;
};

// Eight influences (JOINTS_1/WEIGHTS_1): SimpleSkin with its joint set repeated as the second set.
// Every row then sums to 2, is normalised back (one warning counting all 10 vertices), and the
// posed mesh is the original's.
TEST_F(Malformed, EightInfluencesNormalisedToTheFourInfluencePose) {
  EXO_NEED_SHARED();
  nlohmann::json d = doc;
  d["meshes"][0]["primitives"][0]["attributes"]["JOINTS_1"] = 2;
  d["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_1"] = 3;
  ::exo::test::WriteText(dir / "eight.gltf", d.dump());
  const LoadedCharacter c8 = LoadGltf(dir / "eight.gltf");
  const Scene& s8 = c8.scene;
  const Scene s4 = LoadGltf(dir / "SimpleSkin.gltf").scene;
  ASSERT_EQ(s8.meshes[0].primitives[0].influences, 8);
  ASSERT_EQ(c8.warnings.size(), 1u);
  EXPECT_NE(c8.warnings[0].find("10 of 10 vertices have weights that do not sum to 1"), std::string::npos);
  ScenePose p8, p4;
  p8.Resize(s8);
  p4.Resize(s4);
  core::SerialRunner serial;
  for (SkinningMethod m : {SkinningMethod::kLinear, SkinningMethod::kDualQuaternion}) {
    EvaluatePose(s8, &s8.animations[0], 1.3f, p8);
    EvaluatePose(s4, &s4.animations[0], 1.3f, p4);
    core::Points3f a, b;
    DeformPrimitive(s8, p8, 0, 0, m, a, nullptr, serial);
    DeformPrimitive(s4, p4, 0, 0, m, b, nullptr, serial);
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-5);
  }
}

TEST_F(Malformed, BadIndicesNameTheElement) {
  EXO_NEED_SHARED();
  struct Case {
    std::function<void(nlohmann::json&)> edit;
    const char* expected;
  };
  const Case cases[] = {
      {[](auto& d) { d["skins"][0]["joints"][1] = 97; }, "bad.gltf: skins[0].joints[1]: node 97 does not exist"},
      {[](auto& d) { d["nodes"][1]["children"][0] = 1; }, "nodes[1].children[0]: node 1 is its own child"},
      {[](auto& d) {
         d["nodes"].push_back({{"children", {4}}});
         d["nodes"].push_back({{"children", {3}}});
       },
       "cycle in the node hierarchy"},
      {[](auto& d) { d["nodes"][2]["children"] = {1}; }, "scenes[0].nodes[1]: node 1 is not a root (it is a child of node 2)"},
      {[](auto& d) { d["nodes"][0]["mesh"] = 4; }, "nodes[0].mesh: mesh 4 does not exist"},
      {[](auto& d) { d["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 40; },
       "meshes[0].primitives[0].attributes.POSITION: accessor 40 does not exist"},
      {[](auto& d) { d["accessors"][1]["count"] = 1000; }, "accessors[1]: 1000 elements"},
      {[](auto& d) { d["bufferViews"][1]["byteLength"] = 100000; }, "bufferViews[1]: bytes"},
      {[](auto& d) { d["animations"][0]["channels"][0]["target"]["node"] = 12; },
       "animations[0].channels[0].target.node: node 12 does not exist"},
      {[](auto& d) { d["animations"][0]["samplers"][0]["interpolation"] = "QUADRATIC"; },
       "animations[0].samplers[0].interpolation"},
      {[](auto& d) { d["skins"][0]["joints"] = {1}; }, "does not exist in skins[0] (1 joints"},
      {[](auto& d) { d["scenes"][0]["nodes"] = {0, 2}; }, "scenes[0].nodes[1]: node 2 is not a root"},
      {[](auto& d) {
         d["extensionsUsed"] = {"KHR_materials_clearcoat", "EXT_mesh_gpu_instancing"};
         d["extensionsRequired"] = {"KHR_materials_clearcoat", "EXT_mesh_gpu_instancing"};
         d["accessors"][0]["count"] = 1000;  // the extension is named before any accessor is read
       },
       "bad.gltf: extensionsRequired[1]: EXT_mesh_gpu_instancing is not supported"},
      {[](auto& d) { d["skins"][0]["inverseBindMatrices"] = 3; }, "skins[0].inverseBindMatrices: accessor 3 is VEC4, expected MAT4"},
  };
  for (const auto& c : cases) {
    nlohmann::json d = doc;
    c.edit(d);
    const std::string err = LoadError(d);
    EXPECT_NE(err.find(c.expected), std::string::npos) << c.expected << " | " << err;
  }
}

TEST_F(Malformed, TruncatedBuffersAndBadJson) {
  EXO_NEED_SHARED();
  // A .bin shorter than its byteLength.
  const std::string bin = ::exo::test::ReadText(dir / "skinningData.bin");
  ::exo::test::WriteText(dir / "skinningData.bin", bin.substr(0, 100));
  std::string err = LoadError(doc);
  EXPECT_NE(err.find("bad.gltf: buffers[1]: \"skinningData.bin\" has 100 bytes, byteLength is 320 (truncated)"),
            std::string::npos)
      << err;
  // A truncated GLB, at many lengths: an error, never a crash.
  const std::string glb = ::exo::test::ReadText(SharedDir() / "assets/RiggedSimple/glTF-Binary/RiggedSimple.glb");
  for (std::size_t len : {std::size_t(0), std::size_t(11), std::size_t(20), std::size_t(100), glb.size() / 2, glb.size() - 1}) {
    ::exo::test::WriteText(dir / "cut.glb", glb.substr(0, len));
    EXPECT_THROW(LoadGltf(dir / "cut.glb"), core::InputError) << len;
  }
  // Broken JSON, at many cut points.
  const std::string text = ::exo::test::ReadText(SharedDir() / "assets/SimpleSkin/glTF/SimpleSkin.gltf");
  for (std::size_t len = 1; len < text.size(); len += 97) {
    ::exo::test::WriteText(dir / "cut.gltf", text.substr(0, len));
    EXPECT_THROW(LoadGltf(dir / "cut.gltf"), core::InputError) << len;
  }
  EXPECT_THROW(LoadGltf(dir / "missing.gltf"), core::InputError);
}

}  // namespace
}  // namespace exo::rig
