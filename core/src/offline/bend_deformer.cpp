// The "bend" entry of a deform spec (docs/deform-spec.md).
#include <algorithm>
#include <limits>
#include <optional>
#include <vector>

#include "exo/core/bend.h"
#include "exo/core/job.h"
#include "exo/core/offline/deformer.h"
#include "global_deformer.h"

namespace exo::core {
namespace {

class BendDeformer final : public GlobalDeformer<BendParams> {
 public:
  explicit BendDeformer(const SpecNode& entry) : entry_(entry) {
    params_.frame = ReadFrame(entry);
    if (auto n = entry.Find("zmin")) zmin_ = n->Number();
    if (auto n = entry.Find("zmax")) zmax_ = n->Number();
    const SpecNode* rate_node = nullptr;
    std::optional<SpecNode> rate = entry.Find("rate");
    if (rate) rate_node = &*rate;
    params_.rate = static_cast<float>(rate ? rate->Number() : 1.0);
    if (params_.rate == 0.0f) rate_node->Fail("rate 0 collapses [zmin, zmax] onto zmin; use a nonzero rate");
    // Default centre: y0 = 1/k, so the local z axis (y = 0) bends at radius 1/k and keeps its length.
    params_.y0 = static_cast<float>(entry.Number("y0", 1.0 / params_.rate));
    if (zmin_ && zmax_ && !(*zmax_ > *zmin_))
      entry["zmax"].Fail("zmax must be greater than zmin (the bent range has no length)");
  }
  std::string_view type() const override { return "bend"; }

  void Bind(const Mesh& rest, TaskRunner& /*runner*/) override {
    // Default range: the mesh's bounds along local z.
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    if (!zmin_ || !zmax_)
      for (const Vec3f& p : AsSpan(rest.positions)) {
        const float z = params_.frame.LocalFromWorld(p).z();
        lo = std::min(lo, z);
        hi = std::max(hi, z);
      }
    params_.zmin = zmin_ ? static_cast<float>(*zmin_) : lo;
    params_.zmax = zmax_ ? static_cast<float>(*zmax_) : hi;
    std::string why;
    if (!params_.IsValid(&why))
      entry_.Fail(zmin_ && zmax_ ? why : why + " (with the default range from the mesh's bounds; give \"zmin\" and \"zmax\")");
  }
  void Report(nlohmann::json& out, const Mesh&, std::span<const Vec3f>) const override {
    out["zmin"] = params_.zmin;
    out["zmax"] = params_.zmax;
    out["y0"] = params_.y0;
    out["rate"] = params_.rate;
  }

 private:
  SpecNode entry_;
  std::optional<double> zmin_, zmax_;
};

}  // namespace

std::unique_ptr<Deformer> MakeBendDeformer(const SpecNode& entry) {
  return std::make_unique<BendDeformer>(entry);
}

}  // namespace exo::core
