#include "exo/rig/offline/gltf_export.h"

#include <cmath>

#include "exo/core/offline/error.h"

namespace exo::rig {

bool BakeOptions::IsValid(std::string* error) const {
  if (!(fps > 0.0) || !std::isfinite(fps)) {
    if (error) *error = "fps must be a positive number";
    return false;
  }
  return true;
}

int BakeFrameCount(double duration, double fps) {
  if (!(duration > 0.0)) return 1;
  return static_cast<int>(std::ceil(duration * fps - 1e-6)) + 1;
}

float BakeFrameTime(int frame, double duration, double fps) {
  return static_cast<float>(std::min(static_cast<double>(frame) / fps, std::max(0.0, duration)));
}

BakeSummary BakeGltf(const Scene&, const BakeOptions&, const std::filesystem::path& out, core::TaskRunner&) {
  throw core::InputError(out.string() + ": baking is not implemented yet");
}

}  // namespace exo::rig
