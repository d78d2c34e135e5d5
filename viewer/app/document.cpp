#include "app/document.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/cage_deformer.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/ffd_deformer.h"
#include "exo/core/offline/obj.h"
#include "exo/core/offline/spec_node.h"
#include "exo/rig/offline/gltf.h"
#include "exo/rig/offline/node_names.h"

namespace exo::viewer {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
double MillisecondsSince(Document::Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Document::Clock::now() - t0).count();
}
}  // namespace

Document::Document()
    : spec_(json{{"deformers", json::array()}}),
      saved_spec_(spec_),
      stack_(std::make_unique<core::DeformStack>()),
      pool_(std::make_unique<core::ThreadPool>()) {}
Document::~Document() = default;

std::unique_ptr<core::DeformStack> Document::RunSpec(const json& spec, const core::Mesh& posed, core::Mesh* out) {
  const fs::path name = spec_path_.empty() ? fs::path("(unsaved spec)") : spec_path_;
  auto stack = std::make_unique<core::DeformStack>(core::ParseDeformStack(core::SpecNode(spec, name)));
  if (stack->deformers.empty()) {
    *out = posed;
  } else {
    *out = stack->Run(posed, *pool_);
  }
  output_normals_ = out->has_normals();
  if (!out->has_normals()) core::RecomputeNormals(*out);
  return stack;
}

void Document::Redeform() {
  const auto t0 = Clock::now();
  if (stack_->deformers.empty()) {
    output_normals_ = posed_.mesh.has_normals();
    deformed_.positions = posed_.mesh.positions;
    deformed_.normals = posed_.mesh.normals;
    if (!deformed_.has_normals()) core::RecomputeNormals(deformed_);
  } else {
    try {
      core::Mesh out = stack_->Run(posed_.mesh, *pool_);
      output_normals_ = out.has_normals();
      if (!out.has_normals()) core::RecomputeNormals(out);
      deformed_.positions.swap(out.positions);
      deformed_.normals.swap(out.normals);
    } catch (const std::exception& e) {
      // A spec bound to the rest pose may not bind to every pose (a flat range, say): show the pose.
      AddWarning(e.what());
      deformed_.positions = posed_.mesh.positions;
      deformed_.normals = posed_.mesh.normals;
    }
  }
  deform_ms_ += MillisecondsSince(t0);
  ComputeLattices();
  ++mesh_revision_;
}

void Document::ComputeLattices() {
  // The lattices as the bound stack deforms with them (defaults and constraints resolved by the
  // ffd entry itself); stack_ always holds the bound stack of spec_.
  lattices_.clear();
  cages_.clear();
  for (std::size_t i = 0; i < stack_->deformers.size(); ++i) {
    if (std::optional<core::BoundCage> cage = core::BoundCageOf(*stack_->deformers[i])) {
      cages_.push_back(MakeCageView(static_cast<int>(i), std::move(*cage)));
      continue;
    }
    std::optional<core::BoundFfdLattice> bound = core::BoundLatticeOf(*stack_->deformers[i]);
    if (!bound) continue;
    LatticeView v;
    v.kind = ControlPointSet::Kind::kLattice;
    v.lattice = bound->lattice;
    v.edges = core::FfdLatticeEdges(bound->lattice);
    v.deformer = static_cast<int>(i);
    v.rest_points = std::move(bound->rest_control_points);
    v.control_points = std::move(bound->control_points);
    v.absolute = bound->absolute;
    lattices_.push_back(std::move(v));
  }
}

void Document::AddWarning(std::string warning) {
  if (std::find(warnings_.begin(), warnings_.end(), warning) == warnings_.end()) warnings_.push_back(std::move(warning));
}

const LatticeView* Document::FindLattice(int deformer) const {
  for (const LatticeView& v : lattices_)
    if (v.deformer == deformer) return &v;
  return nullptr;
}

const ControlPointSet* Document::FindControlPoints(int deformer) const {
  if (const LatticeView* l = FindLattice(deformer)) return l;
  for (const CageView& c : cages_)
    if (c.deformer == deformer) return &c;
  return nullptr;
}

