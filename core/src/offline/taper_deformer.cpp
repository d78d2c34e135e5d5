// The "taper" entry of a deform spec (docs/deform-spec.md).
#include <array>
#include <limits>
#include <vector>

#include "exo/core/job.h"
#include "exo/core/taper.h"
#include "exo/core/offline/deformer.h"
#include "global_deformer.h"

namespace exo::core {
namespace {

int ReadAxis(const SpecNode& entry) {
  const std::string a = entry.Choice("axis", {"x", "y", "z"}, "z");
  return a[0] - 'x';
}

class TaperDeformer final : public GlobalDeformer<TaperParams> {
 public:
  explicit TaperDeformer(const SpecNode& entry) : entry_(entry) {
    params_.frame = ReadFrame(entry);
    params_.axis = ReadAxis(entry);
    if (auto r = entry.Find("range")) {
      const auto v = r->Numbers(2);
      range_ = {v[0], v[1]};
      if (!(v[1] != v[0])) r->Fail("range has zero length");
      has_range_ = true;
    }
    if (auto s = entry.Find("scale")) {
      const auto v = s->Numbers(2);
      params_.s0 = static_cast<float>(v[0]);
      params_.s1 = static_cast<float>(v[1]);
    }
  }
  std::string_view type() const override { return "taper"; }

  void Bind(const Mesh& rest, TaskRunner& /*runner*/) override {
    if (has_range_) {
      params_.z0 = static_cast<float>(range_[0]);
      params_.z1 = static_cast<float>(range_[1]);
    } else {
      // Default range: the mesh's bounds along the axis, in the local frame.
      float lo = std::numeric_limits<float>::infinity(), hi = -lo;
      for (const Vec3f& p : AsSpan(rest.positions)) {
        const float z = params_.frame.LocalFromWorld(p)[params_.axis];
        lo = std::min(lo, z);
        hi = std::max(hi, z);
      }
      params_.z0 = lo;
      params_.z1 = hi;
    }
    std::string why;
    if (!params_.IsValid(&why))
      entry_.Fail(has_range_ ? why : why + " (the mesh is flat along the taper axis; give \"range\")");
  }

  void Report(nlohmann::json& out, const Mesh&, std::span<const Vec3f>) const override { out["range"] = {params_.z0, params_.z1}; }

 private:
  SpecNode entry_;
  std::array<double, 2> range_{0, 0};
  bool has_range_ = false;
};

}  // namespace

std::unique_ptr<Deformer> MakeTaperDeformer(const SpecNode& entry) {
  return std::make_unique<TaperDeformer>(entry);
}

}  // namespace exo::core
