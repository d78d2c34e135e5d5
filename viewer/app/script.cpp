#include "app/script.h"

#include "exo/core/offline/spec_node.h"

namespace exo::viewer {

std::vector<ScriptAction> ReadScript(const std::filesystem::path& path) {
  const core::SpecNode root = core::ReadSpecFile(path);
  std::vector<ScriptAction> out;
  for (std::size_t i = 0; i < root.ArraySize(); ++i) {
    const core::SpecNode n = root.At(i);
    n.ExpectObject();
    ScriptAction a;
    a.where = path.string() + ": " + n.path();
    const std::string kind =
        n["action"].Choice({"open", "set", "select_deformer", "select_joint", "set_rotation", "reset_pose",
                            "drag_point", "undo", "redo", "save", "screenshot", "camera", "time", "skinning",
                            "autosave", "frames", "box_select", "drag_skin", "export_mesh", "check"});
    using K = ScriptAction::Kind;
    if (auto e = n.Find("expect_error")) a.expect_error = e->String();
    if (kind == "open") {
      a.kind = K::kOpen;
      a.path = n["path"].Path();
    } else if (kind == "set") {
      a.kind = K::kSet;
      a.pointer = n["pointer"].String();
      a.value = n["value"].json();
    } else if (kind == "select_deformer") {
      a.kind = K::kSelectDeformer;
      a.index = static_cast<int>(n["index"].Integer());
    } else if (kind == "select_joint") {
      a.kind = K::kSelectJoint;
      a.joint = n["joint"].String();
    } else if (kind == "set_rotation") {
      a.kind = K::kSetRotation;
      a.joint = n["joint"].String();
      a.euler_degrees = n["euler_degrees"].Vec3().cast<float>();
    } else if (kind == "reset_pose") {
      a.kind = K::kResetPose;
    } else if (kind == "drag_point") {
      a.kind = K::kDragPoint;
      a.index = static_cast<int>(n.Integer("deformer", 0));
      if (auto p = n.Find("points"))
        for (std::size_t k = 0; k < p->ArraySize(); ++k) a.points.push_back(static_cast<int>(p->At(k).Integer()));
      a.delta_px = n["delta_px"].Vec2().cast<float>();
      a.constraint = n.Choice("constraint", {"view", "x", "y", "z"}, "view");
    } else if (kind == "undo") {
      a.kind = K::kUndo;
    } else if (kind == "redo") {
      a.kind = K::kRedo;
    } else if (kind == "save") {
      a.kind = K::kSave;
      if (auto p = n.Find("path")) a.path = p->Path();
    } else if (kind == "screenshot") {
      a.kind = K::kScreenshot;
      a.path = n["path"].Path();
      a.ui = n.Bool("ui", false);
    } else if (kind == "camera") {
      a.kind = K::kCamera;
      if (auto v = n.Find("view")) a.view = v->Choice({"front", "side", "top", "three-quarter"});
      a.frame = n.Bool("frame", false);
      a.frame_selected = n.Bool("frame_selected", false);
    } else if (kind == "time") {
      a.kind = K::kTime;
      a.seconds = n["seconds"].Number();
      if (auto an = n.Find("animation")) a.text = an->json().is_string() ? an->String() : an->json().dump();
    } else if (kind == "skinning") {
      a.kind = K::kSkinning;
      a.text = n["mode"].Choice({"lbs", "dqs"});
    } else if (kind == "box_select") {
      a.kind = K::kBoxSelect;
      a.index = static_cast<int>(n.Integer("deformer", 0));
      a.from_px = n["from_px"].Vec2().cast<float>();
      a.to_px = n["to_px"].Vec2().cast<float>();
    } else if (kind == "drag_skin") {
      a.kind = K::kDragSkin;
      a.index = static_cast<int>(n.Integer("deformer", 0));
      a.vertex = static_cast<int>(n["vertex"].Integer());
      a.delta_px = n["delta_px"].Vec2().cast<float>();
      a.constraint = n.Choice("constraint", {"view", "x", "y", "z"}, "view");
    } else if (kind == "export_mesh") {
      a.kind = K::kExportMesh;
      a.path = n["path"].Path();
    } else if (kind == "check") {
      a.kind = K::kCheck;
      if (auto m = n.Find("modified")) a.check_modified = m->Bool();
      if (auto t = n.Find("title_contains")) a.check_title = t->String();
      if (auto p = n.Find("selected_points")) a.check_selected_points = static_cast<int>(p->Integer());
      if (auto j = n.Find("selected_joint")) a.check_joint = j->String();
    } else if (kind == "frames") {
      a.kind = K::kFrames;
      a.index = static_cast<int>(n["count"].Integer());
      if (a.index < 1) n["count"].Fail("expected at least 1");
      a.seconds = n.Number("step", 1.0 / 60.0);
    } else {
      a.kind = K::kAutosave;
    }
    n.Finish();
    out.push_back(std::move(a));
  }
  return out;
}

}  // namespace exo::viewer
