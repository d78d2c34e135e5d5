// viewer/app/document.h — what the viewer has open: the model, its deformer spec, the deformed
// result, the selection, the undo/redo history, saving and autosave.
//
// The document uses the libraries' public API only (exo/core/offline/*: ReadObj, the deform spec
// stack, WriteFileAtomically) and knows nothing of windows or OpenGL, so every editing path can be
// driven from a script and checked without a display.
#pragma once

#include <nlohmann/json.hpp>

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/command.h"
#include "exo/core/mesh.h"
#include "exo/core/parallel.h"

namespace exo::viewer {

/// What is selected in the outliner and the viewport.
struct Selection {
  int deformer = -1;  ///< index into the spec's "deformers", or -1
};

class Document {
 public:
  using Clock = std::chrono::steady_clock;
  /// Autosave period while modified (the issue: every minute).
  static constexpr std::chrono::seconds kAutosavePeriod{60};

  Document();
  ~Document();

  /// Opens a mesh (.obj). The current spec stays and is bound to the new mesh.
  /// @throws core::InputError naming the file and the place; the document is then unchanged.
  void OpenModel(const std::filesystem::path& path);
  /// Opens a deformer spec (docs/deform-spec.md) and applies it to the model.
  /// @throws core::InputError; the document is then unchanged.
  void OpenSpec(const std::filesystem::path& path);

  bool has_model() const { return !model_path_.empty(); }
  const std::filesystem::path& model_path() const { return model_path_; }
  const std::filesystem::path& spec_path() const { return spec_path_; }
  /// The spec document as JSON (`{"deformers": [...]}`).
  const nlohmann::json& spec() const { return spec_; }
  const core::Mesh& rest_mesh() const { return rest_; }
  /// The rest mesh through the deformer stack; per-vertex normals always present.
  const core::Mesh& deformed_mesh() const { return deformed_; }
  /// Changes whenever deformed_mesh() positions change / whenever its topology changes.
  int mesh_revision() const { return mesh_revision_; }
  int topology_revision() const { return topology_revision_; }
  /// Wall time of the last deformation (parse + bind + apply), milliseconds.
  double deform_ms() const { return deform_ms_; }

  Selection selection;

  // --- editing -----------------------------------------------------------------------------
  /// Does `command` and pushes it on the undo stack (clearing redo). With `merge`, a command that
  /// edits the same target as the last one is merged into it. False (nothing changed) on error.
  bool Execute(std::unique_ptr<Command> command, bool merge, std::string* error);
  bool Undo();
  bool Redo();
  bool can_undo() const { return !undo_.empty(); }
  bool can_redo() const { return !redo_.empty(); }
  std::string undo_label() const { return undo_.empty() ? "" : undo_.back().command->label(); }
  std::string redo_label() const { return redo_.empty() ? "" : redo_.back().command->label(); }

  /// True when the spec differs from what was last opened or saved.
  bool modified() const { return state_ != saved_state_; }
  /// "arm.obj — spec.json*" (the * marks unsaved changes).
  std::string Title() const;

  /// The value at `pointer` of the spec (null if absent).
  nlohmann::json SpecValue(const nlohmann::json::json_pointer& pointer) const;
  /// Sets (or with nullopt removes) the value at `pointer` and re-deforms. For commands: false
  /// (spec unchanged) when the new spec is invalid for the model, reason in *error.
  bool ReplaceSpecValue(const nlohmann::json::json_pointer& pointer, const std::optional<nlohmann::json>& value,
                        std::string* error);

  // --- saving ------------------------------------------------------------------------------
  /// Saves the spec over spec_path() atomically (temporary file + rename).
  /// @throws core::InputError; the old file is then intact and the document still modified.
  void Save();
  /// Saves to `path`, which becomes spec_path().
  void SaveAs(const std::filesystem::path& path);
  /// Where autosaves go: beside the spec (or the model when there is no spec file), `NAME.autosave`.
  std::filesystem::path AutosavePath() const;
  /// Writes the autosave when modified and kAutosavePeriod has passed since the last one (or since
  /// the first unsaved change). Returns true when it wrote; *error on failure.
  bool AutosaveIfDue(Clock::time_point now, std::string* error);
  /// The spec as saved: JSON, two-space indent, trailing newline.
  std::string SpecText() const;

 private:
  struct Entry {
    std::unique_ptr<Command> command;
    int before = 0, after = 0;  // document states around it
  };
  /// Parses `spec` against `spec_path_`, runs it on rest_ and, on success, commits both.
  void Evaluate(const nlohmann::json& spec, const core::Mesh& rest);

  std::filesystem::path model_path_, spec_path_;
  core::Mesh rest_, deformed_;
  nlohmann::json spec_;
  std::unique_ptr<core::ThreadPool> pool_;
  std::vector<Entry> undo_, redo_;
  int state_ = 0, saved_state_ = 0, next_state_ = 1;
  int mesh_revision_ = 0, topology_revision_ = 0;
  double deform_ms_ = 0.0;
  std::optional<Clock::time_point> last_autosave_;
};

}  // namespace exo::viewer
