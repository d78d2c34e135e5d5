// The viewer's document (viewer/app) without a window or a GL context: opening OBJ and glTF
// models, commands with undo/redo (bit for bit), control point drags of lattices and cages, the
// deduplicated warnings, posing through rig::PosedMesh's layout.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cstring>
#include <memory>
#include <string>

#include "app/command.h"
#include "app/document.h"
#include "exo/core/offline/obj.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/scene.h"
#include "test_util.h"
#include "viewer_app/app_test_gltf.h"

namespace exo::test {
namespace {

using nlohmann::json;
using viewer::Document;
using viewer::SetSpecValue;

const std::filesystem::path kArm = AssetsDir() / "arm.obj";

/// The bits of a #V by 3 float matrix (so -0 and 0 differ, as a renderer's upload would not care).
bool SameBits(const core::Points3f& a, const core::Points3f& b) {
  return a.rows() == b.rows() && std::memcmp(a.data(), b.data(), sizeof(float) * static_cast<std::size_t>(a.size())) == 0;
}

struct Snapshot {
  core::Points3f positions, normals;
  json spec;
  explicit Snapshot(const Document& d)
      : positions(d.deformed_mesh().positions), normals(d.deformed_mesh().normals), spec(d.spec()) {}
};
::testing::AssertionResult Same(const Snapshot& s, const Document& d) {
  if (!SameBits(s.positions, d.deformed_mesh().positions)) return ::testing::AssertionFailure() << "positions differ";
  if (!SameBits(s.normals, d.deformed_mesh().normals)) return ::testing::AssertionFailure() << "normals differ";
  if (s.spec != d.spec()) return ::testing::AssertionFailure() << "spec " << d.spec().dump() << " != " << s.spec.dump();
  return ::testing::AssertionSuccess();
}

bool Set(Document& doc, const std::string& pointer, const json& value, bool merge = false, std::string* why = nullptr) {
  std::string error;
  const bool ok = doc.Execute(std::make_unique<SetSpecValue>(json::json_pointer(pointer), value), merge, &error);
  if (why) *why = error;
  return ok;
}

TEST(ViewerDocument, OpensAnObjAsRead) {
  Document doc;
  EXPECT_FALSE(doc.has_model());
  doc.OpenModel(kArm);
  const core::Mesh obj = core::ReadObj(kArm);
  ASSERT_TRUE(doc.has_model());
  EXPECT_EQ(doc.rest_mesh().vertex_count(), obj.vertex_count());
  EXPECT_EQ(doc.rest_mesh().face_count(), obj.face_count());
  EXPECT_TRUE(SameBits(doc.posed_mesh().positions, obj.positions));
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, obj.positions));  // an empty spec
  EXPECT_TRUE(doc.deformed_mesh().has_normals());
  EXPECT_TRUE(doc.parts().empty());
  EXPECT_FALSE(doc.has_skeleton());
  EXPECT_FALSE(doc.modified());
  EXPECT_NE(doc.Title().find("arm.obj"), std::string::npos) << doc.Title();
}

TEST(ViewerDocument, AMissingOrMalformedModelLeavesTheDocumentUnchanged) {
  Document doc;
  doc.OpenModel(kArm);
  const Snapshot before(doc);
  const auto dir = TempDir("viewer_app_bad");
  WriteText(dir / "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 40\n");
  try {
    doc.OpenModel(dir / "bad.obj");
    FAIL() << "opened a malformed OBJ";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("bad.obj:4: face index 40 out of range"), std::string::npos) << e.what();
  }
  EXPECT_THROW(doc.OpenModel(dir / "model.ply"), std::exception);
  EXPECT_TRUE(Same(before, doc));
  EXPECT_EQ(doc.model_path(), kArm);
}

