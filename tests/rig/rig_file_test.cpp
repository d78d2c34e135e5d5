// The rig file: SHA-256 against FIPS 180 vectors, definition → file → definition field by field,
// the same skin bit for bit from both, and every kind of bad input named by file and JSON path.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <functional>
#include <numbers>
#include <regex>

#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/rig_build.h"
#include "exo/rig/offline/rig_file.h"
#include "exo/rig/rig.h"
#include "gltf_builder.h"
#include "test_util.h"

namespace exo::rig {
namespace {

using nlohmann::json;

TEST(Sha256, MatchesTheFips180Vectors) {
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  // One million 'a' (FIPS 180-2 appendix B.3): many blocks.
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // Lengths around the padding boundary (55, 56, 63, 64 bytes) differ from each other.
  EXPECT_NE(Sha256Hex(std::string(55, 'x')), Sha256Hex(std::string(56, 'x')));
  EXPECT_NE(Sha256Hex(std::string(63, 'x')), Sha256Hex(std::string(64, 'x')));
}

// The tube character of the glTF tests (along +Y from 0 to 2, radius 0.2, joints joint0..joint3 at
// y = 0, 0.5, 1, 1.5), written as a .glb.
struct TubeFixture {
  std::filesystem::path dir, glb;
  LoadedCharacter character;
};

TubeFixture WriteTube(const std::string& name) {
  TubeFixture f;
  f.dir = test::TempDir(name);
  f.glb = f.dir / "tube.glb";
  test::TubeOptions o;
  o.rings = 41;
  o.around = 16;
  test::TubeCharacter(o).Write(f.glb);
  f.character = LoadGltf(f.glb);
  return f;
}

// A box lattice around the tube with U along +Y over [y0, y1] (S = +Z, T = +X: S × T = U).
LatticeBox TubeBox(double y0, double y1, std::array<int, 3> divisions) {
  LatticeBox b;
  const double W = 0.25;
  b.origin = Eigen::Vector3d(-W, y0, -W);
  b.axes = Eigen::Matrix3d::Zero();
  b.axes.col(0) = Eigen::Vector3d(0, 0, 2 * W);
  b.axes.col(1) = Eigen::Vector3d(2 * W, 0, 0);
  b.axes.col(2) = Eigen::Vector3d(0, y1 - y0, 0);
  b.divisions = divisions;
  b.degree = {2, 2, 3};
  return b;
}

// A closed box cage (outward quads) over [lo, hi].
core::Cage BoxCage(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  core::Cage c;
  c.mesh.positions.resize(8, 3);
  for (int i = 0; i < 8; ++i)
    c.mesh.positions.row(i) << (i & 1 ? hi.x() : lo.x()), (i & 2 ? hi.y() : lo.y()), (i & 4 ? hi.z() : lo.z());
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : faces) c.mesh.AddFace(std::vector<std::int32_t>(f, f + 4));
  c.creases.push_back({0, 1, 1.5f});
  c.corners.push_back({7, 2.0f});
  return c;
}

// A definition with every layer kind and every field set away from its default.
RigDefinition FullDefinition(const TubeFixture& f) {
  RigDefinition d;
  d.character = "tube.glb";
  d.character_sha256 = Sha256FileHex(f.glb);
  d.skinning = SkinningMethod::kDualQuaternion;

  LayerDef joint;
  joint.name = "knee";
  joint.kind = LayerDefKind::kJointLattice;
  joint.joint = "joint2";
  joint.end_joint = "joint3";
  joint.lattice = TubeBox(0.8, 1.2, {2, 2, 8});
  joint.blend_start = 0.2;
  joint.contact = false;  // both off-default, so the round trip must carry them
  joint.preserve_volume = false;
  joint.blend_end = 0.8;
  joint.margin = 0.2;
  joint.correction = 0.75;
  MuscleDef crease;
  crease.name = "creasing";
  crease.value = 0.3;
  crease.driver.joint = "joint2";
  crease.driver.measure = DriverMeasure::kSwing;
  crease.driver.axis = Eigen::Vector3d(0, 0, 1);
  crease.driver.curve_x = {0.0, 0.5, 1.2};
  crease.driver.curve_y = {0.0, 0.4, 1.0};
  joint.muscles.push_back(crease);
  MuscleDef round;
  round.name = "rounding";
  round.value = -0.1;
  joint.muscles.push_back(round);
  joint.secondary = {2.5, 0.3};
  for (int k = 0; k < 3 * 3 * 9; ++k) joint.point_offsets.push_back(Eigen::Vector3d(0.001 * k, -0.0005 * k, 1.0 / 3.0 * 1e-3));
  d.layers.push_back(joint);

  LayerDef bone;
  bone.name = "shin";
  bone.kind = LayerDefKind::kBoneLattice;
  bone.joint = "joint1";
  bone.lattice = TubeBox(0.55, 0.95, {2, 2, 5});
  bone.length_in = 0.2;
  bone.length_out = 0.15;
  bone.correction = 0.0;
  MuscleDef bicep;
  bicep.name = "bicep";
  bicep.value = 0.5;
  bicep.driver.measure = DriverMeasure::kTwist;
  bone.muscles.push_back(bicep);
  for (int k = 0; k < 3 * 3 * 6; ++k) bone.attachments.push_back({{"joint1", 0.75}, {"joint0", 0.25}});
  d.layers.push_back(bone);

  LayerDef cage;
  cage.name = "hip";
  cage.kind = LayerDefKind::kCage;
  cage.joint = "joint1";  // reaches the skin joint1 carries
  cage.cage = BoxCage(Eigen::Vector3f(-0.3f, 0.05f, -0.3f), Eigen::Vector3f(0.3f, 0.45f, 0.3f));
  cage.cage_level = 1;
  cage.margin = 0.1;
  cage.correction = 0.5;
  d.layers.push_back(cage);

  LayerDef chain;
  chain.name = "tail";
  chain.kind = LayerDefKind::kPolyline;
  chain.chain = {"joint2", "joint3"};
  chain.polyline_radius = 0.5;
  chain.enabled = false;
  d.layers.push_back(chain);

  LayerDef travel;
  travel.name = "bump";
  travel.kind = LayerDefKind::kTravelling;
  travel.joint = "joint0";
  travel.lattice = TubeBox(1.3, 1.7, {2, 2, 3});
  for (int k = 0; k < 3 * 3 * 4; ++k) travel.displacements.push_back(Eigen::Vector3d(k == 13 ? 0.05 : 0.0, 0, 0));
  d.layers.push_back(travel);

  CorrectiveDef c;
  c.layer = "knee";
  c.joints = {"joint2"};
  c.features = {{0, 0, 0}, {0, 0, 0.5}};
  c.offsets.assign(2, std::vector<Eigen::Vector3d>(3 * 3 * 9, Eigen::Vector3d::Zero()));
  c.offsets[1][10] = Eigen::Vector3d(0.01, 0.02, -0.03);
  d.correctives.push_back(c);
  return d;
}

void ExpectSameLayer(const LayerDef& a, const LayerDef& b, const std::string& where) {
  SCOPED_TRACE(where);
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.enabled, b.enabled);
  EXPECT_EQ(a.joint, b.joint);
  EXPECT_EQ(a.end_joint, b.end_joint);
  EXPECT_EQ(a.lattice.origin, b.lattice.origin);
  EXPECT_EQ(a.lattice.axes, b.lattice.axes);
  EXPECT_EQ(a.lattice.divisions, b.lattice.divisions);
  EXPECT_EQ(a.lattice.degree, b.lattice.degree);
  EXPECT_EQ(a.blend_start, b.blend_start);
  EXPECT_EQ(a.blend_end, b.blend_end);
  EXPECT_EQ(a.contact, b.contact);
  EXPECT_EQ(a.preserve_volume, b.preserve_volume);
  EXPECT_EQ(a.length_in, b.length_in);
  EXPECT_EQ(a.length_out, b.length_out);
  EXPECT_EQ(a.margin, b.margin);
  EXPECT_EQ(a.correction, b.correction);
  ASSERT_EQ(a.muscles.size(), b.muscles.size());
  for (std::size_t m = 0; m < a.muscles.size(); ++m) {
    EXPECT_EQ(a.muscles[m].name, b.muscles[m].name);
    EXPECT_EQ(a.muscles[m].value, b.muscles[m].value);
    EXPECT_EQ(a.muscles[m].driver.joint, b.muscles[m].driver.joint);
    EXPECT_EQ(a.muscles[m].driver.measure, b.muscles[m].driver.measure);
    EXPECT_EQ(a.muscles[m].driver.axis, b.muscles[m].driver.axis);
    EXPECT_EQ(a.muscles[m].driver.curve_x, b.muscles[m].driver.curve_x);
    EXPECT_EQ(a.muscles[m].driver.curve_y, b.muscles[m].driver.curve_y);
  }
  EXPECT_EQ(a.secondary.frequency, b.secondary.frequency);
  EXPECT_EQ(a.secondary.damping_ratio, b.secondary.damping_ratio);
  EXPECT_EQ(a.point_offsets, b.point_offsets);
  EXPECT_EQ(a.attachments, b.attachments);
  EXPECT_EQ(a.cage.mesh.positions, b.cage.mesh.positions);
  EXPECT_EQ(a.cage.mesh.face_offsets, b.cage.mesh.face_offsets);
  EXPECT_EQ(a.cage.mesh.face_vertices, b.cage.mesh.face_vertices);
  ASSERT_EQ(a.cage.creases.size(), b.cage.creases.size());
  for (std::size_t i = 0; i < a.cage.creases.size(); ++i) {
    EXPECT_EQ(a.cage.creases[i].a, b.cage.creases[i].a);
    EXPECT_EQ(a.cage.creases[i].b, b.cage.creases[i].b);
    EXPECT_EQ(a.cage.creases[i].sharpness, b.cage.creases[i].sharpness);
  }
  ASSERT_EQ(a.cage.corners.size(), b.cage.corners.size());
  for (std::size_t i = 0; i < a.cage.corners.size(); ++i) {
    EXPECT_EQ(a.cage.corners[i].vertex, b.cage.corners[i].vertex);
    EXPECT_EQ(a.cage.corners[i].sharpness, b.cage.corners[i].sharpness);
  }
  EXPECT_EQ(a.cage_level, b.cage_level);
  EXPECT_EQ(a.chain, b.chain);
  EXPECT_EQ(a.polyline_radius, b.polyline_radius);
  EXPECT_EQ(a.displacements, b.displacements);
}

