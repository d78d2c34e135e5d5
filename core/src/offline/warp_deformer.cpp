// The "warp" entry of a deform spec (docs/deform-spec.md).
#include <vector>

#include "exo/core/job.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/warp_bind.h"
#include "exo/core/warp.h"

namespace exo::core {
namespace {

class WarpDeformer final : public Deformer {
 public:
  explicit WarpDeformer(const SpecNode& entry) : entry_(entry) {
    const SpecNode seeds = entry["seeds"];
    for (std::size_t j = 0; j < seeds.ArraySize(); ++j) {
      const SpecNode s = seeds.At(j);
      s.ExpectObject();
      const SpecNode vertex = s["vertex"];
      const long long v = vertex.Integer();
      if (v < 0) vertex.Fail("vertex index must not be negative");
      if (v > 2147483647LL) vertex.Fail("vertex index out of range");
      vertex_nodes_.push_back(vertex);
      seed_vertices_.push_back(static_cast<std::int32_t>(v));
      displacements_.push_back(s["displacement"].Vec3().cast<float>());
      s.Finish();
    }
    const std::string metric = entry.Choice("metric", {"hops", "euclidean", "geodesic"}, "hops");
    options_.metric = metric == "hops" ? WarpMetric::kHops
                      : metric == "euclidean" ? WarpMetric::kEuclidean
                                              : WarpMetric::kGeodesic;
    const SpecNode radius = entry["radius"];
    options_.radius = radius.Number();
    options_.k = entry.Number("k", 0.0);
    if (auto e = entry.Find("exact")) {
      options_.exact = e->Bool();
      if (options_.exact && options_.metric != WarpMetric::kGeodesic)
        e->Fail("\"exact\" applies only to the geodesic metric");
    }
    std::string why;
    if (!options_.IsValid(&why)) radius.Fail(why);
  }
  std::string_view type() const override { return "warp"; }

  void Bind(const Mesh& rest, TaskRunner& runner) override {
    for (std::size_t j = 0; j < seed_vertices_.size(); ++j)
      if (seed_vertices_[j] >= rest.vertex_count())
        vertex_nodes_[j].Fail("vertex " + std::to_string(seed_vertices_[j]) + " out of range (" +
                              std::to_string(rest.vertex_count()) + " vertices)");
    try {
      table_ = BindWarp(rest, seed_vertices_, options_, &runner);
    } catch (const InputError& e) {
      entry_["metric"].Fail(std::string("the mesh cannot be used: ") + e.what());
    }
  }
  void Apply(std::span<const Vec3f> in, std::span<Vec3f> out, TaskRunner& runner) const override {
    RunParallel(WarpJob{&table_, displacements_, in, out}, runner);
  }
  void Report(nlohmann::json& out, const Mesh&, std::span<const Vec3f>) const override {
    out["seeds"] = table_.seed_count;
    out["affected_vertices"] = table_.affected_count();
    out["table_entries"] = table_.seeds.size();
  }

 private:
  SpecNode entry_;
  std::vector<SpecNode> vertex_nodes_;
  std::vector<std::int32_t> seed_vertices_;
  std::vector<Vec3f> displacements_;
  WarpBindOptions options_;
  WarpTable table_;
};

}  // namespace

std::unique_ptr<Deformer> MakeWarpDeformer(const SpecNode& entry) {
  return std::make_unique<WarpDeformer>(entry);
}

}  // namespace exo::core
