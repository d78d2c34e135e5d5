#include "app/control_points.h"

#include <string>

namespace exo::viewer {

using nlohmann::json;

json ControlPointSet::Value(std::span<const core::Vec3f> points) const {
  json out = json::array();
  for (std::size_t i = 0; i < points.size(); ++i) {
    const core::Vec3f v = absolute ? points[i] : core::Vec3f(points[i] - rest_points[i]);
    out.push_back({static_cast<double>(v.x()), static_cast<double>(v.y()), static_cast<double>(v.z())});
  }
  return out;
}

std::pair<json::json_pointer, json> ControlPointSet::Edit(const json& spec, std::span<const core::Vec3f> points) const {
  const std::string entry = "/deformers/" + std::to_string(deformer);
  if (kind == Kind::kLattice)
    return {json::json_pointer(entry + (absolute ? "/control_points" : "/displacements")), Value(points)};
  json e = spec.at(json::json_pointer(entry));
  e.erase("deformed");
  ControlPointSet relative = *this;
  relative.absolute = false;
  e["displacements"] = relative.Value(points);
  return {json::json_pointer(entry), std::move(e)};
}

}  // namespace exo::viewer
