// The "grid2d" entry of a deform spec (docs/deform-spec.md).
#include <vector>

#include "exo/core/grid2d.h"
#include "exo/core/job.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/grid2d_bind.h"

namespace exo::core {
namespace {

std::vector<Eigen::Vector2d> ReadPoints(const SpecNode& list, std::size_t count, int nu, int nv) {
  if (list.ArraySize() != count)
    list.Fail("expected " + std::to_string(count) + " points (size " + std::to_string(nu) + " by " +
              std::to_string(nv) + "), got " + std::to_string(list.ArraySize()));
  std::vector<Eigen::Vector2d> out(count);
  for (std::size_t k = 0; k < count; ++k) out[k] = list.At(k).Vec2();
  return out;
}

class Grid2dDeformer final : public Deformer {
 public:
  explicit Grid2dDeformer(const SpecNode& entry) {
    const std::string plane = entry.Choice("plane", {"xy", "yz", "zx"}, "xy");
    plane_ = plane == "xy" ? GridPlane::kXY : plane == "yz" ? GridPlane::kYZ : GridPlane::kZX;
    const SpecNode size = entry["size"];
    if (size.ArraySize() != 2) size.Fail("expected [nu, nv]");
    const long long nu = size.At(0).Integer(), nv = size.At(1).Integer();
    if (nu < 2 || nu > 100000) size.At(0).Fail("nu must be in 2..100000");
    if (nv < 2 || nv > 100000) size.At(1).Fail("nv must be in 2..100000");
    if (nu * nv > 10000000) size.Fail("the grid has too many points");
    nu_ = static_cast<int>(nu);
    nv_ = static_cast<int>(nv);
    const std::size_t count = static_cast<std::size_t>(nu * nv);
    rest_ = ReadPoints(entry["rest"], count, nu_, nv_);
    const auto deformed = ReadPoints(entry["deformed"], count, nu_, nv_);
    for (const auto& d : deformed) deformed_.push_back(d.cast<float>());
    if (std::string bad; !IsValidRestGrid(rest_, nu_, nv_, &bad)) entry["rest"].Fail(bad);
  }
  std::string_view type() const override { return "grid2d"; }
  void Bind(const Mesh& rest, TaskRunner& /*runner*/) override { binding_ = BindGrid2d(AsSpan(rest.positions), plane_, rest_, nu_, nv_); }
  void Apply(std::span<const Vec3f> in, std::span<Vec3f> out, TaskRunner& runner) const override {
    RunParallel(Grid2dJob{&binding_, deformed_, in, out}, runner);
  }
  void Report(nlohmann::json& out, const Mesh&, std::span<const Vec3f>) const override {
    out["cells"] = (nu_ - 1) * (nv_ - 1);
    out["inside_vertices"] = binding_.inside_count();
  }

 private:
  GridPlane plane_ = GridPlane::kXY;
  int nu_ = 0, nv_ = 0;
  std::vector<Eigen::Vector2d> rest_;
  std::vector<Vec2f> deformed_;
  Grid2dBinding binding_;
};

}  // namespace

std::unique_ptr<Deformer> MakeGrid2dDeformer(const SpecNode& entry) {
  return std::make_unique<Grid2dDeformer>(entry);
}

}  // namespace exo::core