void ExpectSameDefinition(const RigDefinition& a, const RigDefinition& b) {
  EXPECT_EQ(a.schema_version, b.schema_version);
  EXPECT_EQ(a.character, b.character);
  EXPECT_EQ(a.character_sha256, b.character_sha256);
  EXPECT_EQ(a.skinning, b.skinning);
  ASSERT_EQ(a.layers.size(), b.layers.size());
  for (std::size_t i = 0; i < a.layers.size(); ++i) ExpectSameLayer(a.layers[i], b.layers[i], "layers[" + std::to_string(i) + "]");
  ASSERT_EQ(a.correctives.size(), b.correctives.size());
  for (std::size_t i = 0; i < a.correctives.size(); ++i) {
    EXPECT_EQ(a.correctives[i].layer, b.correctives[i].layer);
    EXPECT_EQ(a.correctives[i].joints, b.correctives[i].joints);
    EXPECT_EQ(a.correctives[i].features, b.correctives[i].features);
    EXPECT_EQ(a.correctives[i].offsets, b.correctives[i].offsets);
  }
}

// The skin at a bent pose (joint1 and joint2 bent about X and Z, joint0 moved), with normals.
std::vector<core::Vec3f> BentSkin(const Rig& rig) {
  RigInstance in;
  in.Resize(rig);
  in.SetRest(rig);
  for (std::size_t j = 1; j < in.locals.size(); ++j)
    in.locals[j].rotation = Eigen::Quaternionf(Eigen::AngleAxisf(0.4f * static_cast<float>(j), Eigen::Vector3f::UnitZ())) *
                            Eigen::Quaternionf(Eigen::AngleAxisf(0.2f, Eigen::Vector3f::UnitX()));
  in.locals[0].translation += Eigen::Vector3f(0.1f, 0.2f, 0.0f);
  core::SerialRunner serial;
  EXPECT_TRUE(EvaluateRig(rig, in, 0.0, serial));
  std::vector<core::Vec3f> out(in.positions().begin(), in.positions().end());
  out.insert(out.end(), in.normals().begin(), in.normals().end());
  return out;
}

