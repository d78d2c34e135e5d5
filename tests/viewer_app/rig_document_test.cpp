// The viewer's rig (viewer/app/rig_document.h) without a window: an automatic rig of the generated
// figure opened over the character, its skin against `exo pose --rig`'s path (rig::EvaluateRig on
// a freshly bound rig), muscle edits patched in place against a rig bound from the saved file, undo
// bit for bit, and the modified / saved state.
#include <gtest/gtest.h>

#include <cstring>

#include "app/document.h"
#include "app/rig_document.h"
#include "exo/core/offline/error.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/rig_file.h"
#include "alloc_counter.h"
#include "test_util.h"

namespace exo::test {
namespace {

namespace fs = std::filesystem;
using viewer::Document;
using viewer::SetRigDefinition;

bool SameBits(const core::Points3f& a, const core::Points3f& b) {
  return a.rows() == b.rows() && std::memcmp(a.data(), b.data(), sizeof(float) * static_cast<std::size_t>(a.size())) == 0;
}

/// An automatic rig of `character` written to `dir`/NAME.rig.json (what `exo rig init` writes).
fs::path WriteAutoRig(const fs::path& character, const fs::path& dir, const std::string& name) {
  core::ThreadPool pool(1);
  const rig::LoadedCharacter c = rig::LoadGltf(character);
  std::vector<std::string> report;
  rig::RigDefinition def = rig::InitRig(c.scene, rig::RigInitOptions{}, &report, pool);
  const fs::path out = dir / (name + ".rig.json");
  def.character = fs::absolute(character).lexically_relative(fs::absolute(out).parent_path());
  def.character_sha256 = rig::Sha256FileHex(character);
  rig::WriteRigFile(out, def);
  return out;
}

/// The rig's skin posed at the document's pose by a rig bound afresh from `file` (exo pose's path).
core::Points3f FreshRigSkin(const Document& doc, const fs::path& file) {
  core::ThreadPool pool(1);
  rig::RigDefinition def = rig::ReadRigFile(file);
  const rig::Rig r = rig::BuildRig(*doc.scene(), def, rig::RigBuildOptions{}, pool);
  rig::RigInstance in;
  in.Resize(r);
  in.locals = doc.pose()->locals;
  EXPECT_TRUE(rig::EvaluateRig(r, in, 0.0, pool));
  core::Points3f p(static_cast<Eigen::Index>(in.positions().size()), 3);
  for (std::size_t v = 0; v < in.positions().size(); ++v) p.row(static_cast<Eigen::Index>(v)) = in.positions()[v].transpose();
  return p;
}

/// The figure (assets/gltf/figure.glb) at t = 0.6 s with its automatic rig, written to `dir` as
/// figure.rig.json, opened and shown (the setup of most tests here); returns the rig file.
fs::path OpenFigureRig(Document& doc, const fs::path& dir) {
  const fs::path figure = GltfAsset("figure.glb");
  const fs::path file = fs::exists(dir / "figure.rig.json") ? dir / "figure.rig.json" : WriteAutoRig(figure, dir, "figure");
  doc.OpenModel(figure);
  doc.SetTime(0.6f);
  doc.OpenRig(file);
  doc.SetRigSkin(true);
  return file;
}

TEST(ViewerRigDocument, MuscleEditsPatchTheBoundRigExactlyAsABindWouldAndUndoBitForBit) {
  const auto dir = TempDir("viewer_app_rig");
  const fs::path figure = GltfAsset("figure.glb");
  const fs::path file = WriteAutoRig(figure, dir, "figure");
  Document doc;
  doc.OpenModel(figure);
  doc.SetTime(0.6f);
  const core::Points3f lbs = doc.deformed_mesh().positions;
  doc.OpenRig(file);
  ASSERT_NE(doc.rig(), nullptr);
  EXPECT_FALSE(doc.rig_skin());
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, lbs));  // opening a rig does not change the skin shown
  doc.SetRigSkin(true);
  EXPECT_FALSE(SameBits(doc.deformed_mesh().positions, lbs));
  // The viewer's rig skin is exo pose's: a rig bound from the file, evaluated at the same locals.
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, FreshRigSkin(doc, file)));
  EXPECT_FALSE(doc.modified());
  EXPECT_EQ(doc.rig()->builds(), 1);
  {  // playback: the pose, the rig's jobs, the copy into the document's mesh allocate nothing
    doc.SetTime(0.3f);
    AllocationCounter count;
    for (int f = 0; f < 10; ++f) doc.SetTime(0.3f + 0.02f * static_cast<float>(f));
    EXPECT_EQ(count.allocations(), 0u);
    EXPECT_EQ(doc.rig()->builds(), 1);
    doc.SetTime(0.6f);
  }

  // The first joint lattice gets a muscle (a bind), then its value changes (no bind).
  int layer = -1;
  for (std::size_t i = 0; i < doc.rig()->definition().layers.size() && layer < 0; ++i)
    if (doc.rig()->definition().layers[i].kind == rig::LayerDefKind::kJointLattice) layer = static_cast<int>(i);
  ASSERT_GE(layer, 0);
  const std::string base = "/layers/" + std::to_string(layer) + "/muscles";
  std::string error;
  ASSERT_TRUE(doc.Execute(std::make_unique<SetRigDefinition>(
                              base, doc.rig()->WithValue(base, nlohmann::json::parse(R"([{"name": "rounding", "value": 0, "driver": {"curve": [[0, 1], [1, 1]]}}])"))),
                          false, &error))
      << error;
  EXPECT_EQ(doc.rig()->builds(), 2);
  const core::Points3f zero = doc.deformed_mesh().positions;
  for (double v : {0.5, 1.5}) {  // a drag: two steps merged into one undo entry
    ASSERT_TRUE(doc.Execute(std::make_unique<SetRigDefinition>(base + "/0/value", doc.rig()->WithValue(base + "/0/value", v)),
                            v > 1.0, &error))
        << error;
  }
  EXPECT_EQ(doc.rig()->builds(), 2);  // patched, not bound
  EXPECT_TRUE(doc.modified());
  EXPECT_NE(doc.Title().find("figure.rig.json*"), std::string::npos) << doc.Title();
  const core::Points3f muscle = doc.deformed_mesh().positions;
  EXPECT_FALSE(SameBits(muscle, zero));
  // Saved and bound afresh, the rig gives the patched skin bit for bit.
  doc.rig()->SaveAs(dir / "muscle.rig.json");
  EXPECT_FALSE(doc.modified());
  EXPECT_TRUE(SameBits(muscle, FreshRigSkin(doc, dir / "muscle.rig.json")));
  EXPECT_EQ(rig::ReadRigFile(dir / "muscle.rig.json").layers[static_cast<std::size_t>(layer)].muscles[0].value, 1.5);

  ASSERT_TRUE(doc.Undo());  // the merged value edit
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, zero));
  EXPECT_EQ(doc.rig()->builds(), 2);
  ASSERT_TRUE(doc.Undo());  // the muscle
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, FreshRigSkin(doc, file)));
  ASSERT_TRUE(doc.Redo());
  ASSERT_TRUE(doc.Redo());
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, muscle));

  // Back to LBS: the LBS skin exactly; a value the rig refuses changes nothing.
  doc.SetRigSkin(false);
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, lbs));
  EXPECT_THROW(doc.rig()->WithValue("/layers/" + std::to_string(layer) + "/margin", 7), core::InputError);
}

