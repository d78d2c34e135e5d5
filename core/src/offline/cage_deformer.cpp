// The "cage" entry of a deform spec (docs/deform-spec.md): a Catmull-Clark cage refined with
// OpenSubdiv, points bound with mean value coordinates, moved by a deformed copy of the cage.
#include <chrono>
#include <cstdio>
#include <set>
#include <utility>

#include "exo/core/cage.h"
#include "exo/core/job.h"
#include "exo/core/offline/cage_bind.h"
#include "exo/core/offline/cage_deformer.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/error.h"
#include "exo/core/offline/obj.h"

namespace exo::core {
namespace {

using EdgeSet = std::set<std::pair<std::int32_t, std::int32_t>>;

EdgeSet CageEdges(const Mesh& m) {
  EdgeSet edges;
  for (std::int32_t f = 0; f < m.face_count(); ++f) {
    const auto face = m.face(f);
    for (std::size_t i = 0; i < face.size(); ++i) {
      const std::int32_t a = face[i], b = face[(i + 1) % face.size()];
      edges.emplace(std::min(a, b), std::max(a, b));
    }
  }
  return edges;
}

// Reads `"creases": [[a, b, sharpness], ...]` and `"corners": [[v, sharpness], ...]` of `node`
// (the spec entry or the sidecar) into the cage, checking indices against its vertices and edges.
void ReadTags(const SpecNode& node, const EdgeSet& edges, Cage& cage) {
  const std::int32_t V = cage.mesh.vertex_count();
  auto vertex = [&](const SpecNode& n) {
    const long long v = n.Integer();
    if (v < 0 || v >= V)
      n.Fail("vertex " + std::to_string(v) + " out of range (the cage has " + std::to_string(V) +
             " vertices, counted from 0)");
    return static_cast<std::int32_t>(v);
  };
  auto sharpness = [](const SpecNode& n) {
    const double s = n.Number();
    if (s < 0) n.Fail("sharpness must be >= 0");
    return static_cast<float>(s);
  };
  if (auto c = node.Find("creases")) {
    for (std::size_t i = 0; i < c->ArraySize(); ++i) {
      const SpecNode e = c->At(i);
      if (e.ArraySize() != 3) e.Fail("expected [a, b, sharpness]");
      const std::int32_t a = vertex(e.At(0)), b = vertex(e.At(1));
      if (!edges.count({std::min(a, b), std::max(a, b)})) {
        std::string why = "(";
        why += std::to_string(a);
        why += ", ";
        why += std::to_string(b);
        why += ") is not an edge of ";
        why += cage.name;
        e.Fail(why);
      }
      cage.creases.push_back({a, b, sharpness(e.At(2))});
    }
  }
  if (auto c = node.Find("corners")) {
    for (std::size_t i = 0; i < c->ArraySize(); ++i) {
      const SpecNode e = c->At(i);
      if (e.ArraySize() != 2) e.Fail("expected [vertex, sharpness]");
      cage.corners.push_back({vertex(e.At(0)), sharpness(e.At(1))});
    }
  }
}

class CageDeformer final : public Deformer {
 public:
  explicit CageDeformer(const SpecNode& entry) : entry_(entry) {
    const std::filesystem::path cage_path = entry["cage"].Path();
    cage_.name = cage_path.string();
    cage_.mesh = ReadObj(cage_path);
    const EdgeSet edges = CageEdges(cage_.mesh);
    // The sidecar `NAME.cage.json` beside `NAME.obj`, when present; the spec's own tags come after.
    std::filesystem::path sidecar = cage_path;
    sidecar.replace_extension(".cage.json");
    if (std::filesystem::exists(sidecar)) {
      const SpecNode side = ReadSpecFile(sidecar);
      side.ExpectObject();
      ReadTags(side, edges, cage_);
      side.Finish();
    }
    ReadTags(entry, edges, cage_);
    level_ = static_cast<int>(entry.Integer("level", 2));
    if (level_ < 0 || level_ > 6) entry["level"].Fail("level must be 0 to 6");
    const std::string outside = entry.Choice("outside", {"keep", "all", "falloff"}, "keep");
    options_.outside = outside == "all" ? CageOutside::kAll : outside == "falloff" ? CageOutside::kFalloff : CageOutside::kKeep;
    if (auto f = entry.Find("falloff")) {
      if (options_.outside != CageOutside::kFalloff) f->Fail("falloff is used only with \"outside\": \"falloff\"");
      options_.falloff = f->Number();
      if (!(options_.falloff > 0)) f->Fail("falloff must be a distance > 0");
    } else if (options_.outside == CageOutside::kFalloff) {
      entry.FailAt(".falloff", "required with \"outside\": \"falloff\" (the distance where the effect ends)");
    }
    if (auto t = entry.Find("tolerance")) {
      options_.tolerance = t->Number();
      if (!(options_.tolerance >= 0.0 && options_.tolerance < 1.0))
        t->Fail("tolerance must be in [0, 1) (relative to the cage's size; 0: the exact table)");
    }
    if (std::string why; !cage_.IsValid(&why)) throw InputError(cage_.name + ": " + why);

    const std::int32_t C = cage_.mesh.vertex_count();
    deformed_.resize(static_cast<std::size_t>(C));
    const auto has_deformed = entry.Find("deformed"), has_disp = entry.Find("displacements");
    if (has_deformed && has_disp) has_disp->Fail("give either \"deformed\" or \"displacements\", not both");
    if (has_deformed) {
      const std::filesystem::path dpath = has_deformed->Path();
      deformed_file_ = dpath;
      const Mesh posed = ReadObj(dpath);
      std::string why;
      if (posed.vertex_count() != C)
        why = std::to_string(posed.vertex_count()) + " vertices, " + cage_.name + " has " + std::to_string(C);
      else if (posed.face_offsets != cage_.mesh.face_offsets || posed.face_vertices != cage_.mesh.face_vertices)
        why = "its faces differ from those of " + cage_.name;
      if (!why.empty())
        throw InputError(dpath.string() + ": topology differs from the rest cage " + cage_.name + ": " + why);
      if (!posed.positions.allFinite()) throw InputError(dpath.string() + ": positions must be finite");
      for (std::int32_t k = 0; k < C; ++k) deformed_[static_cast<std::size_t>(k)] = posed.positions.row(k).transpose();
    } else if (has_disp) {
      has_displacements_ = true;
      if (has_disp->ArraySize() != static_cast<std::size_t>(C))
        has_disp->Fail("expected " + std::to_string(C) + " displacements (one per vertex of " + cage_.name +
                       "), got " + std::to_string(has_disp->ArraySize()));
      for (std::int32_t k = 0; k < C; ++k)
        deformed_[static_cast<std::size_t>(k)] =
            cage_.mesh.positions.row(k).transpose() + has_disp->At(static_cast<std::size_t>(k)).Vec3().cast<float>();
    } else {
      entry.FailAt(".deformed", "required: the deformed cage (an OBJ of the same topology), or \"displacements\"");
    }
  }
  std::string_view type() const override { return "cage"; }

