// 3D mean value coordinates (Ju, Schaefer & Warren 2005, "Mean value coordinates for closed
// triangular meshes", Figure 4: the robust per-triangle evaluation), the winding number of a
// closed triangle mesh (Van Oosterom & Strackee 1983 solid angles), and point-triangle distance.
// Compiled with -fno-math-errno -fno-trapping-math -fno-rounding-math (core/CMakeLists.txt) so
// that the per-edge loop vectorises: sqrt of non-negative values, branch-free selects. The fast
// coordinates (mean_value_kernel.h) have a baseline and an AVX2 build, picked by
// core::CpuHasAvx2Fma() (mean_value_avx2.cpp), and their lanes an AVX-512 build, picked by
// core::CpuHasAvx512() (mean_value_avx512.cpp).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <unordered_map>

#include "exo/core/cpu.h"
#include "exo/core/offline/cage_bind.h"

namespace exo::core {
namespace {

#include "mean_value_kernel.h"

// Barycentric coordinates of a point on a triangle from the angles at it (Ju et al.: w_i =
// sin θ_i d_{i−1} d_{i+1}), normalised.
MeanValuePoint OnTriangle(const Eigen::Vector3i& v, const double st[3], const double d[3], std::span<double> weights) {
  std::fill(weights.begin(), weights.end(), 0.0);
  double w[3] = {st[0] * d[2] * d[1], st[1] * d[0] * d[2], st[2] * d[1] * d[0]};
  const double sum = w[0] + w[1] + w[2];
  if (!(sum > 0.0)) {  // the three angles vanish only at a vertex, handled before; stay finite anyway
    w[0] = w[1] = w[2] = 1.0;
  }
  const double total = w[0] + w[1] + w[2];
  for (int i = 0; i < 3; ++i) weights[static_cast<std::size_t>(v[i])] += w[i] / total;
  MeanValuePoint r;
  r.on_surface = true;
  return r;
}

}  // namespace

namespace mean_value_detail {
MeanValuePoint MeanValueAvx2(const MeanValueMesh& mesh, const Eigen::Vector3d& x, std::span<double> weights,
                             MeanValueScratch& s, bool want_winding);
unsigned MeanValueLanesAvx2(const MeanValueMesh& mesh, const Eigen::Vector3d* x, double* U, double* W,
                            MeanValuePoint* out);
void ComposeLanesAvx2(std::size_t C, const std::int32_t* col_offsets, const std::int32_t* rows, const double* values,
                      const double* b, double* w);
unsigned MeanValueLanesAvx512(const MeanValueMesh& mesh, const Eigen::Vector3d* x, double* U, double* W,
                              MeanValuePoint* out);
void ComposeLanesAvx512(std::size_t C, const std::int32_t* col_offsets, const std::int32_t* rows,
                        const double* values, const double* b, double* w);
}  // namespace mean_value_detail

namespace {
// A 64-byte aligned view of n doubles in v (a Lane of any build).
double* Aligned64(std::vector<double>& v, std::size_t n) {
  v.resize(n + 8);
  const auto a = reinterpret_cast<std::uintptr_t>(v.data());
  return v.data() + ((64 - a % 64) % 64) / sizeof(double);
}

// The build to run: the one asked for if the dispatch allows it, else the widest allowed.
MeanValueBuild Pick(MeanValueBuild asked) {
  const MeanValueBuild widest = CpuHasAvx512()    ? MeanValueBuild::kAvx512
                                : CpuHasAvx2Fma() ? MeanValueBuild::kAvx2
                                                  : MeanValueBuild::kPortable;
  if (asked == MeanValueBuild::kDispatch || static_cast<int>(asked) > static_cast<int>(widest)) return widest;
  return asked;
}
}  // namespace

unsigned MeanValueCoordinatesLanes(const MeanValueMesh& mesh, const Eigen::Vector3d x[kMeanValueLanes],
                                   MeanValueLanesScratch& s, MeanValuePoint out[kMeanValueLanes],
                                   MeanValueBuild build) {
  const std::size_t R = static_cast<std::size_t>(mesh.points->rows());
  s.weights = Aligned64(s.weight_storage, kMeanValueLanes * R);
  switch (Pick(build)) {
    case MeanValueBuild::kAvx512:
      return mean_value_detail::MeanValueLanesAvx512(mesh, x, Aligned64(s.vertices, 4 * kMeanValueLanes * R),
                                                     s.weights, out);
    case MeanValueBuild::kAvx2:
      return mean_value_detail::MeanValueLanesAvx2(mesh, x, Aligned64(s.vertices, 4 * kMeanValueWidth * R), s.weights,
                                                   out);
    default:
      return MeanValueLanesAll(mesh, x, Aligned64(s.vertices, 4 * kMeanValueWidth * R), s.weights, out);
  }
}

std::size_t MeanValueLanesScratch::bytes() const {
  return sizeof(double) * (vertices.capacity() + weight_storage.capacity());
}

void ComposeLanes(std::size_t C, const std::int32_t* col_offsets, const std::int32_t* rows, const double* values,
                  const double* b, double* w, MeanValueBuild build) {
  switch (Pick(build)) {
    case MeanValueBuild::kAvx512:
      return mean_value_detail::ComposeLanesAvx512(C, col_offsets, rows, values, b, w);
    case MeanValueBuild::kAvx2:
      return mean_value_detail::ComposeLanesAvx2(C, col_offsets, rows, values, b, w);
    default:
      return ComposeLanesKernel(C, col_offsets, rows, values, b, w);
  }
}

MeanValueMesh MakeMeanValueMesh(const Points3d& points, std::span<const Eigen::Vector3i> triangles) {
  MeanValueMesh m;
  m.points = &points;
  m.triangles.assign(triangles.begin(), triangles.end());
  std::unordered_map<std::uint64_t, int> index;
  index.reserve(triangles.size() * 2);
  m.tri_edges.resize(triangles.size());
  for (std::size_t t = 0; t < triangles.size(); ++t)
    for (int i = 0; i < 3; ++i) {
      int a = triangles[t][(i + 1) % 3], b = triangles[t][(i + 2) % 3];
      if (a > b) std::swap(a, b);
      const std::uint64_t key = (static_cast<std::uint64_t>(a) << 32) | static_cast<std::uint32_t>(b);
      auto [it, fresh] = index.emplace(key, static_cast<int>(m.edges.size()));
      if (fresh) m.edges.emplace_back(a, b);
      m.tri_edges[t][i] = it->second;
    }
  m.inv_double_area.resize(triangles.size());
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const Eigen::Vector3d a = points.row(triangles[t][0]), b = points.row(triangles[t][1]), c = points.row(triangles[t][2]);
    const double area2 = (b - a).cross(c - a).norm();
    m.inv_double_area[t] = area2 > 0.0 ? 1.0 / area2 : 0.0;
  }
  if (points.rows() > 0) m.scale = (points.colwise().maxCoeff() - points.colwise().minCoeff()).norm();
  if (!(m.scale > 0.0)) m.scale = 1.0;
  return m;
}