TEST(ViewerRigDocument, RestPointDragsMoveTheSkinAndARigOfAnotherCharacterIsRefused) {
  const auto dir = TempDir("viewer_app_rig_drag");
  Document doc;
  const fs::path file = OpenFigureRig(doc, dir);
  const core::Points3f before = doc.deformed_mesh().positions;
  viewer::RigDocument& rd = *doc.rig();
  int layer = -1;  // the first lattice
  for (std::size_t l = 0; l < rd.layers().size() && layer < 0; ++l)
    if (rd.layers()[l].kind == rig::LayerDefKind::kJointLattice) layer = static_cast<int>(l);
  ASSERT_GE(layer, 0);
  std::string error;
  EXPECT_THROW(rd.WithPointsMoved(rd.definition(), rd.FindLayer("tail_0_chain"), {0}, {0, 0, 0}), core::InputError);
  ASSERT_TRUE(doc.Execute(std::make_unique<SetRigDefinition>("drag", rd.WithPointsMoved(rd.definition(), layer, {0, 1}, {0.0, 0.05, 0.0})),
                          false, &error))
      << error;
  EXPECT_FALSE(SameBits(before, doc.deformed_mesh().positions));
  const rig::LayerDef& l = rd.definition().layers[static_cast<std::size_t>(rd.layers()[static_cast<std::size_t>(layer)].definition_layer)];
  ASSERT_FALSE(l.point_offsets.empty());
  EXPECT_EQ(l.point_offsets[1], Eigen::Vector3d(0.0, 0.05, 0.0));
  EXPECT_EQ(l.point_offsets[2], Eigen::Vector3d::Zero());
  EXPECT_THROW(rd.WithPointsMoved(rd.definition(), layer, {100000}, {0, 0, 0}), core::InputError);
  doc.Undo();
  EXPECT_TRUE(SameBits(before, doc.deformed_mesh().positions));

  Document arm;
  arm.OpenModel(GltfAsset("arm.glb"));
  try {
    arm.OpenRig(file);
    FAIL() << "the figure's rig bound to the arm";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("figure.rig.json"), std::string::npos) << e.what();
  }
  EXPECT_EQ(arm.rig(), nullptr);
}

