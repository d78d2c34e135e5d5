// exo/core/global_deformation.h — the job shared by Barr's global deformations (taper, twist,
// bend): a closed-form map of local points, written in a local frame.
//
// Params provides `LocalFrame frame`, `bool IsValid(std::string*) const` and
// `Vec3f Map(const Vec3f& local, Eigen::Matrix3f* jacobian) const`. A world point p maps to
// world_from_local(Map(local_from_world(p))); a unit normal n at p maps to the renormalised
// cofactor of the Jacobian, n' ∝ det(J) J⁻ᵀ n, turned into and out of the frame.
// The job is instantiated in the deformer's own .cpp (extern template below each Params), so
// Map inlines into the loop.
#pragma once

#include <cstddef>
#include <span>

#include "exo/core/job.h"
#include "exo/core/frame.h"
#include "exo/core/mesh.h"

namespace exo::core {

template <class Params>
struct GlobalDeformationJob {
  const Params* params = nullptr;
  std::span<const Vec3f> in_positions;   ///< #V by 3, world
  std::span<Vec3f> out_positions;        ///< #V by 3, world; may not alias in_positions
  std::span<const Vec3f> in_normals;     ///< empty, or #V by 3 unit normals at in_positions
  std::span<Vec3f> out_normals;          ///< empty, or #V by 3

  bool Validate() const {
    if (!params || !params->IsValid(nullptr)) return false;
    if (out_positions.size() != in_positions.size()) return false;
    if (!in_normals.empty() || !out_normals.empty())
      if (in_normals.size() != in_positions.size() || out_normals.size() != in_positions.size()) return false;
    return true;
  }

  std::size_t size() const { return in_positions.size(); }

  GlobalDeformationJob Slice(std::size_t b, std::size_t e) const {
    GlobalDeformationJob j = *this;
    j.in_positions = in_positions.subspan(b, e - b);
    j.out_positions = out_positions.subspan(b, e - b);
    if (!in_normals.empty()) {
      j.in_normals = in_normals.subspan(b, e - b);
      j.out_normals = out_normals.subspan(b, e - b);
    }
    return j;
  }

  bool Run() const;
};

template <class Params>
bool GlobalDeformationJob<Params>::Run() const {
  if (!Validate()) return false;
  const Params& p = *params;
  const LocalFrame& f = p.frame;
  if (in_normals.empty()) {
    for (std::size_t i = 0; i < in_positions.size(); ++i)
      out_positions[i] = f.WorldFromLocal(p.Map(f.LocalFromWorld(in_positions[i]), nullptr));
    return true;
  }
  Eigen::Matrix3f J;
  for (std::size_t i = 0; i < in_positions.size(); ++i) {
    out_positions[i] = f.WorldFromLocal(p.Map(f.LocalFromWorld(in_positions[i]), &J));
    out_normals[i] = SafeNormalized(f.WorldDir(Cofactor(J) * f.LocalDir(in_normals[i])));
  }
  return true;
}

}  // namespace exo::core
