// The "polyline" entry of a deform spec (docs/deform-spec.md).
#include <vector>

#include "exo/core/job.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/polyline_bind.h"
#include "exo/core/polyline.h"

namespace exo::core {
namespace {

std::vector<Vec3f> ReadPolyline(const SpecNode& list) {
  std::vector<Vec3f> out(list.ArraySize());
  for (std::size_t k = 0; k < out.size(); ++k) out[k] = list.At(k).Vec3().cast<float>();
  return out;
}

class PolylineDeformer final : public Deformer {
 public:
  explicit PolylineDeformer(const SpecNode& entry) {
    const SpecNode rest = entry["rest"], deformed = entry["deformed"];
    rest_ = ReadPolyline(rest);
    deformed_ = ReadPolyline(deformed);
    if (std::string bad; !IsValidPolyline(rest_, &bad)) rest.Fail(bad);
    if (deformed_.size() != rest_.size())
      deformed.Fail("expected " + std::to_string(rest_.size()) + " points (as many as rest), got " +
                    std::to_string(deformed_.size()));
    if (std::string bad; !IsValidPolyline(deformed_, &bad)) deformed.Fail(bad);
    rotations_.resize(rest_.size() - 1);
    PolylineRotations(rest_, deformed_, rotations_);
  }
  std::string_view type() const override { return "polyline"; }
  void Bind(const Mesh& rest, TaskRunner& /*runner*/) override { binding_ = BindPolyline(AsSpan(rest.positions), rest_); }
  void Apply(std::span<const Vec3f>, std::span<Vec3f> out, TaskRunner& runner) const override {
    RunParallel(PolylineJob{&binding_, deformed_, rotations_, out}, runner);
  }
  void Report(nlohmann::json& out, const Mesh&, std::span<const Vec3f>) const override {
    out["segments"] = rest_.size() - 1;
    out["wedge_vertices"] = binding_.wedge_count();
  }

 private:
  std::vector<Vec3f> rest_, deformed_;
  std::vector<Eigen::Quaternionf> rotations_;
  PolylineBinding binding_;
};

}  // namespace

std::unique_ptr<Deformer> MakePolylineDeformer(const SpecNode& entry) {
  return std::make_unique<PolylineDeformer>(entry);
}

}  // namespace exo::core
