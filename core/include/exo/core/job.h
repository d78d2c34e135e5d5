// exo/core/job.h — running a per-vertex job over a TaskRunner.
//
// Every runtime deformer job is a struct of spans with Validate(), Run(), size() and
// Slice(begin, end) (the same job over a sub-range of the vertices). Run() on the whole job and on
// any partition of it into slices give bit-for-bit the same output.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>

#include "exo/core/parallel.h"

namespace exo::core {

/// Validates `job`, then runs its slices on `runner`. Returns false (and writes nothing) when the
/// job is invalid.
template <class Job>
bool RunParallel(const Job& job, TaskRunner& runner, std::size_t grain = kDefaultVertexGrain) {
  if (!job.Validate()) return false;
  runner.ParallelFor(job.size(), grain, [&](std::size_t b, std::size_t e) { job.Slice(b, e).Run(); });
  return true;
}

/// The cofactor matrix det(J)·J^-T, the map of normals under a map with Jacobian J
/// (n' ∝ cof(J) n); defined, unlike J^-T, where J is singular.
template <class Scalar>
Eigen::Matrix<Scalar, 3, 3> Cofactor(const Eigen::Matrix<Scalar, 3, 3>& J) {
  Eigen::Matrix<Scalar, 3, 3> c;
  c.col(0) = J.col(1).cross(J.col(2));
  c.col(1) = J.col(2).cross(J.col(0));
  c.col(2) = J.col(0).cross(J.col(1));
  return c;
}

/// Normalises v, or returns 0 when it has no length.
inline Eigen::Vector3f SafeNormalized(const Eigen::Vector3f& v) {
  const float n = v.norm();
  return n > 0.0f ? Eigen::Vector3f(v / n) : Eigen::Vector3f::Zero();
}

}  // namespace exo::core
