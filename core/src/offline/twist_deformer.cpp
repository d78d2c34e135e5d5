// The "twist" entry of a deform spec (docs/deform-spec.md).
#include <vector>

#include "exo/core/job.h"
#include "exo/core/twist.h"
#include "exo/core/offline/deformer.h"
#include "global_deformer.h"

namespace exo::core {
namespace {

class TwistDeformer final : public GlobalDeformer<TwistParams> {
 public:
  explicit TwistDeformer(const SpecNode& entry) {
    params_.frame = ReadFrame(entry);
    params_.axis = entry.Choice("axis", {"x", "y", "z"}, "z")[0] - 'x';
    params_.rate = static_cast<float>(entry.Number("rate", 1.0));
    std::string why;
    if (!params_.IsValid(&why)) entry.Fail(why);
  }
  std::string_view type() const override { return "twist"; }
  void Bind(const Mesh&, TaskRunner&) override {}
  void Report(nlohmann::json& out, const Mesh&, std::span<const Vec3f>) const override { out["rate"] = params_.rate; }

};

}  // namespace

std::unique_ptr<Deformer> MakeTwistDeformer(const SpecNode& entry) {
  return std::make_unique<TwistDeformer>(entry);
}

}  // namespace exo::core