std::vector<const ControlPointSet*> Document::ControlPointSets() const {
  std::vector<const ControlPointSet*> out;
  for (const LatticeView& l : lattices_) out.push_back(&l);
  for (const CageView& c : cages_) out.push_back(&c);
  std::sort(out.begin(), out.end(), [](const auto* a, const auto* b) { return a->deformer < b->deformer; });
  return out;
}

core::Points3f Document::ReachingPositions(int deformer) {
  if (deformer <= 0) return posed_.mesh.positions;
  json prefix = {{"deformers", json::array()}};
  for (int i = 0; i < deformer; ++i) prefix["deformers"].push_back(spec_["deformers"][static_cast<std::size_t>(i)]);
  const fs::path name = spec_path_.empty() ? fs::path("(unsaved spec)") : spec_path_;
  core::DeformStack stack = core::ParseDeformStack(core::SpecNode(prefix, name));
  return stack.Run(posed_.mesh, *pool_).positions;
}

void Document::ExportDeformedMesh(const fs::path& path) const {
  // The OBJ's own attributes (texture coordinates, groups; a glTF's one group per primitive).
  core::ObjMesh out = core::WithObjAttributes(deformed_, rest_);
  if (!output_normals_) out.normals.resize(0, 3);  // as `exo deform` writes it: display normals stay here
  core::WriteObj(out, path);
}

void Document::Repose() {
  if (!scene_) return;
  const auto t0 = Clock::now();
  const rig::Animation* anim =
      animation_ >= 0 && animation_ < static_cast<int>(scene_->animations.size())
          ? &scene_->animations[static_cast<std::size_t>(animation_)]
          : nullptr;
  rig::EvaluatePose(*scene_, anim, time_, pose_);
  if (!posed_joints_.empty()) {
    for (const auto& [j, q] : posed_joints_) pose_.locals[static_cast<std::size_t>(j)].rotation = q;
    rig::UpdatePose(*scene_, pose_);
  }
  if (rig_skin()) {
    rig_->Evaluate(pose_.locals, posed_.mesh.positions, posed_.mesh.normals, *pool_);
  } else {
    rig::PoseMesh(*scene_, pose_, skinning_, *pool_, posed_);
    if (rig_) rig_->PosePoints(pose_.locals, *pool_);  // the layers follow the skeleton
  }
  deform_ms_ = MillisecondsSince(t0);
  Redeform();
}

