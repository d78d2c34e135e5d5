// Cage validation and Catmull-Clark refinement through OpenSubdiv Far (the only file that sees
// OpenSubdiv): TopologyDescriptor → TopologyRefinerFactory (Catmull-Clark, crease and corner
// sharpness) → RefineUniform(level) → StencilTableFactory (coarse points → finest level points).
#include <opensubdiv/far/stencilTable.h>
#include <opensubdiv/far/stencilTableFactory.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefiner.h>
#include <opensubdiv/far/topologyRefinerFactory.h>

#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include "exo/core/offline/cage_bind.h"
#include "exo/core/offline/error.h"

namespace exo::core {
namespace {

namespace Far = OpenSubdiv::Far;
namespace Sdc = OpenSubdiv::Sdc;

std::uint64_t EdgeKey(std::int32_t a, std::int32_t b) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b);
}
std::string EdgeName(std::int32_t a, std::int32_t b) {
  std::string s = "(";
  s += std::to_string(a);
  s += ", ";
  s += std::to_string(b);
  s += ")";
  return s;
}

[[noreturn]] void Fail(const Cage& cage, const std::string& message) {
  throw InputError(cage.name + ": " + message);
}

// OpenSubdiv reports topology errors through a global callback; keep the last one for our message.
std::mutex g_osd_mutex;
std::string g_osd_error;
void OsdErrorCallback(Far::ErrorType, const char* message) { g_osd_error = message ? message : ""; }

}  // namespace

bool Cage::IsValid(std::string* error) const {
  const Cage& cage = *this;
  auto fail = [error](const std::string& message) {
    if (error) *error = message;
    return false;
  };
  const Mesh& m = cage.mesh;
  const std::int32_t V = m.vertex_count(), F = m.face_count();
  if (V < 4 || F < 4) return fail("a cage needs at least 4 vertices and 4 faces (a closed polyhedron); got " +
                                     std::to_string(V) + " vertices, " + std::to_string(F) + " faces");
  if (!m.positions.allFinite()) return fail("cage positions must be finite");
  const Points3d P = m.positions.cast<double>();
  const double diag = (P.colwise().maxCoeff() - P.colwise().minCoeff()).norm();
  if (!(diag > 0)) return fail("the cage has no extent");

  struct HalfEdge {
    std::int32_t face, corner;
  };
  std::unordered_map<std::uint64_t, HalfEdge> half_edges;
  half_edges.reserve(m.face_vertices.size() * 2);
  std::vector<std::int32_t> corners_at(static_cast<std::size_t>(V), 0);
  for (std::int32_t f = 0; f < F; ++f) {
    const auto face = m.face(f);
    const std::string fname = "face " + std::to_string(f);
    if (face.size() < 3) return fail(fname + " has fewer than 3 vertices");
    for (std::int32_t v : face)
      if (v < 0 || v >= V) return fail(fname + ": vertex index " + std::to_string(v) + " out of range");
    for (std::size_t i = 0; i < face.size(); ++i)
      for (std::size_t j = i + 1; j < face.size(); ++j)
        if (face[i] == face[j])
          return fail(fname + " is degenerate: it uses vertex " + std::to_string(face[i]) + " twice");
    // Newell's vector area: zero for a degenerate (collinear or folded-flat) face.
    Eigen::Vector3d area = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < face.size(); ++i) {
      const Eigen::Vector3d a = P.row(face[i]), b = P.row(face[(i + 1) % face.size()]);
      area += a.cross(b);
    }
    if (!(0.5 * area.norm() > 1e-10 * diag * diag)) return fail(fname + " is degenerate: it has zero area");
    for (std::size_t i = 0; i < face.size(); ++i) {
      const std::int32_t a = face[i], b = face[(i + 1) % face.size()];
      ++corners_at[static_cast<std::size_t>(a)];
      auto [it, fresh] = half_edges.emplace(EdgeKey(a, b), HalfEdge{f, static_cast<std::int32_t>(i)});
      if (!fresh) {
        const bool twin = half_edges.count(EdgeKey(b, a)) > 0;
        return fail("edge " + EdgeName(a, b) + " is used in the same direction by faces " +
                       std::to_string(it->second.face) + " and " + std::to_string(f) +
                       (twin ? ": more than two faces share it (non-manifold edge)"
                             : ": the faces around it are not consistently oriented"));
      }
    }
  }
  for (const auto& [key, he] : half_edges) {
    const std::int32_t a = static_cast<std::int32_t>(key >> 32), b = static_cast<std::int32_t>(key & 0xffffffffu);
    if (!half_edges.count(EdgeKey(b, a)))
      return fail("edge " + EdgeName(a, b) + " of face " + std::to_string(he.face) +
                     " is a boundary edge: the cage is open, and mean value coordinates are defined only for "
                     "closed cages (the cage deformer does not support open cages; close the hole)");
  }
  for (std::int32_t v = 0; v < V; ++v)
    if (corners_at[static_cast<std::size_t>(v)] == 0) return fail("vertex " + std::to_string(v) + " is used by no face");
  // Manifold vertices: the faces around each vertex form a single fan. Walk one fan per vertex,
  // from corner (f, i) at v to the face across the edge (prev → v).
  std::vector<char> walked(static_cast<std::size_t>(V), 0);
  for (std::int32_t f = 0; f < F; ++f) {
    const auto face = m.face(f);
    for (std::size_t i = 0; i < face.size(); ++i) {
      const std::int32_t v = face[i];
      if (walked[static_cast<std::size_t>(v)]) continue;
      walked[static_cast<std::size_t>(v)] = 1;
      std::int32_t count = 0, g = f;
      std::size_t c = i;
      do {
        ++count;
        const auto gf = m.face(g);
        const std::int32_t prev = gf[(c + gf.size() - 1) % gf.size()];
        const HalfEdge& twin = half_edges.at(EdgeKey(v, prev));
        g = twin.face;
        c = static_cast<std::size_t>(twin.corner);
      } while (!(g == f && c == i) && count <= corners_at[static_cast<std::size_t>(v)]);
      if (count != corners_at[static_cast<std::size_t>(v)])
        return fail("vertex " + std::to_string(v) + " is non-manifold: its faces form more than one fan");
    }
  }
  for (std::size_t i = 0; i < cage.creases.size(); ++i) {
    const auto& c = cage.creases[i];
    const std::string n = "crease " + std::to_string(i) + " " + EdgeName(c.a, c.b);
    if (c.a < 0 || c.a >= V || c.b < 0 || c.b >= V) return fail(n + ": vertex index out of range (" + std::to_string(V) + " vertices)");
    if (!half_edges.count(EdgeKey(c.a, c.b))) return fail(n + ": not an edge of the cage");
    if (!std::isfinite(c.sharpness) || c.sharpness < 0) return fail(n + ": sharpness must be finite and >= 0");
  }
  for (std::size_t i = 0; i < cage.corners.size(); ++i) {
    const auto& c = cage.corners[i];
    const std::string n = "corner " + std::to_string(i) + " (vertex " + std::to_string(c.vertex) + ")";
    if (c.vertex < 0 || c.vertex >= V) return fail(n + ": vertex index out of range (" + std::to_string(V) + " vertices)");
    if (!std::isfinite(c.sharpness) || c.sharpness < 0) return fail(n + ": sharpness must be finite and >= 0");
  }
  return true;
}