/// The first joint lattice of the definition, or -1.
int FirstJointLattice(const rig::RigDefinition& d) {
  for (std::size_t i = 0; i < d.layers.size(); ++i)
    if (d.layers[i].kind == rig::LayerDefKind::kJointLattice) return static_cast<int>(i);
  return -1;
}

// A driver curve edit patches the bound rig (no bind): its drivers are those of a rig bound afresh
// from the saved file (two muscles with the same curve share one driver until one's curve changes),
// the skin is that rig's bit for bit, and undo gives the skin back bit for bit.
TEST(ViewerRigDocument, CurveEditsPatchTheDriversExactlyAsABindWouldAndUndoBitForBit) {
  const auto dir = TempDir("viewer_app_rig_curve");
  Document doc;
  const fs::path file = OpenFigureRig(doc, dir);
  // The joint lattice whose joint is turned the most from its rest rotation at this pose.
  int layer = -1;
  float turned = 0.0f;
  for (std::size_t i = 0; i < doc.rig()->definition().layers.size(); ++i) {
    const rig::LayerDef& l = doc.rig()->definition().layers[i];
    const int j = doc.FindJoint(l.joint);
    if (l.kind != rig::LayerDefKind::kJointLattice || j < 0) continue;
    const float a = doc.scene()->skeleton.rest[static_cast<std::size_t>(j)].rotation.angularDistance(
        doc.pose()->locals[static_cast<std::size_t>(j)].rotation);
    if (a > turned) {
      turned = a;
      layer = static_cast<int>(i);
    }
  }
  ASSERT_GE(layer, 0);
  const std::string base = "/layers/" + std::to_string(layer) + "/muscles";
  std::string error;
  ASSERT_TRUE(doc.Execute(std::make_unique<SetRigDefinition>(
                              base, doc.rig()->WithValue(base, nlohmann::json::parse(R"([
                                  {"name": "rounding", "value": 1.5}, {"name": "creasing", "value": 1.0}])"))),
                          false, &error))
      << error;
  const int builds = doc.rig()->builds();
  ASSERT_EQ(doc.rig()->rig().muscles.size(), 2u);
  EXPECT_EQ(doc.rig()->rig().drivers.size(), 1u);  // the same default curve: one driver
  const core::Points3f before = doc.deformed_mesh().positions;
  const std::string curve = base + "/0/driver/curve";
  ASSERT_TRUE(doc.Execute(std::make_unique<SetRigDefinition>(curve, doc.rig()->WithValue(curve, nlohmann::json::parse("[[0, 0], [0.3, 0.9], [1.2, 1.6]]"))),
                          false, &error))
      << error;
  EXPECT_EQ(doc.rig()->builds(), builds);  // patched: nothing bound
  const core::Points3f edited = doc.deformed_mesh().positions;
  EXPECT_FALSE(SameBits(before, edited));
  ASSERT_EQ(doc.rig()->rig().drivers.size(), 2u);
  doc.rig()->SaveAs(dir / "curve.rig.json");
  EXPECT_TRUE(SameBits(edited, FreshRigSkin(doc, dir / "curve.rig.json")));
  {  // the drivers and the muscles' driver indices are those BuildRig writes
    core::ThreadPool pool(1);
    const rig::Rig fresh = rig::BuildRig(*doc.scene(), rig::ReadRigFile(dir / "curve.rig.json"), rig::RigBuildOptions{}, pool);
    const rig::Rig& mine = doc.rig()->rig();
    ASSERT_EQ(fresh.drivers.size(), mine.drivers.size());
    for (std::size_t d = 0; d < fresh.drivers.size(); ++d) {
      EXPECT_EQ(fresh.drivers[d].joint, mine.drivers[d].joint);
      EXPECT_EQ(fresh.drivers[d].curve.x, mine.drivers[d].curve.x);
      EXPECT_EQ(fresh.drivers[d].curve.y, mine.drivers[d].curve.y);
      EXPECT_EQ(fresh.drivers[d].curve.slope, mine.drivers[d].curve.slope);
    }
    for (std::size_t m = 0; m < fresh.muscles.size(); ++m) EXPECT_EQ(fresh.muscles[m].driver, mine.muscles[m].driver);
  }
  // The driver's state for the panel: the bend angle at this pose, through the curve.
  const viewer::RigDocument::DriverState st = doc.rig()->MuscleDriver(doc.rig()->LayerOfDefinition(layer), 0);
  ASSERT_NE(st.driver, nullptr);
  EXPECT_GT(st.angle, 0.05f);  // the figure bends its spine at 0.6 s
  EXPECT_EQ(st.drive, st.driver->curve.Evaluate(st.angle));
  // An invalid curve is refused by the bind and changes nothing.
  EXPECT_THROW(doc.rig()->WithValue(curve, nlohmann::json::parse("[[0, 0], [0, 1]]")), core::InputError);
  ASSERT_TRUE(doc.Undo());
  EXPECT_TRUE(SameBits(doc.deformed_mesh().positions, before));
  EXPECT_EQ(doc.rig()->rig().drivers.size(), 1u);
  EXPECT_EQ(doc.rig()->builds(), builds);
}

// A structural edit bound in the background gives the rig a bind on the calling thread gives, bit
// for bit; meanwhile the bound rig keeps being evaluated; an edit during the bind waits for it (the
// latest wins); a bind that fails reverts the definition and leaves the undo history.
TEST(ViewerRigDocument, BackgroundBindsEqualSynchronousOnesAndQueueLaterEdits) {
  const auto dir = TempDir("viewer_app_rig_background");
  Document sync, background;
  const fs::path file = OpenFigureRig(sync, dir);
  OpenFigureRig(background, dir);
  background.rig()->set_background_binds(true);
  const int layer = FirstJointLattice(sync.rig()->definition());
  ASSERT_GE(layer, 0);
  const std::string divisions = "/layers/" + std::to_string(layer) + "/lattice/divisions";
  const auto edit = [&](Document& doc, const nlohmann::json& value) {
    std::string error;
    EXPECT_TRUE(doc.Execute(std::make_unique<SetRigDefinition>(divisions, doc.rig()->WithValue(divisions, value)), false, &error)) << error;
  };
  const core::Points3f before = background.deformed_mesh().positions;
  edit(sync, {4, 4, 8});
  EXPECT_EQ(sync.rig()->builds(), 2);
  edit(background, {3, 3, 6});
  EXPECT_TRUE(background.rig()->binding());
  EXPECT_EQ(background.rig()->definition().layers[static_cast<std::size_t>(layer)].lattice.divisions[2], 6);
  EXPECT_TRUE(background.modified());
  background.SetTime(0.6f);  // the old rig still plays
  EXPECT_TRUE(SameBits(background.deformed_mesh().positions, before));
  EXPECT_THROW(background.rig()->SaveAs(dir / "elsewhere.rig.json"), core::InputError);  // while it binds
  EXPECT_FALSE(fs::exists(dir / "elsewhere.rig.json"));
  edit(background, {4, 4, 8});  // queued; cancels the running bind at its next layer
  EXPECT_EQ(background.rig()->definition().layers[static_cast<std::size_t>(layer)].lattice.divisions[2], 8);
  std::string error;
  EXPECT_EQ(background.PollRigBind(true, &error), viewer::RigDocument::BindPoll::kBound) << error;
  EXPECT_FALSE(background.rig()->binding());
  EXPECT_EQ(background.rig()->bound_definition().layers[static_cast<std::size_t>(layer)].lattice.divisions[2], 8);
  EXPECT_EQ(background.rig()->layers_bound(), 1);
  EXPECT_TRUE(SameBits(background.deformed_mesh().positions, sync.deformed_mesh().positions));
  EXPECT_FALSE(SameBits(background.deformed_mesh().positions, before));
  EXPECT_EQ(background.rig()->Text(), sync.rig()->Text());
  // Undo in the background too: back to the opened rig's skin, bit for bit.
  ASSERT_TRUE(background.Undo());
  EXPECT_EQ(background.PollRigBind(true, &error), viewer::RigDocument::BindPoll::kBound) << error;
  ASSERT_TRUE(background.Undo());
  EXPECT_EQ(background.PollRigBind(true, &error), viewer::RigDocument::BindPoll::kBound) << error;
  EXPECT_TRUE(SameBits(background.deformed_mesh().positions, before));
  EXPECT_FALSE(background.modified());
  // A lattice that reaches no skin fails in the bind: the definition goes back, the edit is undone.
  const std::string origin = "/layers/" + std::to_string(layer) + "/lattice/origin";
  ASSERT_TRUE(background.Execute(std::make_unique<SetRigDefinition>(origin, background.rig()->WithValue(origin, {100.0, 100.0, 100.0})),
                                 false, &error))
      << error;
  EXPECT_TRUE(background.rig()->binding());
  EXPECT_EQ(background.PollRigBind(true, &error), viewer::RigDocument::BindPoll::kFailed);
  EXPECT_NE(error.find("layers[" + std::to_string(layer) + "]"), std::string::npos) << error;
  EXPECT_FALSE(background.modified());
  EXPECT_TRUE(SameBits(background.deformed_mesh().positions, before));
  EXPECT_FALSE(background.can_undo());
}

}  // namespace
}  // namespace exo::test