TEST(ViewerDocument, SpecCommandsUndoAndRedoBitForBit) {
  Document doc;
  doc.OpenModel(kArm);
  const Snapshot s0(doc);
  ASSERT_TRUE(Set(doc, "/deformers", json::parse(R"([{"type": "taper", "axis": "z", "range": [0, 1], "scale": [1, 0.6]}])")));
  const Snapshot s1(doc);
  EXPECT_FALSE(SameBits(s0.positions, s1.positions));
  EXPECT_TRUE(doc.modified());
  ASSERT_TRUE(Set(doc, "/deformers/-", json::parse(R"({"type": "twist", "axis": "z", "rate": 2.0})")));
  const Snapshot s2(doc);
  EXPECT_FALSE(SameBits(s1.positions, s2.positions));
  EXPECT_EQ(doc.undo_label(), "Edit /deformers/1");  // the appended element

  // An invalid edit changes nothing and adds no undo step.
  std::string why;
  EXPECT_FALSE(Set(doc, "/deformers/0/range", json::array({1, 1}), false, &why));
  EXPECT_NE(why.find("range"), std::string::npos) << why;
  EXPECT_TRUE(Same(s2, doc));
  EXPECT_EQ(doc.undo_label(), "Edit /deformers/1");  // the appended element

  ASSERT_TRUE(doc.Undo());
  EXPECT_TRUE(Same(s1, doc));
  ASSERT_TRUE(doc.Undo());
  EXPECT_TRUE(Same(s0, doc));
  EXPECT_FALSE(doc.modified());
  EXPECT_FALSE(doc.can_undo());
  EXPECT_FALSE(doc.Undo());
  ASSERT_TRUE(doc.Redo());
  EXPECT_TRUE(Same(s1, doc));
  ASSERT_TRUE(doc.Redo());
  EXPECT_TRUE(Same(s2, doc));
  EXPECT_FALSE(doc.can_redo());
  // A new edit after an undo clears the redo stack.
  ASSERT_TRUE(doc.Undo());
  ASSERT_TRUE(Set(doc, "/deformers/0/scale", json::array({1, 0.3})));
  EXPECT_FALSE(doc.can_redo());
}

TEST(ViewerDocument, MergedEditsOfOneValueAreOneUndoStep) {
  Document doc;
  doc.OpenModel(kArm);
  ASSERT_TRUE(Set(doc, "/deformers", json::parse(R"([{"type": "twist", "axis": "z", "rate": 0.5}])")));
  const Snapshot s1(doc);
  for (double rate : {1.0, 1.5, 2.0, 2.5}) ASSERT_TRUE(Set(doc, "/deformers/0/rate", rate, /*merge=*/true));
  const Snapshot s2(doc);
  EXPECT_EQ(doc.spec()["deformers"][0]["rate"], 2.5);
  ASSERT_TRUE(doc.Undo());
  EXPECT_TRUE(Same(s1, doc));  // one step back past all four
  ASSERT_TRUE(doc.Redo());
  EXPECT_TRUE(Same(s2, doc));
}

/// Moves control point `point` of spec entry `deformer` by `delta` as a viewport drag does
/// (ControlPointSet::Edit → SetSpecValue).
bool DragPoint(Document& doc, int deformer, int point, const core::Vec3f& delta, bool merge = false) {
  const viewer::ControlPointSet* set = doc.FindControlPoints(deformer);
  if (!set) return false;
  std::vector<core::Vec3f> moved = set->control_points;
  moved[static_cast<std::size_t>(point)] += delta;
  auto [pointer, value] = set->Edit(doc.spec(), moved);
  std::string error;
  const bool ok = doc.Execute(std::make_unique<SetSpecValue>(pointer, std::move(value)), merge, &error);
  EXPECT_TRUE(ok) << error;
  return ok;
}

void ExpectDragChangesTheMeshAndUndoRestoresIt(const std::filesystem::path& spec, int point) {
  Document doc;
  doc.OpenModel(kArm);
  doc.OpenSpec(spec);
  const viewer::ControlPointSet* set = doc.FindControlPoints(0);
  ASSERT_NE(set, nullptr);
  ASSERT_LT(point, static_cast<int>(set->control_points.size()));
  const core::Vec3f p0 = set->control_points[static_cast<std::size_t>(point)];
  const Snapshot s0(doc);
  const core::Vec3f delta(0.05f, -0.03f, 0.02f);
  // A continuous drag: three moves, merged into one undo step.
  ASSERT_TRUE(DragPoint(doc, 0, point, delta / 3.0f));
  ASSERT_TRUE(DragPoint(doc, 0, point, delta / 3.0f, true));
  ASSERT_TRUE(DragPoint(doc, 0, point, delta / 3.0f, true));
  const Snapshot s1(doc);
  EXPECT_TRUE(doc.modified());
  EXPECT_FALSE(SameBits(s0.positions, s1.positions));
  // The point is where the drag put it, and the mesh moved where it depends on it only.
  set = doc.FindControlPoints(0);
  ASSERT_NE(set, nullptr);
  EXPECT_LT((set->control_points[static_cast<std::size_t>(point)] - (p0 + delta)).norm(), 1e-5f);
  int moved = 0;
  for (Eigen::Index v = 0; v < s0.positions.rows(); ++v) moved += s0.positions.row(v) != s1.positions.row(v);
  EXPECT_GT(moved, 0);
  ASSERT_TRUE(doc.Undo());
  EXPECT_TRUE(Same(s0, doc));
  EXPECT_FALSE(doc.modified());
  EXPECT_EQ(doc.FindControlPoints(0)->control_points[static_cast<std::size_t>(point)], p0);
  ASSERT_TRUE(doc.Redo());
  EXPECT_TRUE(Same(s1, doc));
}

