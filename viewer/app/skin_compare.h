// viewer/app/skin_compare.h — the character posed by LBS or DQS beside what the document shows (the
// rig's skin, say): for the split view (two skins side by side at the same pose) and the quality
// overlay's "difference to LBS" measure, per vertex.
#pragma once

#include <vector>

#include "exo/core/mesh.h"
#include "exo/core/parallel.h"
#include "exo/rig/scene.h"

namespace exo::viewer {

class Document;

class SkinComparison {
 public:
  /// Poses the document's character at its current pose with `method` (laid out once per model,
  /// then posed into the same buffers), and measures the distance of every vertex of the
  /// document's deformed mesh to it. False (nothing done) without a glTF character.
  bool Update(const Document& doc, rig::SkinningMethod method, core::TaskRunner& runner);
  /// The comparison skin (#V vertices, normals as PoseMesh writes them).
  const core::Mesh& mesh() const { return layout_.mesh; }
  /// #V distances |x_shown − x_method| over the rest mesh's bounding box diagonal.
  const std::vector<float>& difference() const { return difference_; }
  float max_difference() const { return max_; }
  float mean_difference() const { return mean_; }
  /// The document revisions it was computed for (-1: never).
  int mesh_revision() const { return mesh_revision_; }
  rig::SkinningMethod method() const { return method_; }
  void Invalidate() { mesh_revision_ = -1; }

 private:
  rig::PosedMeshLayout layout_;
  std::vector<float> difference_;
  float max_ = 0.0f, mean_ = 0.0f, diagonal_ = 1.0f;
  int mesh_revision_ = -1, topology_revision_ = -1;
  rig::SkinningMethod method_ = rig::SkinningMethod::kLinear;
};

}  // namespace exo::viewer
