// The "ffd" entry of a deform spec (docs/deform-spec.md): a Sederberg–Parry / B-spline lattice,
// optionally moved by direct manipulation, bound to the mesh and applied with the runtime FfdJob.
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <vector>

#include "exo/core/ffd.h"
#include "exo/core/job.h"
#include "exo/core/offline/deformer.h"
#include "exo/core/offline/ffd_deformer.h"
#include "exo/core/offline/ffd_manipulate.h"
#include "exo/core/offline/ffd_volume.h"
#include "exo/core/offline/mesh_volume.h"

namespace exo::core {
namespace {

// Signed volume of a closed mesh: Σ over fan triangles (1/6) p0·(p1×p2); nullopt when the mesh is
// not closed (some edge not shared by exactly two faces in opposite directions).
std::optional<double> ClosedVolume(const std::vector<std::int32_t>& offsets, const std::vector<std::int32_t>& corners,
                                   std::span<const Vec3f> positions) {
  if (offsets.size() < 2) return std::nullopt;
  std::map<std::pair<std::int32_t, std::int32_t>, int> edges;  // directed edge → count
  double v = 0.0;
  for (std::size_t f = 0; f + 1 < offsets.size(); ++f) {
    const std::int32_t b = offsets[f], e = offsets[f + 1];
    for (std::int32_t c = b; c < e; ++c) ++edges[{corners[static_cast<std::size_t>(c)], corners[static_cast<std::size_t>(c + 1 < e ? c + 1 : b)]}];
    const Eigen::Vector3d p0 = positions[static_cast<std::size_t>(corners[static_cast<std::size_t>(b)])].cast<double>();
    for (std::int32_t c = b + 1; c + 1 < e; ++c) {
      const Eigen::Vector3d p1 = positions[static_cast<std::size_t>(corners[static_cast<std::size_t>(c)])].cast<double>();
      const Eigen::Vector3d p2 = positions[static_cast<std::size_t>(corners[static_cast<std::size_t>(c + 1)])].cast<double>();
      v += p0.dot(p1.cross(p2)) / 6.0;
    }
  }
  for (const auto& [edge, count] : edges) {
    if (count != 1) return std::nullopt;
    auto it = edges.find({edge.second, edge.first});
    if (it == edges.end() || it->second != 1) return std::nullopt;
  }
  return v;
}

class FfdDeformer final : public Deformer {
 public:
  struct Stats {
    double det_j_min = 0, det_j_max = 0;
    std::size_t inside = 0;
    std::optional<double> volume_before, volume_after;
  };