void Document::OpenModel(const fs::path& path) {
  const std::string ext = Lower(path.extension().string());
  rig::PosedMeshLayout layout;  // the OBJ as read, or the glTF's primitives laid out as one mesh
  core::ObjMesh attributes;  // what the file carries besides the mesh (OBJ: vt, groups; glTF: a group per primitive)
  std::unique_ptr<rig::Scene> scene;
  std::vector<Eigen::Vector2f> uvs;
  std::vector<Eigen::Vector4f> colors;
  DisplayMaterials materials;
  std::vector<std::string> warnings;
  if (ext == ".obj") {
    attributes = core::ReadObj(path);
    layout.mesh = attributes;
  } else if (ext == ".gltf" || ext == ".glb") {
    rig::GltfLoadOptions options;
    options.load_images = true;  // for the base colour textures
    rig::LoadedCharacter character = rig::LoadGltf(path, options);
    materials = ReadDisplayMaterials(character);
    scene = std::make_unique<rig::Scene>(std::move(character.scene));
    warnings = std::move(character.warnings);
    warnings.insert(warnings.end(), materials.warnings.begin(), materials.warnings.end());
    // Every primitive one after the other (rig::LayOutPosedMesh), each with its own material:
    // the texture coordinates its base colour texture samples and its vertex colours.
    layout = rig::LayOutPosedMesh(*scene);
    attributes = rig::SceneObjMesh(*scene, layout.mesh);
    const auto nv = static_cast<std::size_t>(layout.mesh.vertex_count());
    bool any_uvs = false, any_colors = false;
    for (const rig::PosedMeshPart& part : layout.parts) {
      const rig::Primitive& prim = scene->meshes[static_cast<std::size_t>(
          scene->instances[static_cast<std::size_t>(part.instance)].mesh)].primitives[static_cast<std::size_t>(part.primitive)];
      const int set = part.material >= 0 ? materials.materials[static_cast<std::size_t>(part.material)].texcoord : 0;
      const auto& tc = set == 1 ? prim.texcoords1 : prim.texcoords;
      if (set <= 1 && tc.rows() == part.vertex_count && part.vertex_count > 0) {
        if (!any_uvs) uvs.assign(nv, Eigen::Vector2f::Zero());
        any_uvs = true;
        for (Eigen::Index v = 0; v < tc.rows(); ++v)
          uvs[static_cast<std::size_t>(part.first_vertex + v)] = tc.row(v).transpose();
      }
      if (prim.colors.rows() == part.vertex_count && part.vertex_count > 0) {
        if (!any_colors) colors.assign(nv, Eigen::Vector4f::Ones());
        any_colors = true;
        for (Eigen::Index v = 0; v < prim.colors.rows(); ++v)
          colors[static_cast<std::size_t>(part.first_vertex + v)] = prim.colors.row(v).transpose();
      }
    }
  } else {
    throw core::InputError(path.string() + ": unsupported model type \"" + ext + "\" (expected .obj, .gltf or .glb)");
  }
  if (layout.mesh.face_count() == 0 && layout.mesh.vertex_count() == 0 && !scene)
    throw core::InputError(path.string() + ": the mesh has no vertices");

  // Pose (glTF: animation 0 at t = 0, or the rest pose) and run the spec before committing.
  std::unique_ptr<rig::Scene> old_scene = std::move(scene_);
  rig::ScenePose old_pose = std::move(pose_);
  scene_ = std::move(scene);
  int animation = -1;
  if (scene_) {
    pose_ = {};
    pose_.Resize(*scene_);
    animation = scene_->animations.empty() ? -1 : 0;
    const auto t0 = Clock::now();
    rig::EvaluatePose(*scene_, animation >= 0 ? &scene_->animations[0] : nullptr, 0.0f, pose_);
    rig::PoseMesh(*scene_, pose_, skinning_, *pool_, layout);
    deform_ms_ = MillisecondsSince(t0);
  }
  core::Mesh deformed;
  std::unique_ptr<core::DeformStack> stack;
  try {
    stack = RunSpec(spec_, layout.mesh, &deformed);
  } catch (...) {
    scene_ = std::move(old_scene);
    pose_ = std::move(old_pose);
    throw;
  }
  // Commit.
  rig_.reset();  // bound to the old character
  rig_skin_ = false;
  node_names_ = scene_ ? std::make_unique<rig::NodeNames>(*scene_) : nullptr;
  stack_ = std::move(stack);
  rest_ = core::WithObjAttributes(layout.mesh, attributes);
  posed_ = std::move(layout);
  deformed_ = std::move(deformed);
  uvs_ = std::move(uvs);
  colors_ = std::move(colors);
  materials_ = std::move(materials);
  warnings_.clear();
  for (std::string& w : warnings) AddWarning(std::move(w));
  model_path_ = path;
  animation_ = animation;
  time_ = 0.0f;
  posed_joints_.clear();
  selection.joint = -1;
  selection.points.clear();
  // Undo entries that pose joints refer to the old skeleton: drop the history of poses, keep specs'.
  undo_.clear();
  redo_.clear();
  bone_joints_.clear();
  bones_.clear();
  if (scene_) {
    std::set<int> in_skin;
    for (const rig::Skin& s : scene_->skins) in_skin.insert(s.joints.begin(), s.joints.end());
    bone_joints_.assign(in_skin.begin(), in_skin.end());
    for (int j : bone_joints_) {
      const int p = scene_->skeleton.parents[static_cast<std::size_t>(j)];
      if (p >= 0 && in_skin.count(p)) bones_.emplace_back(p, j);
    }
  }
  ComputeLattices();
  ++mesh_revision_;
  ++topology_revision_;
}