TEST(RigFile, RoundTripsEveryFieldAndBuildsTheSameSkin) {
  const TubeFixture f = WriteTube("rigfile_roundtrip");
  const RigDefinition def = FullDefinition(f);
  const std::filesystem::path file = f.dir / "tube.rig.json";
  WriteRigFile(file, def);
  const RigDefinition back = ReadRigFile(file);
  ExpectSameDefinition(def, back);
  EXPECT_EQ(back.source, file.string());
  // Writing what was read gives the same text.
  EXPECT_EQ(RigDefinitionToJson(back), test::ReadText(file));

  core::SerialRunner serial;
  RigDefinition named = def;
  named.source = "code";
  const Rig from_code = BuildRig(f.character.scene, named, {}, serial);
  const LoadedRig loaded = LoadRigFile(file, {}, serial);
  EXPECT_TRUE(loaded.warnings.empty());
  const std::vector<core::Vec3f> a = BentSkin(from_code), b = BentSkin(loaded.rig);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 0u);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!test::SameBits(a[i], b[i])) ++differ;
  EXPECT_EQ(differ, 0u);
  // The layers really did something: the bent skin is not the character's plain skinning.
  RigDefinition plain = def;
  plain.layers.clear();
  plain.correctives.clear();
  const std::vector<core::Vec3f> c = BentSkin(BuildRig(f.character.scene, plain, {}, serial));
  float moved = 0.0f;
  for (std::size_t i = 0; i < a.size() / 2; ++i) moved = std::max(moved, (a[i] - c[i]).norm());
  EXPECT_GT(moved, 1e-3f);
  EXPECT_EQ(loaded.summary.layers.size(), 4u);  // the disabled polyline is not bound
}