  explicit FfdDeformer(const SpecNode& entry) : entry_(entry) {
    if (auto o = entry.Find("origin")) origin_ = o->Vec3();
    if (auto a = entry.Find("axes")) {
      if (a->ArraySize() != 3) a->Fail("expected three axes [S, T, U]");
      Eigen::Matrix3d axes;
      for (std::size_t i = 0; i < 3; ++i) axes.col(static_cast<Eigen::Index>(i)) = a->At(i).Vec3();
      axes_ = axes;
    }
    if (auto d = entry.Find("divisions")) {
      if (d->ArraySize() != 3) d->Fail("expected three divisions [l, m, n]");
      for (std::size_t i = 0; i < 3; ++i) {
        const long long v = d->At(i).Integer();
        if (v < 1 || v > 4096) d->At(i).Fail("divisions must be between 1 and 4096");
        lattice_.divisions[i] = static_cast<int>(v);
      }
      const long long count = (lattice_.divisions[0] + 1LL) * (lattice_.divisions[1] + 1LL) * (lattice_.divisions[2] + 1LL);
      if (count > kFfdMaxControlPoints)
        d->Fail(std::to_string(count) + " control points; at most " + std::to_string(kFfdMaxControlPoints));
    }
    lattice_.basis = entry.Choice("basis", {"bezier", "bspline"}, "bezier") == "bspline" ? FfdBasis::kBSpline
                                                                                        : FfdBasis::kBezier;
    for (int a = 0; a < 3; ++a) lattice_.degree[static_cast<std::size_t>(a)] = std::min(3, lattice_.divisions[static_cast<std::size_t>(a)]);
    if (auto d = entry.Find("degree")) {
      if (lattice_.basis != FfdBasis::kBSpline)
        d->Fail("\"degree\" applies to basis \"bspline\" (a Bezier lattice's degree is its divisions)");
      std::vector<SpecNode> per_axis;  // one degree for all axes, or three
      if (d->json().is_array()) {
        if (d->ArraySize() != 3) d->Fail("expected a degree or three degrees [dl, dm, dn]");
        for (std::size_t i = 0; i < 3; ++i) per_axis.push_back(d->At(i));
      } else {
        per_axis = {*d, *d, *d};
      }
      for (std::size_t i = 0; i < 3; ++i) {
        const SpecNode& di = per_axis[i];
        const long long v = di.Integer();
        if (v < 1) di.Fail("degree must be at least 1");
        if (v > lattice_.divisions[i])
          di.Fail("degree " + std::to_string(v) + " exceeds divisions " + std::to_string(lattice_.divisions[i]));
        if (v > kFfdMaxDegree) di.Fail("degree must be at most " + std::to_string(kFfdMaxDegree));
        lattice_.degree[i] = static_cast<int>(v);
      }
    }
    if (lattice_.basis == FfdBasis::kBezier)
      for (std::size_t i = 0; i < 3; ++i)
        if (lattice_.divisions[i] > kFfdMaxDegree)
          entry["divisions"].At(i).Fail("a Bezier lattice's divisions are its degree, at most " +
                                        std::to_string(kFfdMaxDegree) + "; use basis \"bspline\" for more");
    if (lattice_.basis == FfdBasis::kBSpline)
      for (std::size_t i = 0; i < 3; ++i)
        if (lattice_.divisions[i] - lattice_.degree[i] + 1 > kFfdMaxCells)
          entry["divisions"].At(i).Fail("at most " + std::to_string(kFfdMaxCells) + " cells per axis");
    const std::string outside = entry.Choice("outside", {"keep", "extrapolate", "falloff"}, "keep");
    lattice_.outside = outside == "extrapolate" ? FfdOutside::kExtrapolate
                       : outside == "falloff"   ? FfdOutside::kFalloff
                                                : FfdOutside::kKeep;
    if (auto f = entry.Find("falloff")) {
      falloff_ = f->Number();
      if (!(*falloff_ > 0.0)) f->Fail("falloff distance must be positive");
    }
    normals_transform_ = entry.Choice("normals", {"transform", "recompute"}, "transform") == "transform";

    const std::size_t count = static_cast<std::size_t>(lattice_.ControlPointCount());
    auto read_points = [&](const SpecNode& node) {
      if (node.ArraySize() != count)
        node.Fail("expected " + std::to_string(count) + " control points for divisions [" +
                  std::to_string(lattice_.divisions[0]) + ", " + std::to_string(lattice_.divisions[1]) + ", " +
                  std::to_string(lattice_.divisions[2]) + "], got " + std::to_string(node.ArraySize()));
      std::vector<Eigen::Vector3d> pts(count);
      for (std::size_t i = 0; i < count; ++i) pts[i] = node.At(i).Vec3();
      return pts;
    };
    auto cp = entry.Find("control_points");
    auto disp = entry.Find("displacements");
    if (cp && disp) disp->Fail("give \"control_points\" or \"displacements\", not both");
    if (cp) absolute_ = read_points(*cp);
    if (disp) displacements_ = read_points(*disp);
    if (auto c = entry.Find("constraints")) {
      for (std::size_t i = 0; i < c->ArraySize(); ++i) {
        const SpecNode k = c->At(i);
        k.ExpectObject();
        constraints_.push_back({k["point"].Vec3(), k["target"].Vec3()});
        k.Finish();
      }
    }
    if (auto f = entry.Find("fixed")) {
      for (std::size_t i = 0; i < f->ArraySize(); ++i) {
        const long long v = f->At(i).Integer();
        if (v < 0 || v >= static_cast<long long>(count))
          f->At(i).Fail("control point index " + std::to_string(v) + " out of range (" + std::to_string(count) +
                        " control points)");
        fixed_.push_back(static_cast<int>(v));
      }
    }
    preserve_volume_ = entry.Bool("preserve_volume", false);
    if (auto f = entry.Find("volume_free")) {
      if (!preserve_volume_) f->Fail("\"volume_free\" applies with \"preserve_volume\": true");
      volume_free_unfixed_ = f->Choice({"unmoved", "unfixed"}) == "unfixed";
    }
    // Axes given: check them now, so the error names them.
    if (axes_) {
      FfdLattice probe = lattice_;
      probe.axes = axes_->cast<float>();
      std::string why;
      if (!probe.IsValid(&why)) entry["axes"].Fail(why);
    }
  }