void Document::OpenSpec(const fs::path& path) {
  const core::SpecNode root = core::ReadSpecFile(path);
  const fs::path old_path = spec_path_;
  spec_path_ = path;
  core::Mesh out;
  try {
    stack_ = RunSpec(root.json(), posed_.mesh, &out);
  } catch (...) {
    spec_path_ = old_path;
    throw;
  }
  deformed_ = std::move(out);
  spec_ = saved_spec_ = root.json();
  ComputeLattices();
  ++mesh_revision_;
  undo_.clear();
  redo_.clear();
  state_ = saved_state_ = next_state_++;
  last_autosave_.reset();
  selection.deformer = -1;
  selection.points.clear();
}

// --- skeleton ----------------------------------------------------------------------------------

Eigen::Vector3f Document::JointPosition(int j) const {
  return pose_.world_from_joint[static_cast<std::size_t>(j)].topRightCorner<3, 1>();
}

std::string Document::JointName(int j) const {
  if (!scene_ || !node_names_ || j < 0 || j >= scene_->skeleton.joint_count()) return "";
  return node_names_->Reference(j);
}

int Document::FindJoint(const std::string& name) const {
  if (!scene_) return -1;
  if (!name.empty() && name[0] == '#') {
    char* end = nullptr;
    const long j = std::strtol(name.c_str() + 1, &end, 10);
    return end && !*end && j >= 0 && j < scene_->skeleton.joint_count() ? static_cast<int>(j) : -1;
  }
  return node_names_ ? node_names_->Find(name) : -1;
}

void Document::SetAnimation(int animation) {
  if (!scene_) return;
  animation_ = animation >= 0 && animation < static_cast<int>(scene_->animations.size()) ? animation : -1;
  Repose();
}

void Document::SetTime(float seconds) {
  if (!scene_) return;
  time_ = seconds;
  Repose();
}

float Document::duration() const {
  if (!scene_ || animation_ < 0) return 0.0f;
  return scene_->animations[static_cast<std::size_t>(animation_)].duration;
}

core::Bounds3f Document::FrameBounds() {
  core::Bounds3f b = core::ComputeBounds(core::AsSpan(deformed_.positions));
  if (!scene_ || animation_ < 0 || animation_ >= static_cast<int>(scene_->animations.size())) return b;
  const rig::Animation& anim = scene_->animations[static_cast<std::size_t>(animation_)];
  // The times: every key and every frame at 30 fps; more than kFrameSamples are thinned evenly
  // (the first and the last kept).
  std::vector<float> times;
  for (const rig::AnimationSampler& s : anim.samplers) times.insert(times.end(), s.times.begin(), s.times.end());
  const int frames = static_cast<int>(std::min(std::ceil(std::max(anim.duration, 0.0f) * 30.0f), 100000.0f));
  for (int f = 0; f <= frames; ++f) times.push_back(std::min(static_cast<float>(f) / 30.0f, anim.duration));
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end()), times.end());
  if (static_cast<int>(times.size()) > kFrameSamples) {
    std::vector<float> kept(static_cast<std::size_t>(kFrameSamples));
    for (int k = 0; k < kFrameSamples; ++k)
      kept[static_cast<std::size_t>(k)] =
          times[static_cast<std::size_t>(std::llround(static_cast<double>(k) * static_cast<double>(times.size() - 1) /
                                                      static_cast<double>(kFrameSamples - 1)))];
    times.swap(kept);
  }
  rig::ScenePose pose = pose_;
  rig::PosedMeshLayout posed = posed_;
  for (const float t : times) {
    rig::EvaluatePose(*scene_, &anim, t, pose);
    if (!posed_joints_.empty()) {
      for (const auto& [j, q] : posed_joints_) pose.locals[static_cast<std::size_t>(j)].rotation = q;
      rig::UpdatePose(*scene_, pose);
    }
    rig::PoseMesh(*scene_, pose, skinning_, *pool_, posed);
    const core::Bounds3f at = core::ComputeBounds(core::AsSpan(posed.mesh.positions));
    b.min = b.min.cwiseMin(at.min);
    b.max = b.max.cwiseMax(at.max);
  }
  return b;
}

