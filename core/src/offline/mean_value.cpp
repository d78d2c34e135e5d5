// 3D mean value coordinates (Ju, Schaefer & Warren 2005, "Mean value coordinates for closed
// triangular meshes", Figure 4: the robust per-triangle evaluation), the winding number of a
// closed triangle mesh (Van Oosterom & Strackee 1983 solid angles), and point-triangle distance.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <unordered_map>

#include "exo/core/offline/cage_bind.h"

namespace exo::core {
namespace {

constexpr double kPi = std::numbers::pi;
// A point closer than kVertexEps·scale to a cage vertex is on it; a triangle with π − h below
// kAngleEps holds the point; |s_i| below kAngleEps means the point is in the triangle's plane.
constexpr double kVertexEps = 1e-12;
constexpr double kAngleEps = 1e-10;

// atan(x) for 0 ≤ x ≤ 1: Cephes' atan (S. L. Moshier), reduction by π/4 above 0.66 and the
// rational approximation x + x·z·P(z)/Q(z), z = x², with relative error ~1e-16. Branch-free, so
// the loops that call it stay simple; std::atan is checked against it in the tests.
inline double AtanUnit(double x) {
  const bool big = x > 0.66;
  const double r = big ? (x - 1.0) / (x + 1.0) : x;
  const double z = r * r;
  const double p = (((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z -
                     7.500855792314704667340e1) * z - 1.228866684490136173410e2) * z -
                   6.485021904942025371773e1;
  const double q = ((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z +
                     4.328810604912902668951e2) * z + 4.853903996359136964868e2) * z +
                   1.945506571482613964425e2;
  const double a = r + r * (z * p / q);
  return big ? 0.25 * kPi + (a + 0.5 * 6.123233995736765886130e-17) : a;
}

// atan2(y, x) for y, x ≥ 0, not both 0.
inline double Atan2FirstQuadrant(double y, double x) {
  const bool swap = y > x;
  const double num = swap ? x : y, den = swap ? y : x;
  const double a = AtanUnit(den > 0.0 ? num / den : 0.0);
  return swap ? 0.5 * kPi - a : a;
}

inline double FastAtan2(double y, double x) {
  double a = Atan2FirstQuadrant(std::abs(y), std::abs(x));
  if (x < 0.0) a = kPi - a;
  return y < 0.0 ? -a : a;
}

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

MeanValuePoint Normalise(std::span<double> weights, double sum, double omega) {
  MeanValuePoint r;
  r.winding = omega / (4.0 * kPi);
  if (!(std::isfinite(sum) && sum != 0.0)) {
    std::fill(weights.begin(), weights.end(), 0.0);
    r.finite = false;
    return r;
  }
  const double inv = 1.0 / sum;
  for (double& w : weights) w *= inv;
  for (double w : weights)
    if (!std::isfinite(w)) {
      std::fill(weights.begin(), weights.end(), 0.0);
      r.finite = false;
      return r;
    }
  return r;
}

}  // namespace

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
  if (points.rows() > 0) m.scale = (points.colwise().maxCoeff() - points.colwise().minCoeff()).norm();
  if (!(m.scale > 0.0)) m.scale = 1.0;
  return m;
}

std::size_t MeanValueScratch::bytes() const {
  return sizeof(double) * (ux.capacity() + uy.capacity() + uz.capacity() + d.capacity() + theta.capacity() +
                           half_sin.capacity() + half_cos.capacity() + sin_theta.capacity());
}

MeanValuePoint MeanValueCoordinates(const MeanValueMesh& mesh, const Eigen::Vector3d& x, std::span<double> weights,
                                    MeanValueScratch& s, bool want_winding) {
  const Points3d& P = *mesh.points;
  const std::size_t R = static_cast<std::size_t>(P.rows()), E = mesh.edges.size();
  s.ux.resize(R);
  s.uy.resize(R);
  s.uz.resize(R);
  s.d.resize(R);
  s.theta.resize(E);
  s.half_sin.resize(E);
  s.half_cos.resize(E);
  s.sin_theta.resize(E);
  const double eps_d = kVertexEps * mesh.scale;
  const double* p = P.data();
  for (std::size_t j = 0; j < R; ++j) {
    const double dx = p[3 * j] - x.x(), dy = p[3 * j + 1] - x.y(), dz = p[3 * j + 2] - x.z();
    const double d = std::sqrt(dx * dx + dy * dy + dz * dz);
    if (d < eps_d) {  // on a cage vertex: its value exactly
      std::fill(weights.begin(), weights.end(), 0.0);
      weights[j] = 1.0;
      MeanValuePoint r;
      r.on_surface = true;
      return r;
    }
    const double inv = 1.0 / d;
    s.ux[j] = dx * inv;
    s.uy[j] = dy * inv;
    s.uz[j] = dz * inv;
    s.d[j] = d;
  }
  // Per edge (a, b): half the angle at x, α = θ/2, from sin α = |u_a − u_b|/2, cos α = |u_a + u_b|/2.
  for (std::size_t e = 0; e < E; ++e) {
    const std::size_t a = static_cast<std::size_t>(mesh.edges[e][0]), b = static_cast<std::size_t>(mesh.edges[e][1]);
    const double mx = s.ux[a] - s.ux[b], my = s.uy[a] - s.uy[b], mz = s.uz[a] - s.uz[b];
    const double px = s.ux[a] + s.ux[b], py = s.uy[a] + s.uy[b], pz = s.uz[a] + s.uz[b];
    const double sa = 0.5 * std::sqrt(mx * mx + my * my + mz * mz);
    const double ca = 0.5 * std::sqrt(px * px + py * py + pz * pz);
    s.half_sin[e] = sa;
    s.half_cos[e] = ca;
    s.theta[e] = 2.0 * Atan2FirstQuadrant(sa, ca);
    s.sin_theta[e] = 2.0 * sa * ca;
  }
  std::fill(weights.begin(), weights.end(), 0.0);
  double sum = 0.0, omega = 0.0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Eigen::Vector3i& v = mesh.triangles[t];
    const Eigen::Vector3i& te = mesh.tri_edges[t];
    double th[3], sa[3], ca[3], st[3], d[3];
    for (int i = 0; i < 3; ++i) {
      const std::size_t e = static_cast<std::size_t>(te[i]);
      th[i] = s.theta[e];
      sa[i] = s.half_sin[e];
      ca[i] = s.half_cos[e];
      st[i] = s.sin_theta[e];
      d[i] = s.d[static_cast<std::size_t>(v[i])];
    }
    const double h = 0.5 * (th[0] + th[1] + th[2]);
    if (kPi - h < kAngleEps) return OnTriangle(v, st, d, weights);  // x on the triangle
    const std::size_t i0 = static_cast<std::size_t>(v[0]), i1 = static_cast<std::size_t>(v[1]),
                      i2 = static_cast<std::size_t>(v[2]);
    // det[u_0 u_1 u_2] = u_0 · (u_1 × u_2)
    const double det = s.ux[i0] * (s.uy[i1] * s.uz[i2] - s.uz[i1] * s.uy[i2]) +
                       s.uy[i0] * (s.uz[i1] * s.ux[i2] - s.ux[i1] * s.uz[i2]) +
                       s.uz[i0] * (s.ux[i1] * s.uy[i2] - s.uy[i1] * s.ux[i2]);
    if (want_winding) {
      // tan(Ω/2) = det / (1 + u_0·u_1 + u_1·u_2 + u_2·u_0), u_a·u_b = cos θ = cos²α − sin²α.
      const double den = 1.0 + (ca[0] * ca[0] - sa[0] * sa[0]) + (ca[1] * ca[1] - sa[1] * sa[1]) +
                         (ca[2] * ca[2] - sa[2] * sa[2]);
      omega += 2.0 * FastAtan2(det, den);
    }
    // sin h and sin(h − θ_i) = sin(α_{i+1} + α_{i−1} − α_i) by the addition formulas.
    const double sss = sa[0] * sa[1] * sa[2];
    const double scc0 = sa[0] * ca[1] * ca[2], scc1 = ca[0] * sa[1] * ca[2], scc2 = ca[0] * ca[1] * sa[2];
    const double sin_h = scc0 + scc1 + scc2 - sss;
    const double sin_h0 = -scc0 + scc1 + scc2 + sss;
    const double sin_h1 = scc0 - scc1 + scc2 + sss;
    const double sin_h2 = scc0 + scc1 - scc2 + sss;
    const double c0 = 2.0 * sin_h * sin_h0 / (st[1] * st[2]) - 1.0;
    const double c1 = 2.0 * sin_h * sin_h1 / (st[2] * st[0]) - 1.0;
    const double c2 = 2.0 * sin_h * sin_h2 / (st[0] * st[1]) - 1.0;
    const double sign = det < 0.0 ? -1.0 : 1.0;
    const double s0 = sign * std::sqrt(std::max(0.0, 1.0 - c0 * c0));
    const double s1 = sign * std::sqrt(std::max(0.0, 1.0 - c1 * c1));
    const double s2 = sign * std::sqrt(std::max(0.0, 1.0 - c2 * c2));
    // x in the triangle's plane, outside it (or NaN from a vanishing sin θ): no contribution.
    if (!(std::abs(s0) > kAngleEps && std::abs(s1) > kAngleEps && std::abs(s2) > kAngleEps)) continue;
    const double w0 = (th[0] - c1 * th[2] - c2 * th[1]) / (d[0] * st[1] * s2);
    const double w1 = (th[1] - c2 * th[0] - c0 * th[2]) / (d[1] * st[2] * s0);
    const double w2 = (th[2] - c0 * th[1] - c1 * th[0]) / (d[2] * st[0] * s1);
    weights[i0] += w0;
    weights[i1] += w1;
    weights[i2] += w2;
    sum += w0 + w1 + w2;
  }
  return Normalise(weights, sum, omega);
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

namespace {
// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection, 5.1.5).
Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                  const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  const double denom = 1.0 / (va + vb + vc);
  if (!std::isfinite(denom)) return a;  // degenerate triangle
  return a + ab * (vb * denom) + ac * (vc * denom);
}
}  // namespace

double DistanceToTriangles(const Points3d& P, std::span<const Eigen::Vector3i> triangles, const Eigen::Vector3d& x) {
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3i& t : triangles) {
    const Eigen::Vector3d q = ClosestOnTriangle(x, P.row(t[0]), P.row(t[1]), P.row(t[2]));
    best = std::min(best, (q - x).squaredNorm());
  }
  return std::sqrt(best);
}

}  // namespace exo::core