std::size_t MeanValueScratch::bytes() const {
  return sizeof(Vertex) * vertices.capacity() +
         sizeof(double) * (e_theta.capacity() + e_sin.capacity() + e_cross_x.capacity() + e_cross_y.capacity() +
                           e_cross_z.capacity() + e_dot.capacity());
}

MeanValuePoint MeanValueCoordinates(const MeanValueMesh& mesh, const Eigen::Vector3d& x, std::span<double> weights,
                                    MeanValueScratch& s, bool want_winding) {
  if (CpuHasAvx2Fma()) return mean_value_detail::MeanValueAvx2(mesh, x, weights, s, want_winding);
  return MeanValueKernel(mesh, x, weights, s, want_winding);
}

MeanValuePoint MeanValueCoordinatesReference(const Points3d& P, std::span<const Eigen::Vector3i> triangles,
                                             const Eigen::Vector3d& x, std::span<double> weights) {
  double scale = (P.colwise().maxCoeff() - P.colwise().minCoeff()).norm();
  if (!(scale > 0.0)) scale = 1.0;
  std::fill(weights.begin(), weights.end(), 0.0);
  const Eigen::Index R = P.rows();
  std::vector<Eigen::Vector3d> u(static_cast<std::size_t>(R));
  std::vector<double> dist(static_cast<std::size_t>(R));
  for (Eigen::Index j = 0; j < R; ++j) {
    const Eigen::Vector3d q = P.row(j).transpose() - x;
    dist[static_cast<std::size_t>(j)] = q.norm();
    if (dist[static_cast<std::size_t>(j)] < kVertexEps * scale) {
      weights[static_cast<std::size_t>(j)] = 1.0;
      MeanValuePoint r;
      r.on_surface = true;
      return r;
    }
    u[static_cast<std::size_t>(j)] = q / dist[static_cast<std::size_t>(j)];
  }
  double sum = 0.0, omega = 0.0;
  for (const Eigen::Vector3i& v : triangles) {
    Eigen::Vector3d uu[3];
    double d[3], l[3], th[3];
    for (int i = 0; i < 3; ++i) {
      uu[i] = u[static_cast<std::size_t>(v[i])];
      d[i] = dist[static_cast<std::size_t>(v[i])];
    }
    for (int i = 0; i < 3; ++i) {
      l[i] = (uu[(i + 1) % 3] - uu[(i + 2) % 3]).norm();
      th[i] = 2.0 * std::asin(std::min(1.0, l[i] / 2.0));
    }
    const double h = (th[0] + th[1] + th[2]) / 2.0;
    if (kPi - h < kAngleEps) {
      const double st[3] = {std::sin(th[0]), std::sin(th[1]), std::sin(th[2])};
      return OnTriangle(v, st, d, weights);
    }
    const double det = uu[0].dot(uu[1].cross(uu[2]));
    omega += 2.0 * std::atan2(det, 1.0 + uu[0].dot(uu[1]) + uu[1].dot(uu[2]) + uu[2].dot(uu[0]));
    double c[3], s[3];
    bool skip = false;
    for (int i = 0; i < 3; ++i) {
      c[i] = 2.0 * std::sin(h) * std::sin(h - th[i]) / (std::sin(th[(i + 1) % 3]) * std::sin(th[(i + 2) % 3])) - 1.0;
      s[i] = (det < 0.0 ? -1.0 : 1.0) * std::sqrt(std::max(0.0, 1.0 - c[i] * c[i]));
      if (!(std::abs(s[i]) > kAngleEps)) skip = true;
    }
    if (skip) continue;
    for (int i = 0; i < 3; ++i) {
      const int n = (i + 1) % 3, p = (i + 2) % 3;
      const double w = (th[i] - c[n] * th[p] - c[p] * th[n]) / (d[i] * std::sin(th[n]) * s[p]);
      weights[static_cast<std::size_t>(v[i])] += w;
      sum += w;
    }
  }
  return Normalise(weights, sum, omega);
}

double DistanceToTriangles(const Points3d& P, std::span<const Eigen::Vector3i> triangles, const Eigen::Vector3d& x) {
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3i& t : triangles) {
    double bary[3];
    const Eigen::Vector3d q = ClosestOnTriangle(x, P.row(t[0]), P.row(t[1]), P.row(t[2]), bary);
    best = std::min(best, (q - x).squaredNorm());
  }
  return std::sqrt(best);
}

}  // namespace exo::core
