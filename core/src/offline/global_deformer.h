// core/src/offline/global_deformer.h — the spec wrapper shared by taper, twist and bend: apply
// and normal transform through GlobalDeformationJob; the subclass reads its fields into params_
// and binds defaults from the mesh.
#pragma once

#include <vector>

#include "exo/core/global_deformation.h"
#include "exo/core/offline/deformer.h"

namespace exo::core {

template <class Params>
class GlobalDeformer : public Deformer {
 public:
  void Apply(std::span<const Vec3f> in, std::span<Vec3f> out, TaskRunner& runner) const override {
    RunParallel(GlobalDeformationJob<Params>{&params_, in, out, {}, {}}, runner);
  }
  bool HasJacobian() const override { return true; }
  void TransformNormals(std::span<const Vec3f> in, std::span<Vec3f> normals, TaskRunner& runner) const override {
    std::vector<Vec3f> scratch_positions(in.size());
    const std::vector<Vec3f> in_normals(normals.begin(), normals.end());
    RunParallel(GlobalDeformationJob<Params>{&params_, in, scratch_positions, in_normals, normals}, runner);
  }

 protected:
  Params params_;
};

}  // namespace exo::core
