// The "twist" entry of a deform spec (docs/deform-spec.md).
#include <vector>

#include "exo/core/job.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/twist.h"

namespace exo::core {
namespace {

class TwistDeformer final : public Deformer {
 public:
  explicit TwistDeformer(const SpecNode& entry) {
    params_.frame = ReadFrame(entry);
    params_.axis = entry.Choice("axis", {"x", "y", "z"}, "z")[0] - 'x';
    params_.rate = static_cast<float>(entry.Number("rate", 1.0));
    std::string why;
    if (!params_.IsValid(&why)) entry.Fail(why);
  }
  std::string_view type() const override { return "twist"; }
  void Bind(const Mesh&) override {}
  void Apply(std::span<const Vec3f> in, std::span<Vec3f> out, TaskRunner& runner) const override {
    RunParallel(TwistJob{&params_, in, out, {}, {}}, runner);
  }
  bool HasJacobian() const override { return true; }
  void TransformNormals(std::span<const Vec3f> in, std::span<Vec3f> normals, TaskRunner& runner) const override {
    std::vector<Vec3f> scratch_positions(in.size());
    const std::vector<Vec3f> in_normals(normals.begin(), normals.end());
    RunParallel(TwistJob{&params_, in, scratch_positions, in_normals, normals}, runner);
  }
  void Report(nlohmann::json& out) const override { out["rate"] = params_.rate; }

 private:
  TwistParams params_;
};

}  // namespace

std::unique_ptr<Deformer> MakeTwistDeformer(const SpecNode& entry) {
  return std::make_unique<TwistDeformer>(entry);
}

}  // namespace exo::core
