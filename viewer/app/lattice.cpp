#include "app/lattice.h"

#include <algorithm>

#include "exo/core/offline/ffd_manipulate.h"

namespace exo::viewer {

using nlohmann::json;

std::vector<core::Vec3f> ManipulatedControlPoints(const LatticeView& view, const Eigen::Vector3d& point,
                                                  const Eigen::Vector3d& target) {
  std::vector<core::Vec3f> cp = view.control_points;
  const core::FfdConstraint c{point, target};
  core::ManipulateFfd(view.lattice, cp, std::span<const core::FfdConstraint>(&c, 1), {});
  return cp;
}

}  // namespace exo::viewer