  std::string_view type() const override { return "ffd"; }

  void Bind(const Mesh& rest, TaskRunner& /*runner*/) override {
    // Defaults from the mesh's bounds: the lattice is the bounding box.
    const Bounds3f b = ComputeBounds(AsSpan(rest.positions));
    const bool has_bounds = rest.vertex_count() > 0;
    lattice_.origin = origin_ ? origin_->cast<float>() : (has_bounds ? b.min : Vec3f::Zero());
    if (axes_) {
      lattice_.axes = axes_->cast<float>();
    } else {
      const Vec3f extent = has_bounds ? Vec3f(b.max - b.min) : Vec3f::Ones();
      lattice_.axes = extent.asDiagonal();
    }
    if (lattice_.outside == FfdOutside::kFalloff)
      lattice_.falloff = static_cast<float>(falloff_ ? *falloff_ : 0.25 * lattice_.axes.colwise().norm().minCoeff());
    std::string why;
    if (!lattice_.IsValid(&why)) {
      if (!axes_) entry_.Fail(why + " (the lattice defaults to the mesh's bounding box, which is flat: give \"axes\")");
      entry_.Fail(why);
    }
    control_points_ = lattice_.RestControlPoints();
    for (std::size_t i = 0; i < control_points_.size(); ++i) {
      if (absolute_) control_points_[i] = (*absolute_)[i].cast<float>();
      if (displacements_) control_points_[i] += (*displacements_)[i].cast<float>();
    }
    if (!constraints_.empty()) summary_ = ManipulateFfd(lattice_, control_points_, constraints_, fixed_);
    if (preserve_volume_) PreserveVolume(rest);
    binding_ = BindFfd(lattice_, AsSpan(rest.positions));
  }

  void Apply(std::span<const Vec3f> in, std::span<Vec3f> out, TaskRunner& runner) const override {
    (void)in;  // the binding holds everything
    RunParallel(FfdJob{&binding_, control_points_, out, {}, {}}, runner);
  }

  bool HasJacobian() const override { return normals_transform_; }

  void TransformNormals(std::span<const Vec3f> in, std::span<Vec3f> normals, TaskRunner& runner) const override {
    (void)in;  // the binding holds everything
    std::vector<Vec3f> scratch(normals.size());
    RunParallel(FfdJob{&binding_, control_points_, scratch, normals, normals}, runner);
  }

  // det J over the vertices (double reference), vertices inside, volumes of closed meshes.
  Stats ComputeStats(const Mesh& rest, std::span<const Vec3f> deformed) const {
    Stats st;
    st.det_j_min = std::numeric_limits<double>::infinity();
    st.det_j_max = -st.det_j_min;
    Eigen::Matrix3d J;
    for (const Vec3f& v : AsSpan(rest.positions)) {
      const Eigen::Vector3d p = v.cast<double>();
      EvaluateFfd(lattice_, control_points_, p, &J);
      const double d = J.determinant();
      st.det_j_min = std::min(st.det_j_min, d);
      st.det_j_max = std::max(st.det_j_max, d);
      const Eigen::Vector3d stu = lattice_.LocalFromWorld(p);
      st.inside += (stu.array() >= 0.0).all() && (stu.array() <= 1.0).all();
    }
    st.volume_before = ClosedVolume(rest.face_offsets, rest.face_vertices, AsSpan(rest.positions));
    if (st.volume_before) st.volume_after = ClosedVolume(rest.face_offsets, rest.face_vertices, deformed);
    return st;
  }

