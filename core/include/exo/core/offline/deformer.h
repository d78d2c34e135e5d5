// exo/core/offline/deformer.h — the spec-driven deformer stack behind `exo deform`.
//
// A spec (docs/deform-spec.md) lists deformers; each entry becomes a Deformer, is bound to the
// output of the entries before it (compound deformations), and applied in order. Each Deformer
// wraps the runtime bind table and apply job of one deformer in exo/core/ — it adds parsing and
// reporting, never arithmetic of its own.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "exo/core/mesh.h"
#include "exo/core/offline/spec_node.h"
#include "exo/core/parallel.h"

namespace exo::core {

class Deformer {
 public:
  virtual ~Deformer() = default;
  virtual std::string_view type() const = 0;

  /// Binds to `rest`, whose positions are the output of the deformers before this one.
  /// Slow, offline work goes here, split over `runner` where it parallelises (the same runner
  /// `exo deform --threads` sizes). @throws InputError for parameters the mesh makes invalid
  /// (a warp seed index out of range, say), naming the spec path.
  virtual void Bind(const Mesh& rest, TaskRunner& runner) = 0;

  /// Deforms the bound rest positions: out[i] is the image of rest vertex i. `in` are those rest
  /// positions (deformers whose table stores all they need may ignore it).
  /// @param[in]  in  #V by 3 rest positions (the same as at Bind)
  /// @param[out] out #V by 3 deformed positions
  virtual void Apply(std::span<const Vec3f> in, std::span<Vec3f> out, TaskRunner& runner) const = 0;

  /// True when TransformNormals is available (an analytic Jacobian).
  virtual bool HasJacobian() const { return false; }
  /// Maps unit normals at the rest points `in` by the cofactor of the Jacobian,
  /// n' ∝ det(J) J^-T n, renormalised. Only called when HasJacobian().
  virtual void TransformNormals(std::span<const Vec3f> in, std::span<Vec3f> normals,
                                TaskRunner& runner) const;

  /// Adds facts for `exo deform --report` (bind statistics, volume, ...). Optional; called after
  /// Apply with the mesh as it reached this deformer and the positions Apply wrote.
  /// @param[in] rest      the bound mesh (#V by 3 positions, faces)
  /// @param[in] deformed  #V by 3 positions after Apply
  virtual void Report(nlohmann::json& /*out*/, const Mesh& /*rest*/, std::span<const Vec3f> /*deformed*/) const {}
};

/// How a stack produces output normals.
enum class NormalsMode {
  kAuto,       ///< transform when every deformer has a Jacobian and the input had normals, else recompute
  kTransform,  ///< transform through the Jacobians (deformers without one: the result is recomputed)
  kRecompute,  ///< area-weighted normals of the deformed mesh
  kNone,       ///< write no normals
};

/// A parsed spec: the deformers in order and the stack's options.
struct DeformStack {
  std::vector<std::unique_ptr<Deformer>> deformers;
  NormalsMode normals = NormalsMode::kAuto;
  std::filesystem::path spec_file;

  /// Binds every deformer in order to the rest mesh and the outputs before it, and applies them.
  /// Times per deformer go into `report` when it is not null. With `bind_from` > 0 the deformers
  /// before it are applied without binding again: they must already be bound, by an earlier Run,
  /// to this same `rest` (an editor that changed only what a bound deformer applies, such as a
  /// cage's deformed points, SetCageDeformedPoints).
  Mesh Run(const Mesh& rest, TaskRunner& runner, nlohmann::json* report = nullptr, std::size_t bind_from = 0);
};

/// Parses a spec document (`{"deformers": [...], "normals": ...}`).
/// @throws InputError naming the file and the JSON path.
DeformStack ParseDeformStack(const SpecNode& root);
DeformStack LoadDeformStack(const std::filesystem::path& spec_file);

/// Creates the deformer for one spec entry (`{"type": ..., ...}`). The registry lives in
/// deformer_registry.cpp: one line per type.
std::unique_ptr<Deformer> MakeDeformer(const SpecNode& entry);

/// The names of the registered types, for --help and error messages.
std::vector<std::string_view> DeformerTypes();

/// Reads the optional `"frame": {"origin", "x", "y", "z"}` of an entry (orthonormal axes within
/// 1e-4; error naming the path otherwise). Default: the world frame.
struct LocalFrame;
LocalFrame ReadFrame(const SpecNode& entry);

}  // namespace exo::core