Points3d RefinedCage::Refine(const Points3d& coarse) const {
  Points3d q = Points3d::Zero(static_cast<Eigen::Index>(stencil_offsets.size()) - 1, 3);
  for (Eigen::Index r = 0; r < q.rows(); ++r)
    for (std::int32_t n = stencil_offsets[static_cast<std::size_t>(r)]; n < stencil_offsets[static_cast<std::size_t>(r) + 1]; ++n)
      q.row(r) += stencil_weights[static_cast<std::size_t>(n)] * coarse.row(stencil_indices[static_cast<std::size_t>(n)]);
  return q;
}

RefinedCage RefineCage(const Cage& cage, int level) {
  if (level < 0 || level > 6) Fail(cage, "level must be 0 to 6, got " + std::to_string(level));
  if (std::string why; !cage.IsValid(&why)) Fail(cage, why);
  const Mesh& m = cage.mesh;
  const std::int32_t C = m.vertex_count();
  RefinedCage out;
  out.level = level;
  out.coarse_count = C;
  if (level == 0) {
    out.face_offsets = m.face_offsets;
    out.face_vertices = m.face_vertices;
    for (std::int32_t v = 0; v <= C; ++v) out.stencil_offsets.push_back(v);
    for (std::int32_t v = 0; v < C; ++v) {
      out.stencil_indices.push_back(v);
      out.stencil_weights.push_back(1.0);
    }
  } else {
    std::vector<int> counts(static_cast<std::size_t>(m.face_count()));
    for (std::int32_t f = 0; f < m.face_count(); ++f) counts[static_cast<std::size_t>(f)] = static_cast<int>(m.face(f).size());
    std::vector<Far::Index> crease_pairs, corner_vertices;
    std::vector<float> crease_weights, corner_weights;
    for (const auto& c : cage.creases) {
      crease_pairs.push_back(c.a);
      crease_pairs.push_back(c.b);
      crease_weights.push_back(c.sharpness);
    }
    for (const auto& c : cage.corners) {
      corner_vertices.push_back(c.vertex);
      corner_weights.push_back(c.sharpness);
    }
    Far::TopologyDescriptor desc;
    desc.numVertices = C;
    desc.numFaces = m.face_count();
    desc.numVertsPerFace = counts.data();
    desc.vertIndicesPerFace = m.face_vertices.data();
    desc.numCreases = static_cast<int>(cage.creases.size());
    desc.creaseVertexIndexPairs = crease_pairs.data();
    desc.creaseWeights = crease_weights.data();
    desc.numCorners = static_cast<int>(cage.corners.size());
    desc.cornerVertexIndices = corner_vertices.data();
    desc.cornerWeights = corner_weights.data();

    Sdc::Options sdc;
    // Boundary rules ("green" edges) for completeness; Cage::IsValid admits closed cages only.
    sdc.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_AND_CORNER);
    using Factory = Far::TopologyRefinerFactory<Far::TopologyDescriptor>;
    std::unique_ptr<Far::TopologyRefiner> refiner;
    {
      std::lock_guard lock(g_osd_mutex);
      g_osd_error.clear();
      Far::SetErrorCallback(OsdErrorCallback);
      Factory::Options options(Sdc::SCHEME_CATMARK, sdc);
      options.validateFullTopology = true;
      refiner.reset(Factory::Create(desc, options));
      Far::SetErrorCallback(nullptr);
      if (!refiner) Fail(cage, "OpenSubdiv rejected the cage topology: " + g_osd_error);
    }
    refiner->RefineUniform(Far::TopologyRefiner::UniformOptions(level));

    Far::StencilTableFactoryReal<double>::Options so;
    so.generateIntermediateLevels = false;  // stencils of the finest level only
    so.generateOffsets = true;
    std::unique_ptr<const Far::StencilTableReal<double>> table(
        Far::StencilTableFactoryReal<double>::Create(*refiner, so));
    const Far::TopologyLevel& finest = refiner->GetLevel(level);
    if (!table || table->GetNumStencils() != finest.GetNumVertices())
      Fail(cage, "OpenSubdiv produced no stencils for the refined cage");
    const auto& sizes = table->GetSizes();
    const auto& offsets = table->GetOffsets();
    const auto& indices = table->GetControlIndices();
    const auto& weights = table->GetWeights();
    for (int s = 0; s < table->GetNumStencils(); ++s) {
      out.stencil_offsets.push_back(static_cast<std::int32_t>(out.stencil_indices.size()));
      for (int n = offsets[static_cast<std::size_t>(s)]; n < offsets[static_cast<std::size_t>(s)] + sizes[static_cast<std::size_t>(s)]; ++n) {
        out.stencil_indices.push_back(indices[static_cast<std::size_t>(n)]);
        out.stencil_weights.push_back(weights[static_cast<std::size_t>(n)]);
      }
    }
    out.stencil_offsets.push_back(static_cast<std::int32_t>(out.stencil_indices.size()));
    for (int f = 0; f < finest.GetNumFaces(); ++f) {
      const auto fv = finest.GetFaceVertices(f);
      for (int i = 0; i < fv.size(); ++i) out.face_vertices.push_back(fv[i]);
      out.face_offsets.push_back(static_cast<std::int32_t>(out.face_vertices.size()));
    }
  }
  out.coarse_points = m.positions.cast<double>();
  out.points = out.Refine(out.coarse_points);
  // Triangles: quads along their shorter rest diagonal, other polygons (level 0 only) as fans.
  for (std::size_t f = 0; f + 1 < out.face_offsets.size(); ++f) {
    const std::int32_t* v = out.face_vertices.data() + out.face_offsets[f];
    const std::int32_t n = out.face_offsets[f + 1] - out.face_offsets[f];
    if (n == 4) {
      const double d02 = (out.points.row(v[0]) - out.points.row(v[2])).squaredNorm();
      const double d13 = (out.points.row(v[1]) - out.points.row(v[3])).squaredNorm();
      if (d02 <= d13) {
        out.triangles.emplace_back(v[0], v[1], v[2]);
        out.triangles.emplace_back(v[0], v[2], v[3]);
      } else {
        out.triangles.emplace_back(v[0], v[1], v[3]);
        out.triangles.emplace_back(v[1], v[2], v[3]);
      }
    } else {
      for (std::int32_t i = 1; i + 1 < n; ++i) out.triangles.emplace_back(v[0], v[i], v[i + 1]);
    }
  }
  return out;
}

}  // namespace exo::core