  // The least-norm move of the free control points that restores each closed component's volume.
  // Free: not in "fixed" and, unless "volume_free" is "unfixed", where the lattice's rest puts it
  // (the control points the entry moved, by control_points, displacements or constraints, stay).
  void PreserveVolume(const Mesh& rest) {
    components_ = FindClosedComponents(rest);
    if (components_.triangles.empty())
      entry_["preserve_volume"].Fail("the mesh has no closed component to keep the volume of (" +
                                     std::to_string(components_.open_components) + " open)");
    const std::vector<Vec3f> rest_cps = lattice_.RestControlPoints();
    std::vector<std::uint8_t> is_free(control_points_.size(), 1);
    for (std::size_t k = 0; k < control_points_.size(); ++k)
      if (!volume_free_unfixed_ && control_points_[k] != rest_cps[k]) is_free[k] = 0;
    for (int f : fixed_) is_free[static_cast<std::size_t>(f)] = 0;
    volume_ = PreserveFfdVolume(lattice_, AsSpan(rest.positions), components_, control_points_, is_free);
    if (volume_.unreachable_component >= 0)
      entry_["preserve_volume"].Fail("closed " + volume_.message + " (free control points: " +
                                     std::to_string(volume_.free_control_points) + ")");
  }

  std::optional<BoundFfdLattice> Bound() const {
    if (control_points_.empty()) return std::nullopt;  // not bound yet
    return BoundFfdLattice{lattice_, lattice_.RestControlPoints(), control_points_, absolute_.has_value()};
  }

  void Report(nlohmann::json& out, const Mesh& rest, std::span<const Vec3f> deformed) const override {
    const Stats stats = ComputeStats(rest, deformed);
    out["basis"] = lattice_.basis == FfdBasis::kBezier ? "bezier" : "bspline";
    out["divisions"] = lattice_.divisions;
    out["degree"] = lattice_.Degrees();
    out["cells"] = lattice_.Cells();
    out["control_points"] = lattice_.ControlPointCount();
    out["inside_vertices"] = stats.inside;
    out["det_j_min"] = stats.det_j_min;
    out["det_j_max"] = stats.det_j_max;
    out["closed"] = stats.volume_before.has_value();
    if (stats.volume_before && stats.volume_after) {
      out["volume_before"] = *stats.volume_before;
      out["volume_after"] = *stats.volume_after;
    }
    if (!constraints_.empty())
      out["manipulation"] = {{"constraints", summary_.constraints},
                             {"free_control_points", summary_.free_control_points},
                             {"rank", summary_.rank},
                             {"exact", summary_.exact},
                             {"max_residual", summary_.max_residual},
                             {"displacement_norm", summary_.displacement_norm}};
    if (preserve_volume_) {
      nlohmann::json comps = nlohmann::json::array();
      for (std::size_t c = 0; c < components_.triangles.size(); ++c)
        comps.push_back({{"volume_rest", volume_.volume_rest[c]},
                         {"volume_before", volume_.volume_before[c]},
                         {"volume_after", SignedVolume(components_.triangles[c], deformed)}});
      out["preserve_volume"] = {{"components", comps},
                                {"open_components", components_.open_components},
                                {"free_control_points", volume_.free_control_points},
                                {"displacement_max", volume_.displacement_max},
                                {"displacement_rms", volume_.displacement_rms},
                                {"rounds", volume_.rounds},
                                {"iterations", volume_.iterations},
                                {"converged", volume_.converged},
                                {"message", volume_.message}};
    }
  }

 private:
  SpecNode entry_;
  FfdLattice lattice_;
  std::optional<Eigen::Vector3d> origin_;
  std::optional<Eigen::Matrix3d> axes_;
  std::optional<double> falloff_;
  std::optional<std::vector<Eigen::Vector3d>> absolute_, displacements_;
  std::vector<FfdConstraint> constraints_;
  std::vector<int> fixed_;
  bool normals_transform_ = true;
  bool preserve_volume_ = false, volume_free_unfixed_ = false;
  ClosedComponents components_;
  FfdVolumeSummary volume_;

  std::vector<Vec3f> control_points_;
  FfdBinding binding_;
  FfdManipulationSummary summary_;
};

}  // namespace

std::unique_ptr<Deformer> MakeFfdDeformer(const SpecNode& entry) { return std::make_unique<FfdDeformer>(entry); }

std::optional<BoundFfdLattice> BoundLatticeOf(const Deformer& d) {
  const auto* ffd = dynamic_cast<const FfdDeformer*>(&d);
  return ffd ? ffd->Bound() : std::nullopt;
}

}  // namespace exo::core