TEST(RigFile, DefaultsMayBeLeftOut) {
  const RigDefinition d = ParseRigDefinition(
      R"({"schema_version": 1, "character": "a.glb", "character_sha256": ")" + std::string(64, 'a') +
          R"(", "layers": [{"kind": "bone_lattice", "joint": "j",
              "lattice": {"origin": [0, 0, 0], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}}]})",
      "min.rig.json");
  ASSERT_EQ(d.layers.size(), 1u);
  const LayerDef def;
  EXPECT_EQ(d.layers[0].margin, def.margin);
  EXPECT_EQ(d.layers[0].lattice.divisions, def.lattice.divisions);
  EXPECT_EQ(d.layers[0].lattice.degree, def.lattice.degree);
  EXPECT_EQ(d.layers[0].length_in, def.length_in);
  EXPECT_FALSE(d.layers[0].correction.has_value());
  EXPECT_EQ(d.skinning, SkinningMethod::kLinear);
}

// Loads `file` after `edit` changed its JSON; returns the error message ("" when it loaded).
std::string LoadEdited(const TubeFixture& f, const std::function<void(json&)>& edit, const RigFileOptions& options = {}) {
  const std::filesystem::path file = f.dir / "edited.rig.json";
  json j = json::parse(RigDefinitionToJson(FullDefinition(f)));
  edit(j);
  test::WriteText(file, j.dump(1));
  try {
    core::SerialRunner serial;
    (void)LoadRigFile(file, options, serial);
  } catch (const core::InputError& e) {
    return e.what();
  }
  return "";
}