  void Bind(const Mesh& rest, TaskRunner& runner) override {
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    refined_ = RefineCage(cage_, level_);
    const auto t1 = Clock::now();
    refine_seconds_ = std::chrono::duration<double>(t1 - t0).count();
    // Progress on stderr for binds longer than a second, at most once a second.
    auto last = t1;
    bool shown = false;
    options_.progress = [&](std::size_t done, std::size_t total) {
      const auto now = Clock::now();
      if (now - last < std::chrono::seconds(1) && !(shown && done == total)) return;
      last = now;
      shown = true;
      std::fprintf(stderr, "exo deform: cage bind %3.0f%% (%zu of %zu points)\n",
                   total ? 100.0 * static_cast<double>(done) / static_cast<double>(total) : 100.0, done, total);
    };
    table_ = BindCage(refined_, AsSpan(rest.positions), options_, runner, &summary_);
    options_.progress = nullptr;
    std::string why;
    if (!table_.IsValid(&why)) entry_.Fail("cage bind produced an invalid table: " + why);
  }

  void Apply(std::span<const Vec3f>, std::span<Vec3f> out, TaskRunner& runner) const override {
    RunParallel(CageJob{&table_, deformed_, out, 0}, runner);
  }

  void Report(nlohmann::json& out, const Mesh&, std::span<const Vec3f>) const override {
    const auto& s = summary_;
    out["cage"] = cage_.name;
    out["level"] = level_;
    out["coarse_points"] = s.coarse_points;
    out["refined_points"] = s.refined_points;
    out["triangles"] = s.triangles;
    out["points_inside"] = s.inside;
    out["points_on_surface"] = s.on_surface;
    out["points_outside"] = s.outside;
    out["points_outside_moved"] = s.outside_moved;
    out["points_degenerate"] = s.degenerate;
    out["refine_seconds"] = refine_seconds_;
    out["mvc_seconds"] = s.mvc_seconds;
    out["layout"] = s.compressed ? "compressed" : s.dense ? "dense" : "csr";
    out["tolerance"] = s.tolerance;
    out["cage_size"] = s.cage_size;
    out["error_budget"] = s.tolerance * s.cage_size;
    out["weight_error_l1_max"] = s.weight_error_l1_max;
    out["error_bound"] = s.weight_error_l1_max * s.cage_size;
    out["regions"] = s.regions;
    out["regions_low_rank"] = s.regions_low_rank;
    out["regions_int16"] = s.regions_quantized;
    out["mean_rank"] = s.mean_rank;
    out["nonzeros"] = s.nonzeros;
    out["table_bytes"] = s.table_bytes;
    out["bind_scratch_bytes"] = s.scratch_bytes;
  }