void Document::SetSkinning(rig::SkinningMethod method) {
  skinning_ = method;
  Repose();
}

Eigen::Quaternionf Document::JointRotation(int j) const {
  if (const auto it = posed_joints_.find(j); it != posed_joints_.end()) return it->second;
  return pose_.locals[static_cast<std::size_t>(j)].rotation;
}

void Document::ReplaceJointRotation(int j, const std::optional<Eigen::Quaternionf>& rotation) {
  if (rotation) posed_joints_[j] = rotation->normalized();
  else posed_joints_.erase(j);
  Repose();
}

std::map<int, Eigen::Quaternionf> Document::PosedJointsFor(std::span<const rig::Transform> locals) const {
  std::map<int, Eigen::Quaternionf> out;
  if (!scene_) return out;
  const rig::Animation* anim =
      animation_ >= 0 && animation_ < static_cast<int>(scene_->animations.size())
          ? &scene_->animations[static_cast<std::size_t>(animation_)]
          : nullptr;
  rig::ScenePose pose = pose_;
  rig::EvaluatePose(*scene_, anim, time_, pose);
  for (std::size_t j = 0; j < locals.size() && j < pose.locals.size(); ++j) {
    const Eigen::Quaternionf& a = pose.locals[j].rotation;
    const Eigen::Quaternionf& b = locals[j].rotation;
    if (a.coeffs() != b.coeffs()) out[static_cast<int>(j)] = b;
  }
  return out;
}

void Document::ReplacePosedJoints(std::map<int, Eigen::Quaternionf> posed) {
  posed_joints_ = std::move(posed);
  Repose();
}

// --- editing -----------------------------------------------------------------------------------

bool Document::Execute(std::unique_ptr<Command> command, bool merge, std::string* error) {
  if (!command->Do(*this, error)) return false;
  redo_.clear();
  const int after = next_state_++;
  if (merge && !undo_.empty() && undo_.back().after == state_ && undo_.back().command->MergeWith(*command)) {
    undo_.back().after = after;
  } else {
    undo_.push_back({std::move(command), state_, after});
  }
  state_ = after;
  return true;
}

bool Document::Undo() {
  if (undo_.empty()) return false;
  Entry e = std::move(undo_.back());
  undo_.pop_back();
  e.command->Undo(*this);
  state_ = e.before;
  redo_.push_back(std::move(e));
  return true;
}

bool Document::Redo() {
  if (redo_.empty()) return false;
  Entry e = std::move(redo_.back());
  redo_.pop_back();
  std::string error;
  if (!e.command->Do(*this, &error)) return false;  // cannot happen: it was valid when done
  state_ = e.after;
  undo_.push_back(std::move(e));
  return true;
}

std::string Document::Title() const {
  std::string t = model_path_.empty() ? std::string("(no model)") : model_path_.filename().string();
  t += " \xe2\x80\x94 ";  // em dash
  t += spec_path_.empty() ? std::string("(unsaved spec)") : spec_path_.filename().string();
  if (spec_modified()) t += "*";
  if (rig_) t += " \xe2\x80\x94 " + rig_->path().filename().string() + (rig_->modified() ? "*" : "");
  return t;
}

json Document::SpecValue(const json::json_pointer& pointer) const {
  return spec_.contains(pointer) ? spec_.at(pointer) : json();
}

bool Document::ReplaceSpecValue(const json::json_pointer& pointer, const std::optional<json>& value,
                                std::string* error) {
  json candidate = spec_;
  try {
    if (value) {
      candidate[pointer] = *value;
    } else if (candidate.contains(pointer)) {
      json& parent = candidate.at(pointer.parent_pointer());
      if (parent.is_object()) parent.erase(pointer.back());
      else parent.erase(static_cast<std::size_t>(std::stoul(pointer.back())));
    }
    const auto t0 = Clock::now();
    if (!ApplyCageEdit(candidate)) {
      core::Mesh out;
      auto stack = RunSpec(candidate, posed_.mesh, &out);
      stack_ = std::move(stack);
      deformed_ = std::move(out);
    }
    deform_ms_ = MillisecondsSince(t0);
    spec_ = std::move(candidate);
    ComputeLattices();
    ++mesh_revision_;
  } catch (const std::exception& e) {
    if (error) *error = e.what();
    return false;
  }
  return true;
}