TEST(ViewerDocument, DraggingALatticePointMovesTheMeshAndUndoRestoresItExactly) {
  ExpectDragChangesTheMeshAndUndoRestoresIt(AssetsDir() / "demo" / "arm-ffd.json", 7);
}

TEST(ViewerDocument, DraggingACagePointMovesTheMeshAndUndoRestoresItExactly) {
  ExpectDragChangesTheMeshAndUndoRestoresIt(AssetsDir() / "demo" / "arm-cage.json", 3);
}

TEST(ViewerDocument, AGltfIsPosedThroughTheLibrarysPosedMesh) {
  const auto dir = TempDir("viewer_app_gltf");
  const auto path = WriteColumnGltf(dir);
  Document doc;
  doc.OpenModel(path);
  ASSERT_TRUE(doc.has_skeleton());
  ASSERT_EQ(doc.rest_mesh().vertex_count(), 20);
  ASSERT_EQ(doc.rest_mesh().face_count(), 32);
  ASSERT_EQ(doc.parts().size(), 1u);
  EXPECT_EQ(doc.parts()[0].vertex_count, 20);
  EXPECT_EQ(doc.parts()[0].face_count, 32);
  EXPECT_EQ(doc.animation(), 0);
  // The same bits as rig::PosedMesh of the same pose, at every change of pose.
  const rig::Scene scene = rig::LoadGltf(path).scene;
  core::ThreadPool pool;
  auto expect_library_pose = [&](const char* when) {
    const core::Mesh reference = rig::PosedMesh(scene, *doc.pose(), doc.skinning(), pool);
    EXPECT_TRUE(SameBits(doc.posed_mesh().positions, reference.positions)) << when;
    EXPECT_EQ(doc.posed_mesh().face_vertices, reference.face_vertices) << when;
  };
  expect_library_pose("open");
  const int tip = doc.FindJoint("tip");
  ASSERT_GE(tip, 0);
  // Joints as rig files refer to them: the name, nodes[N] (the glTF node index), #N (the joint).
  EXPECT_EQ(doc.JointName(tip), "tip");
  const std::string by_index = "nodes[" + std::to_string(scene.node_of_joint[static_cast<std::size_t>(tip)]) + "]";
  EXPECT_EQ(doc.FindJoint(by_index), tip);
  EXPECT_EQ(doc.FindJoint("#" + std::to_string(tip)), tip);
  EXPECT_EQ(doc.FindJoint("nodes[999]"), -1);
  const Snapshot s0(doc);
  std::string error;
  ASSERT_TRUE(doc.Execute(std::make_unique<viewer::SetJointRotation>(
                              tip, Eigen::Quaternionf(Eigen::AngleAxisf(0.8f, Eigen::Vector3f::UnitX()))),
                          false, &error))
      << error;
  expect_library_pose("rotated");
  const Snapshot s1(doc);
  EXPECT_FALSE(SameBits(s0.positions, s1.positions));
  // The ring at z = 0 is the root's alone: it stays.
  for (Eigen::Index v = 0; v < 4; ++v) EXPECT_EQ(s0.positions.row(v), s1.positions.row(v)) << v;
  doc.SetSkinning(rig::SkinningMethod::kDualQuaternion);
  expect_library_pose("dqs");
  doc.SetSkinning(rig::SkinningMethod::kLinear);
  EXPECT_TRUE(Same(s1, doc));
  ASSERT_TRUE(doc.Undo());
  EXPECT_TRUE(Same(s0, doc));
  EXPECT_TRUE(doc.posed_joints().empty());
  ASSERT_TRUE(doc.Redo());
  EXPECT_TRUE(Same(s1, doc));
  doc.SetTime(0.25f);
  expect_library_pose("t = 0.25");
}

