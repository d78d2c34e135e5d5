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

/// The job (exo/core/job.h's contract): vertex i of [begin, end) reads in_positions[i] (and
/// in_normals[i]) and writes out_positions[i] (and out_normals[i]). Positions and normals are
/// strided spans (packed is the fast path, any stride gives the same bits); an output may be its
/// input itself (in place) but may not overlap it or the other attribute otherwise.
template <class Params>
struct GlobalDeformationJob {
  const Params* params = nullptr;
  StridedSpan<const Vec3f> in_positions;   ///< #V by 3, world
  StridedSpan<Vec3f> out_positions;        ///< #V by 3, world; may be in_positions itself
  StridedSpan<const Vec3f> in_normals;     ///< empty, or #V by 3 unit normals at in_positions
  StridedSpan<Vec3f> out_normals;          ///< empty, or #V by 3; may be in_normals itself
  std::size_t begin = 0, end = kJobEnd;    ///< the vertices deformed

  bool Validate(const char** reason = nullptr) const {
    if (!params) return Fail(reason, "params: null");
    if (!params->IsValid(nullptr)) return Fail(reason, "params: invalid (see Params::IsValid)");
    const std::size_t n = size();
    if (out_positions.size() != n) return Fail(reason, "out_positions: size differs from in_positions");
    const bool normals = !in_normals.empty() || !out_normals.empty();
    if (normals && (in_normals.size() != n || out_normals.size() != n))
      return Fail(reason, "in_normals, out_normals: must be both empty or both of size #V");
    if (!JobRangeIsValid(begin, end, n)) return Fail(reason, "begin, end: not a range of [0, size()]");
    if (!in_positions.stride_is_valid() || !out_positions.stride_is_valid())
      return Fail(reason, "in_positions, out_positions: stride below 12 bytes or not a multiple of 4");
    if (normals && (!in_normals.stride_is_valid() || !out_normals.stride_is_valid()))
      return Fail(reason, "in_normals, out_normals: stride below 12 bytes or not a multiple of 4");
    if (!SameOrDisjoint(out_positions, in_positions))
      return Fail(reason, "out_positions: overlaps in_positions without being it");
    if (out_positions.overlaps(in_normals) || out_positions.overlaps(out_normals))
      return Fail(reason, "out_positions: overlaps the normals");
    if (normals && !SameOrDisjoint(out_normals, in_normals))
      return Fail(reason, "out_normals: overlaps in_normals without being it");
    if (out_normals.overlaps(in_positions)) return Fail(reason, "out_normals: overlaps in_positions");
    return true;
  }

  std::size_t size() const { return in_positions.size(); }
  GlobalDeformationJob Slice(std::size_t b, std::size_t e) const { return SliceOf(*this, b, e); }

  bool Run() const;
};

namespace global_deformation_detail {

template <class Params, class In, class Out>
void MapPositions(const Params& p, std::size_t begin, std::size_t end, const In& in, const Out& out) {
  const LocalFrame& f = p.frame;
  for (std::size_t i = begin; i < end; ++i) out[i] = f.WorldFromLocal(p.Map(f.LocalFromWorld(in[i]), nullptr));
}

template <class Params, class In, class Out>
void MapPositionsAndNormals(const Params& p, std::size_t begin, std::size_t end, const In& in, const Out& out,
                            const In& in_n, const Out& out_n) {
  const LocalFrame& f = p.frame;
  Eigen::Matrix3f J;
  for (std::size_t i = begin; i < end; ++i) {
    const Vec3f n = in_n[i];  // read before out[i] is written (either may be in place)
    out[i] = f.WorldFromLocal(p.Map(f.LocalFromWorld(in[i]), &J));
    out_n[i] = SafeNormalized(f.WorldDir(Cofactor(J) * f.LocalDir(n)));
  }
}

}  // namespace global_deformation_detail

template <class Params>
bool GlobalDeformationJob<Params>::Run() const {
  if (!Validate()) return false;
  using namespace global_deformation_detail;
  const ResolvedRange r = ResolveJobRange(begin, end, size());
  const Params& p = *params;
  if (in_normals.empty()) {
    if (in_positions.packed() && out_positions.packed())
      MapPositions(p, r.begin, r.end, in_positions.as_span(), out_positions.as_span());
    else
      MapPositions(p, r.begin, r.end, in_positions, out_positions);
    return true;
  }
  if (in_positions.packed() && out_positions.packed() && in_normals.packed() && out_normals.packed())
    MapPositionsAndNormals(p, r.begin, r.end, in_positions.as_span(), out_positions.as_span(), in_normals.as_span(),
                           out_normals.as_span());
  else
    MapPositionsAndNormals(p, r.begin, r.end, in_positions, out_positions, in_normals, out_normals);
  return true;
}

}  // namespace exo::core
