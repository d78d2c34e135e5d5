#include "app/lattice.h"

#include <algorithm>

#include "exo/core/offline/ffd_manipulate.h"

namespace exo::viewer {

using nlohmann::json;

namespace {
Eigen::Vector3d Vec3(const json& v) { return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()}; }
}  // namespace

json LatticeView::Value(std::span<const core::Vec3f> points) const {
  json out = json::array();
  for (std::size_t i = 0; i < points.size(); ++i) {
    const core::Vec3f v = absolute ? points[i] : core::Vec3f(points[i] - rest_points[i]);
    out.push_back({static_cast<double>(v.x()), static_cast<double>(v.y()), static_cast<double>(v.z())});
  }
  return out;
}

LatticeView LatticeOfEntry(const json& entry, std::span<const core::Vec3f> reaching) {
  LatticeView v;
  core::FfdLattice& l = v.lattice;
  if (entry.contains("divisions"))
    for (int a = 0; a < 3; ++a) l.divisions[static_cast<std::size_t>(a)] = entry["divisions"][static_cast<std::size_t>(a)].get<int>();
  l.basis = entry.value("basis", std::string("bezier")) == "bspline" ? core::FfdBasis::kBSpline : core::FfdBasis::kBezier;
  for (std::size_t a = 0; a < 3; ++a) l.degree[a] = std::min(3, l.divisions[a]);
  if (entry.contains("degree")) {
    const json& d = entry["degree"];
    for (std::size_t a = 0; a < 3; ++a) l.degree[a] = d.is_array() ? d[a].get<int>() : d.get<int>();
  }
  const core::Bounds3f b = core::ComputeBounds(reaching);
  const bool has_bounds = !reaching.empty();
  l.origin = entry.contains("origin") ? Vec3(entry["origin"]).cast<float>() : (has_bounds ? b.min : core::Vec3f::Zero());
  if (entry.contains("axes")) {
    for (int a = 0; a < 3; ++a) l.axes.col(a) = Vec3(entry["axes"][static_cast<std::size_t>(a)]).cast<float>();
  } else {
    const core::Vec3f extent = has_bounds ? core::Vec3f(b.max - b.min) : core::Vec3f::Ones();
    l.axes = extent.asDiagonal();
  }
  v.rest_points = l.RestControlPoints();
  v.control_points = v.rest_points;
  v.absolute = entry.contains("control_points");
  for (std::size_t i = 0; i < v.control_points.size(); ++i) {
    if (v.absolute) v.control_points[i] = Vec3(entry["control_points"][i]).cast<float>();
    if (entry.contains("displacements")) v.control_points[i] += Vec3(entry["displacements"][i]).cast<float>();
  }
  if (entry.contains("constraints") && !entry["constraints"].empty()) {
    std::vector<core::FfdConstraint> c;
    for (const json& k : entry["constraints"]) c.push_back({Vec3(k["point"]), Vec3(k["target"])});
    std::vector<int> fixed;
    if (entry.contains("fixed"))
      for (const json& f : entry["fixed"]) fixed.push_back(f.get<int>());
    core::ManipulateFfd(l, v.control_points, c, fixed);
  }
  return v;
}

std::vector<core::Vec3f> ManipulatedControlPoints(const LatticeView& view, const Eigen::Vector3d& point,
                                                  const Eigen::Vector3d& target) {
  std::vector<core::Vec3f> cp = view.control_points;
  const core::FfdConstraint c{point, target};
  core::ManipulateFfd(view.lattice, cp, std::span<const core::FfdConstraint>(&c, 1), {});
  return cp;
}

}  // namespace exo::viewer