TEST(ViewerDocument, ABindThatFailsOnEveryFrameIsOneWarning) {
  const auto dir = TempDir("viewer_app_warn");
  const auto path = WriteColumnGltf(dir);
  // A taper without "range" binds to the mesh's extent along z, which the animation flattens.
  WriteText(dir / "taper.json", R"({"deformers": [{"type": "taper", "axis": "z", "scale": [1, 0.5]}]})");
  Document doc;
  doc.OpenModel(path);
  doc.OpenSpec(dir / "taper.json");
  EXPECT_TRUE(doc.warnings().empty());
  doc.SetTime(0.25f);  // half squashed: still binds
  EXPECT_TRUE(doc.warnings().empty());
  for (int frame = 0; frame < 100; ++frame) doc.SetTime(0.5f + 0.004f * static_cast<float>(frame));
  ASSERT_EQ(doc.warnings().size(), 1u);
  EXPECT_NE(doc.warnings()[0].find("flat"), std::string::npos) << doc.warnings()[0];
  // The pose is shown undeformed meanwhile.
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, doc.posed_mesh().positions));
  doc.AddWarning("another");
  doc.AddWarning("another");
  EXPECT_EQ(doc.warnings().size(), 2u);
  // A new model starts its own list.
  doc.OpenModel(kArm);
  EXPECT_TRUE(doc.warnings().empty());
}

// The column with a material whose base colour texture cannot be drawn: bytes that are not an
// image, or a file that is not there. The document opens, draws the primitive with the material's
// factor and no texture, and says why once, naming the file and the image.
TEST(ViewerDocument, ATextureThatCannotBeReadOrDecodedIsAWarningAndTheFactorStays) {
  const auto dir = TempDir("viewer_app_bad_texture");
  const auto path = WriteColumnGltf(dir);
  const struct {
    const char* uri;
    const char* expected;
  } cases[] = {{"data:image/png;base64,bm90IGFuIGltYWdl", "column.gltf: images[0]: cannot be decoded"},
               {"missing.png", "images[0]"}};
  for (const auto& c : cases) {
    SCOPED_TRACE(c.uri);
    json doc_json = json::parse(ReadText(path));
    doc_json["meshes"][0]["primitives"][0]["material"] = 0;
    doc_json["materials"] = json::array({json{
        {"pbrMetallicRoughness", {{"baseColorFactor", {0.2, 0.4, 0.6, 1.0}}, {"baseColorTexture", {{"index", 0}}}}},
        {"alphaMode", "MASK"}, {"alphaCutoff", 0.3}, {"doubleSided", true}}});
    doc_json["textures"] = json::array({json{{"source", 0}}});
    doc_json["images"] = json::array({json{{"uri", c.uri}}});
    WriteText(path, doc_json.dump());
    Document doc;
    ASSERT_NO_THROW(doc.OpenModel(path));
    ASSERT_EQ(doc.materials().materials.size(), 1u);
    const viewer::DisplayMaterial& m = doc.materials().materials[0];
    EXPECT_EQ(m.texture, -1);
    EXPECT_TRUE(m.base_color.isApprox(Eigen::Vector4f(0.2f, 0.4f, 0.6f, 1.0f)));
    EXPECT_EQ(m.alpha_mode, rig::AlphaMode::kMask);
    EXPECT_FLOAT_EQ(m.alpha_cutoff, 0.3f);
    EXPECT_TRUE(m.double_sided);
    ASSERT_EQ(doc.parts().size(), 1u);
    EXPECT_EQ(doc.parts()[0].material, 0);
    std::string all;
    for (const std::string& w : doc.warnings()) all += w + "\n";
    EXPECT_NE(all.find(c.expected), std::string::npos) << all;
    EXPECT_EQ(all.find("images[0]"), all.rfind("images[0]")) << "said once: " << all;
  }
}

}  // namespace
}  // namespace exo::test
