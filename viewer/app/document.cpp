#include "app/document.h"

#include "exo/core/offline/atomic_file.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"
#include "exo/core/offline/spec_node.h"

namespace exo::viewer {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {
std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}
}  // namespace

Document::Document() : spec_(json{{"deformers", json::array()}}), pool_(std::make_unique<core::ThreadPool>()) {}
Document::~Document() = default;

void Document::Evaluate(const json& spec, const core::Mesh& rest) {
  const auto t0 = Clock::now();
  const fs::path name = spec_path_.empty() ? fs::path("(unsaved spec)") : spec_path_;
  core::DeformStack stack = core::ParseDeformStack(core::SpecNode(spec, name));
  core::Mesh out = stack.Run(rest, *pool_);
  if (!out.has_normals()) core::RecomputeNormals(out);
  deform_ms_ = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  deformed_ = std::move(out);
  if (&spec != &spec_) spec_ = spec;
  ++mesh_revision_;
}

void Document::OpenModel(const fs::path& path) {
  const std::string ext = Lower(path.extension().string());
  if (ext != ".obj")
    throw core::InputError(path.string() + ": unsupported model type \"" + ext + "\" (this build opens .obj)");
  core::Mesh mesh = core::ReadObj(path);
  if (mesh.vertex_count() == 0) throw core::InputError(path.string() + ": the mesh has no vertices");
  Evaluate(spec_, mesh);  // throws before anything changes
  rest_ = std::move(mesh);
  model_path_ = path;
  ++topology_revision_;
}

void Document::OpenSpec(const fs::path& path) {
  const core::SpecNode root = core::ReadSpecFile(path);
  const fs::path old_path = spec_path_;
  spec_path_ = path;
  try {
    Evaluate(root.json(), rest_);
  } catch (...) {
    spec_path_ = old_path;
    throw;
  }
  undo_.clear();
  redo_.clear();
  state_ = saved_state_ = next_state_++;
  last_autosave_.reset();
  selection = {};
}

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
  if (modified()) t += "*";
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
    Evaluate(candidate, rest_);
  } catch (const std::exception& e) {
    if (error) *error = e.what();
    return false;
  }
  return true;
}

std::string Document::SpecText() const { return spec_.dump(2) + "\n"; }

void Document::Save() {
  if (spec_path_.empty()) throw core::InputError("the spec has no file yet: use Save As");
  core::WriteFileAtomically(spec_path_, SpecText());
  saved_state_ = state_;
  std::error_code ec;
  fs::remove(AutosavePath(), ec);  // the autosave is older than what was just saved
}

void Document::SaveAs(const fs::path& path) {
  core::WriteFileAtomically(path, SpecText());
  std::error_code ec;
  fs::remove(AutosavePath(), ec);
  spec_path_ = path;
  saved_state_ = state_;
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
