#include "app/skin_compare.h"

#include <algorithm>

#include "app/document.h"

namespace exo::viewer {

bool SkinComparison::Update(const Document& doc, rig::SkinningMethod method, core::TaskRunner& runner) {
  const rig::Scene* scene = doc.scene();
  const rig::ScenePose* pose = doc.pose();
  if (!scene || !pose) return false;
  if (topology_revision_ != doc.topology_revision()) {
    layout_ = rig::LayOutPosedMesh(*scene);
    const core::Mesh& rest = doc.rest_mesh();
    const core::Bounds3f b = core::ComputeBounds(core::AsSpan(rest.positions));
    diagonal_ = std::max((b.max - b.min).norm(), 1e-12f);
    topology_revision_ = doc.topology_revision();
    mesh_revision_ = -1;
  }
  if (mesh_revision_ == doc.mesh_revision() && method_ == method) return true;
  rig::PoseMesh(*scene, *pose, method, runner, layout_);
  const core::Points3f& shown = doc.deformed_mesh().positions;
  const core::Points3f& other = layout_.mesh.positions;
  const Eigen::Index n = std::min(shown.rows(), other.rows());
  difference_.resize(static_cast<std::size_t>(n));
  double sum = 0.0;
  max_ = 0.0f;
  for (Eigen::Index v = 0; v < n; ++v) {
    const float d = (shown.row(v) - other.row(v)).norm() / diagonal_;
    difference_[static_cast<std::size_t>(v)] = d;
    max_ = std::max(max_, d);
    sum += d;
  }
  mean_ = n > 0 ? static_cast<float>(sum / static_cast<double>(n)) : 0.0f;
  mesh_revision_ = doc.mesh_revision();
  method_ = method;
  return true;
}

}  // namespace exo::viewer