TEST(RigFile, BadInputNamesTheFileAndTheJsonPath) {
  const TubeFixture f = WriteTube("rigfile_errors");
  const std::string file = (f.dir / "edited.rig.json").string();
  EXPECT_EQ(LoadEdited(f, [](json&) {}), "");
  struct Case {
    const char* what;
    std::function<void(json&)> edit;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {"unknown root field", [](json& j) { j["colour"] = 1; }, "colour: unknown field"},
      {"unknown layer field", [](json& j) { j["layers"][0]["blend"] = 1; }, "layers[0].blend: unknown field"},
      {"another kind's field", [](json& j) { j["layers"][0]["chain"] = {"a", "b"}; },
       "layers[0].chain: not a field of a joint_lattice layer"},
      {"unknown lattice field", [](json& j) { j["layers"][1]["lattice"]["size"] = 1; }, "layers[1].lattice.size: unknown field"},
      {"unknown joint", [](json& j) { j["layers"][4]["joint"] = "forearm_L"; }, "layers[4].joint: no node named \"forearm_L\""},
      {"unknown joint of a disabled layer", [](json& j) { j["layers"][3]["chain"][1] = "tail_9"; },
       "layers[3].chain[1]: no node named \"tail_9\""},
      {"unknown driver joint", [](json& j) { j["layers"][0]["muscles"][0]["driver"]["joint"] = "hip"; },
       "layers[0].muscles[0].driver.joint: no node named \"hip\""},
      {"unknown attachment joint", [](json& j) { j["layers"][1]["attachments"][3][1][0] = "nope"; },
       "layers[1].attachments[3][1]: no node named \"nope\""},
      {"unknown corrective joint", [](json& j) { j["correctives"][0]["joints"][0] = "nope"; },
       "correctives[0].joints[0]: no node named \"nope\""},
      {"corrective of no layer", [](json& j) { j["correctives"][0]["layer"] = "elbow"; }, "correctives[0].layer: no layer named \"elbow\""},
      {"wrong type", [](json& j) { j["layers"][0]["margin"] = "0.1"; }, "layers[0].margin: expected a number, got a string"},
      {"wrong type of a joint", [](json& j) { j["layers"][0]["joint"] = 3; }, "layers[0].joint: expected a string"},
      {"not an integer", [](json& j) { j["layers"][0]["lattice"]["divisions"][2] = 2.5; },
       "layers[0].lattice.divisions[2]: expected an integer"},
      {"out of range", [](json& j) { j["layers"][0]["margin"] = 0.9; }, "layers[0].margin: must be in (0, 0.5]"},
      {"correction out of range", [](json& j) { j["layers"][2]["correction"] = -0.5; }, "layers[2].correction: must be in [0, 1]"},
      {"blend order", [](json& j) { j["layers"][0]["blend_end"] = 0.1; }, "layers[0].blend_end: must be greater than blend_start"},
      {"contact type", [](json& j) { j["layers"][0]["contact"] = 3; }, "layers[0].contact"},
      {"negative frequency", [](json& j) { j["layers"][0]["secondary"]["frequency"] = -1; },
       "layers[0].secondary.frequency: must be in [0, 1e6] Hz"},
      {"cage level", [](json& j) { j["layers"][2]["level"] = 9; }, "layers[2].level: must be 0..6"},
      {"divisions", [](json& j) { j["layers"][1]["lattice"]["divisions"] = {2, 0, 5}; }, "layers[1].lattice.divisions[1]: must be in 1..64"},
      {"degenerate lattice", [](json& j) { j["layers"][1]["lattice"]["axes"][2] = {0, 0, 0}; }, "layers[1].lattice: "},
      {"point count", [](json& j) { j["layers"][0]["point_offsets"].erase(0); },
       "layers[0].point_offsets: expected 81 offsets (one per control point), got 80"},
      {"vector size", [](json& j) { j["layers"][0]["point_offsets"][5] = {1, 2}; },
       "layers[0].point_offsets[5]: expected an array of 3 numbers, got 2 elements"},
      {"attachment sum", [](json& j) { j["layers"][1]["attachments"][7][0][1] = 0.5; }, "layers[1].attachments[7]: weights sum to"},
      {"unknown muscle", [](json& j) { j["layers"][1]["muscles"][0]["name"] = "creasing"; },
       "layers[1].muscles[0].name: unknown muscle \"creasing\" for a bone_lattice"},
      {"curve order", [](json& j) { j["layers"][0]["muscles"][0]["driver"]["curve"][2][0] = 0.1; },
       "layers[0].muscles[0].driver.curve[2]: key angles must increase"},
      {"unknown measure", [](json& j) { j["layers"][0]["muscles"][0]["driver"]["measure"] = "roll"; },
       "layers[0].muscles[0].driver.measure: \"roll\" is not one of"},
      {"lattice with no skin inside", [](json& j) { j["layers"][1]["lattice"]["origin"] = {10, 10, 10}; },
       "layers[1].lattice: no skin vertex of its bones inside the lattice"},
      {"open cage", [](json& j) { j["layers"][2]["cage"]["faces"].erase(5); }, "layers[2].cage: "},
      {"cage index", [](json& j) { j["layers"][2]["cage"]["faces"][1][2] = 8; },
       "layers[2].cage.faces[1][2]: vertex index out of range (8 positions)"},
      {"schema version", [](json& j) { j["schema_version"] = 2; }, "schema_version: unsupported version 2"},
      {"missing character", [](json& j) { j.erase("character"); }, "character: missing (required)"},
      {"bad hash text", [](json& j) { j["character_sha256"] = "abc"; }, "character_sha256: expected 64 lowercase hex digits"},
      {"changed character", [](json& j) { j["character_sha256"] = std::string(64, '0'); },
       "character_sha256: " + (f.dir / "tube.glb").string() + " is not the character the rig was made for"},
      {"missing character file", [](json& j) { j["character"] = "gone.glb"; }, "gone.glb"},
      {"duplicate layer name", [](json& j) { j["layers"][1]["name"] = "knee"; }, "layers[1].name: \"knee\" is also the name of layers[0]"},
  };
  for (const Case& c : cases) {
    const std::string message = LoadEdited(f, c.edit);
    EXPECT_NE(message.find(c.expected), std::string::npos) << c.what << ": got \"" << message << "\"";
    // Every message names the file (the glTF's own errors name the glTF).
    EXPECT_TRUE(message.find(file) != std::string::npos || message.find("gone.glb") != std::string::npos)
        << c.what << ": " << message;
  }
  // Syntax errors and numbers beyond a double name the file too.
  const std::filesystem::path bad = f.dir / "syntax.rig.json";
  test::WriteText(bad, "{\"schema_version\": 1,\n \"margin\": NaN}");
  EXPECT_THROW(
      {
        try {
          (void)ReadRigFile(bad);
        } catch (const core::InputError& e) {
          EXPECT_NE(std::string(e.what()).find(bad.string() + ":2:"), std::string::npos) << e.what();
          throw;
        }
      },
      core::InputError);
  test::WriteText(bad, "{\"schema_version\": 1e400}");
  EXPECT_THROW((void)ReadRigFile(bad), core::InputError);
}