  bool SetDisplacements(std::span<const Eigen::Vector3d> displacements) {
    if (refined_.point_count() == 0 || displacements.size() != deformed_.size()) return false;
    for (const Eigen::Vector3d& v : displacements)
      if (!v.allFinite()) return false;
    for (std::size_t k = 0; k < deformed_.size(); ++k)  // as the constructor reads "displacements"
      deformed_[k] = cage_.mesh.positions.row(static_cast<Eigen::Index>(k)).transpose() + displacements[k].cast<float>();
    has_displacements_ = true;
    deformed_file_.clear();
    return true;
  }

  std::optional<BoundCage> Bound() const {
    if (refined_.point_count() == 0) return std::nullopt;  // not bound yet
    BoundCage b;
    b.rest_cage = cage_.mesh;
    b.deformed_points = deformed_;
    b.level = level_;
    b.refined_rest = refined_.points.cast<float>();
    Points3d coarse(static_cast<Eigen::Index>(deformed_.size()), 3);
    for (std::size_t k = 0; k < deformed_.size(); ++k)
      coarse.row(static_cast<Eigen::Index>(k)) = deformed_[k].cast<double>().transpose();
    b.refined_deformed = refined_.Refine(coarse).cast<float>();  // Q' = S·P'
    b.refined_triangles = refined_.triangles;
    b.has_displacements = has_displacements_;
    b.deformed_file = deformed_file_;
    return b;
  }

 private:
  SpecNode entry_;
  Cage cage_;
  int level_ = 2;
  CageBindOptions options_;
  std::vector<Vec3f> deformed_;
  RefinedCage refined_;
  CageTable table_;
  CageBindSummary summary_;
  double refine_seconds_ = 0.0;
  bool has_displacements_ = false;
  std::filesystem::path deformed_file_;
};

}  // namespace

std::unique_ptr<Deformer> MakeCageDeformer(const SpecNode& entry) {
  return std::make_unique<CageDeformer>(entry);
}

void ReadCageTags(const SpecNode& node, Cage& cage) { ReadTags(node, CageEdges(cage.mesh), cage); }

std::optional<BoundCage> BoundCageOf(const Deformer& d) {
  const auto* cage = dynamic_cast<const CageDeformer*>(&d);
  return cage ? cage->Bound() : std::nullopt;
}

}  // namespace exo::core

namespace exo::core {

bool SetCageDeformedPoints(Deformer& d, std::span<const Eigen::Vector3d> displacements) {
  auto* cage = dynamic_cast<CageDeformer*>(&d);
  return cage && cage->SetDisplacements(displacements);
}

}  // namespace exo::core