bool Document::ApplyCageEdit(const json& candidate) {
  // Only entry i changed, it is a bound cage, and only its "deformed" / "displacements" changed,
  // to displacements: the binding (which depends on the rest cage, level, tags and the mesh
  // reaching the entry) stays; the entries after i are bound again to the new output.
  const json& old_list = spec_["deformers"];
  const json& new_list = candidate["deformers"];
  if (!old_list.is_array() || !new_list.is_array() || old_list.size() != new_list.size() ||
      old_list.size() != stack_->deformers.size())
    return false;
  json old_rest = spec_, new_rest = candidate;
  int changed = -1;
  for (std::size_t i = 0; i < old_list.size(); ++i) {
    if (old_list[i] == new_list[i]) continue;
    if (changed >= 0) return false;
    changed = static_cast<int>(i);
  }
  if (changed < 0) return false;
  const std::size_t i = static_cast<std::size_t>(changed);
  json a = old_list[i], b = new_list[i];
  if (!a.is_object() || !b.is_object()) return false;
  a.erase("deformed");
  a.erase("displacements");
  const json d = b.value("displacements", json());
  b.erase("displacements");
  if (a != b || b.contains("deformed") || !d.is_array()) return false;
  old_rest["deformers"][i] = a;
  new_rest["deformers"][i] = a;
  if (old_rest != new_rest) return false;  // the stack's own options ("normals") changed
  std::vector<Eigen::Vector3d> disp;
  for (const json& v : d) {
    if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number()) return false;
    disp.emplace_back(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
  }
  if (!core::SetCageDeformedPoints(*stack_->deformers[i], disp)) return false;  // not a bound cage: unchanged
  try {
    core::Mesh out = stack_->Run(posed_.mesh, *pool_, nullptr, i + 1);
    output_normals_ = out.has_normals();
    if (!out.has_normals()) core::RecomputeNormals(out);
    deformed_ = std::move(out);
  } catch (...) {
    // An entry after the cage does not bind to its new output: bind the old spec again (it was
    // valid) and let the full path report the candidate's error.
    stack_ = RunSpec(spec_, posed_.mesh, &deformed_);
    return false;
  }
  return true;
}

// --- saving ------------------------------------------------------------------------------------

std::string Document::SpecText() const { return spec_.dump(2) + "\n"; }

void Document::Save() {
  if (spec_path_.empty()) throw core::InputError("the spec has no file yet: use Save As");
  core::WriteFileAtomically(spec_path_, SpecText());
  saved_state_ = state_;
  saved_spec_ = spec_;
  std::error_code ec;
  fs::remove(AutosavePath(), ec);  // the autosave is older than what was just saved
}

void Document::SaveAs(const fs::path& path) {
  core::WriteFileAtomically(path, SpecText());
  std::error_code ec;
  fs::remove(AutosavePath(), ec);
  spec_path_ = path;
  saved_state_ = state_;
  saved_spec_ = spec_;
}

fs::path Document::AutosavePath() const {
  if (!spec_path_.empty()) return fs::path(spec_path_.string() + ".autosave");
  if (!model_path_.empty()) return fs::path(model_path_.string() + ".deform.json.autosave");
  return fs::path("exo-viewer.deform.json.autosave");
}

bool Document::AutosaveIfDue(Clock::time_point now, std::string* error) {
  if (!modified()) {
    last_autosave_.reset();
    return false;
  }
  if (!last_autosave_) {  // the period starts at the first unsaved change seen
    last_autosave_ = now;
    return false;
  }
  if (now - *last_autosave_ < kAutosavePeriod) return false;
  last_autosave_ = now;
  try {
    core::WriteFileAtomically(AutosavePath(), SpecText());
  } catch (const std::exception& e) {
    if (error) *error = e.what();
    return false;
  }
  return true;
}

}  // namespace exo::viewer