TEST(RigFile, AChangedCharacterLoadsWhenAllowedWithAWarning) {
  const TubeFixture f = WriteTube("rigfile_changed");
  RigFileOptions allow;
  allow.allow_changed_character = true;
  const std::filesystem::path file = f.dir / "tube.rig.json";
  RigDefinition def = FullDefinition(f);
  def.character_sha256 = std::string(64, 'f');
  WriteRigFile(file, def);
  core::SerialRunner serial;
  EXPECT_THROW((void)LoadRigFile(file, {}, serial), core::InputError);
  const LoadedRig loaded = LoadRigFile(file, allow, serial);
  ASSERT_FALSE(loaded.warnings.empty());
  EXPECT_NE(loaded.warnings[0].find("--allow-changed-character"), std::string::npos);
}

TEST(RigFile, AFailedWriteKeepsTheOldFile) {
  const TubeFixture f = WriteTube("rigfile_atomic");
  const std::filesystem::path file = f.dir / "tube.rig.json";
  test::WriteText(file, "old");
  // A folder where the file should go cannot be replaced by the rename.
  const std::filesystem::path folder = f.dir / "taken.rig.json";
  std::filesystem::create_directories(folder / "inside");
  EXPECT_THROW(WriteRigFile(folder, FullDefinition(f)), core::InputError);
  EXPECT_TRUE(std::filesystem::is_directory(folder / "inside"));
  WriteRigFile(file, FullDefinition(f));
  EXPECT_NE(test::ReadText(file), "old");
  // No temporary left beside it.
  std::size_t entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(f.dir)) ++entries;
  EXPECT_EQ(entries, 3u);  // tube.glb, tube.rig.json, taken.rig.json/
}

// docs/rig.md's worked example is a real file: docs/rig-example.rig.json, for RiggedSimple. It
// parses, every field docs/rig.md lists is a field the reader knows, and with the shared assets it
// binds to the character its hash names.
TEST(RigFile, TheDocumentedExampleLoads) {
  const std::filesystem::path example = test::SourceDir() / "docs" / "rig-example.rig.json";
  const RigDefinition d = ReadRigFile(example);
  EXPECT_FALSE(d.layers.empty());
  // The example in docs/rig.md is the file, verbatim.
  const std::string doc = test::ReadText(test::SourceDir() / "docs" / "rig.md");
  const std::string text = test::ReadText(example);
  EXPECT_NE(doc.find("```json\n" + text + "```"), std::string::npos) << "docs/rig.md does not quote docs/rig-example.rig.json verbatim";
  EXPECT_NO_THROW((void)ParseRigDefinition(RigDefinitionToJson(d), "rewritten"));
  if (test::SharedDir().empty()) {
    if (test::RequireShared()) FAIL() << "../shared is missing (EXO_REQUIRE_SHARED=1)";
    return;
  }
  RigFileOptions o;
  o.character = test::SharedDir() / "assets" / "RiggedSimple" / "glTF-Binary" / "RiggedSimple.glb";
  core::SerialRunner serial;
  const LoadedRig loaded = LoadRigFile(example, o, serial);
  EXPECT_TRUE(loaded.warnings.empty());
  EXPECT_EQ(loaded.summary.layers.size(), d.layers.size());
}

}  // namespace
}  // namespace exo::rig
