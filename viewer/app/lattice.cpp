#include "app/lattice.h"

#include <algorithm>

#include "exo/core/offline/ffd_manipulate.h"

namespace exo::viewer {

using nlohmann::json;

json LatticeView::Value(std::span<const core::Vec3f> points) const {
  json out = json::array();
  for (std::size_t i = 0; i < points.size(); ++i) {
    const core::Vec3f v = absolute ? points[i] : core::Vec3f(points[i] - rest_points[i]);
    out.push_back({static_cast<double>(v.x()), static_cast<double>(v.y()), static_cast<double>(v.z())});
  }
  return out;
}

std::vector<core::Vec3f> ManipulatedControlPoints(const LatticeView& view, const Eigen::Vector3d& point,
                                                  const Eigen::Vector3d& target) {
  std::vector<core::Vec3f> cp = view.control_points;
  const core::FfdConstraint c{point, target};
  core::ManipulateFfd(view.lattice, cp, std::span<const core::FfdConstraint>(&c, 1), {});
  return cp;
}

}  // namespace exo::viewer
