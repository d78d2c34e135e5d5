#include "exo/rig/transform.h"

#include <Eigen/SVD>

namespace exo::rig {

bool DecomposeTrs(const Eigen::Matrix4f& m, Transform* out) {
  const Eigen::Matrix3f a = m.topLeftCorner<3, 3>();
  out->translation = m.topRightCorner<3, 1>();
  Eigen::Vector3f s(a.col(0).norm(), a.col(1).norm(), a.col(2).norm());
  if (a.determinant() < 0) s.x() = -s.x();
  bool ok = s.minCoeff() != 0.0f || s.maxCoeff() != 0.0f;
  Eigen::Matrix3f r = a;
  for (int c = 0; c < 3; ++c)
    if (s[c] != 0.0f) r.col(c) /= s[c];
  // r must be a rotation; otherwise (shear, zero scale) use the polar decomposition's rotation.
  if (!(r.transpose() * r).isIdentity(1e-4f) || s.cwiseAbs().minCoeff() == 0.0f) {
    ok = false;
    Eigen::JacobiSVD<Eigen::Matrix3f> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3f u = svd.matrixU(), v = svd.matrixV();
    if ((u * v.transpose()).determinant() < 0) u.col(2) = -u.col(2);
    r = u * v.transpose();
  }
  out->rotation = Eigen::Quaternionf(r).normalized();
  out->scale = s;
  return ok;
}

}  // namespace exo::rig
