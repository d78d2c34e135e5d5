// Internal: the fast 3D mean value coordinates and their helpers, written once and compiled for each
// build (exo/core/cpu.h): the baseline in mean_value.cpp, AVX2 in mean_value_avx2.cpp and AVX-512
// (the lanes) in mean_value_avx512.cpp.
// The same IEEE operations in the same order either way (no reassociation, and no FMA contraction:
// both files are compiled with -ffp-contract=off, core/CMakeLists.txt), so both builds give the
// same bits; mean_value_avx512.cpp compiles the lanes part alone (EXO_MEAN_VALUE_LANES_ONLY) with
// 8 lanes. Include it inside an anonymous namespace, after the standard library, Eigen and
// exo/core/offline/cage_bind.h; it includes nothing.

constexpr double kPi = std::numbers::pi;
// A point closer than kVertexEps·scale to a cage vertex is on it, closer than kFaceEps·scale to
// a triangle on that triangle (1e-6: a few float roundings of coordinates of the cage's size, so
// float points on the surface snap to it). A triangle whose plane is closer to x than
// kSkipRatio × x's distance to the triangle is skipped (its contribution is O(ratio), its
// evaluation error O(1e-16/ratio)). The reference's Figure 4 tests (π − h, |s_i|) use kAngleEps.
constexpr double kVertexEps = 1e-12;
constexpr double kFaceEps = 1e-6;

#ifndef EXO_MEAN_VALUE_LANES_ONLY
constexpr double kSkipRatio = 1e-8;
constexpr double kAngleEps = 1e-10;

// atan(n/d) for 0 ≤ n ≤ d, d > 0: Cephes' atan (S. L. Moshier): above 0.66 the argument is
// reduced by π/4, atan(r) = π/4 + atan((r − 1)/(r + 1)) = π/4 + atan((n − d)/(n + d)), then the
// rational approximation a + a·z·P(z)/Q(z), z = a², relative error ~1e-16. Two divisions and no
// branches; std::atan2 is the reference it is tested against (through the reference MVC).
inline double AtanRatio(double n, double d) {
  const bool big = n > 0.66 * d;
  const double a = (big ? n - d : n) / (big ? n + d : d);
  const double z = a * a;
  const double p = (((-8.750608600031904122785e-1 * z - 1.615753718733365076637e1) * z -
                     7.500855792314704667340e1) * z - 1.228866684490136173410e2) * z -
                   6.485021904942025371773e1;
  const double q = ((((z + 2.485846490142306297962e1) * z + 1.650270098316988542046e2) * z +
                     4.328810604912902668951e2) * z + 4.853903996359136964868e2) * z +
                   1.945506571482613964425e2;
  const double r = a + a * (z * p / q);
  return big ? 0.25 * kPi + (r + 0.5 * 6.123233995736765886130e-17) : r;
}

// atan2(y, x) for y, x ≥ 0, not both 0.
inline double Atan2FirstQuadrant(double y, double x) {
  const bool swap = y > x;
  const double num = swap ? x : y, den = swap ? y : x;
  const double a = AtanRatio(num, std::max(den, 1e-300));  // (0, 0) gives 0
  return swap ? 0.5 * kPi - a : a;
}

// The winding number Σ_t Ω_t / 4π without an arctangent per triangle: Ω_t/2 = arg z_t with
// z_t = (1 + u_0·u_1 + u_1·u_2 + u_2·u_0) + i det[u_0 u_1 u_2] (Van Oosterom & Strackee), each
// |arg z_t| < π. The product Z = Π z_t turns by Σ arg z_t; every time it passes the negative real
// axis counter-clockwise (clockwise) the sum gains (loses) 2π. So Σ arg z_t = 2π·k + arg Z.
struct WindingAccumulator {
  double re = 1.0, im = 0.0;
  int k = 0;
  void Add(double zr, double zi) {
    const double nr = re * zr - im * zi, ni = re * zi + im * zr;
    if (zi > 0.0 && im >= 0.0 && ni < 0.0) ++k;
    if (zi < 0.0 && im < 0.0 && ni >= 0.0) --k;
    re = nr;
    im = ni;
    // Keep Z in range (|z_t| ≤ 4; tiny near the surface): exact power-of-two rescaling.
    const double m = std::max(std::abs(re), std::abs(im));
    if (m > 0x1p200) {
      re *= 0x1p-200;
      im *= 0x1p-200;
    } else if (m < 0x1p-200 && m > 0.0) {
      re *= 0x1p200;
      im *= 0x1p200;
    }
  }
  /// Σ Ω_t / 4π = (2π·k + arg Z) / 2π.
  double Winding() const { return static_cast<double>(k) + std::atan2(im, re) / (2.0 * kPi); }
};

// θ = atan2(|c|, dot) and the unit normal c/|c| of each edge, over contiguous arrays (a loop the
// compiler vectorises; a separate function so that the restrict pointers are parameters).
void EdgeAngles(std::size_t n, const double* __restrict dot, double* __restrict cx, double* __restrict cy,
                double* __restrict cz, double* __restrict theta, double* __restrict sin_theta) {
  for (std::size_t e = 0; e < n; ++e) {
    const double sn = std::sqrt(cx[e] * cx[e] + cy[e] * cy[e] + cz[e] * cz[e]);
    const double inv = 1.0 / std::max(sn, 1e-300);  // the cross product is 0 when sn is
    const double a = Atan2FirstQuadrant(sn, std::abs(dot[e]));
    theta[e] = dot[e] < 0.0 ? kPi - a : a;
    sin_theta[e] = sn;
    cx[e] *= inv;
    cy[e] *= inv;
    cz[e] *= inv;
  }
}

// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection, 5.1.5), with its
// barycentric coordinates.
Eigen::Vector3d ClosestOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                  const Eigen::Vector3d& c, double bary[3]) {
  auto set = [&](double u, double v, double w) {
    bary[0] = u;
    bary[1] = v;
    bary[2] = w;
    return Eigen::Vector3d(u * a + v * b + w * c);
  };
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return set(1, 0, 0);
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return set(0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return set(1 - v, v, 0);
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return set(0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return set(1 - w, 0, w);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return set(0, 1 - w, w);
  }
  const double denom = 1.0 / (va + vb + vc);
  if (!std::isfinite(denom)) return set(1, 0, 0);  // degenerate triangle
  const double v = vb * denom, w = vc * denom;
  return set(1 - v - w, v, w);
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

// MeanValueCoordinates (exo/core/offline/cage_bind.h).
MeanValuePoint MeanValueKernel(const MeanValueMesh& mesh, const Eigen::Vector3d& x, std::span<double> weights,
                               MeanValueScratch& s, bool want_winding) {
  const Points3d& P = *mesh.points;
  const std::size_t R = static_cast<std::size_t>(P.rows()), E = mesh.edges.size();
  s.vertices.resize(R);
  MeanValueScratch::Vertex* U = s.vertices.data();
  const double eps_vertex = kVertexEps * mesh.scale, eps_face = kFaceEps * mesh.scale;
  const double* p = P.data();
  for (std::size_t j = 0; j < R; ++j) {
    const double dx = p[3 * j] - x.x(), dy = p[3 * j + 1] - x.y(), dz = p[3 * j + 2] - x.z();
    const double d = std::sqrt(dx * dx + dy * dy + dz * dz);
    if (d < eps_vertex) {  // on a cage vertex: its value exactly
      std::fill(weights.begin(), weights.end(), 0.0);
      weights[j] = 1.0;
      MeanValuePoint r;
      r.on_surface = true;
      return r;
    }
    const double inv = 1.0 / d;
    U[j] = {dx * inv, dy * inv, dz * inv, inv};
  }
  // Per edge (a, b): the angle at x, θ = atan2(|u_a × u_b|, u_a·u_b) (accurate at any angle),
  // and the unit normal of the plane (x, a, b), n = u_a × u_b / sin θ. Two passes: the gather
  // (indexed), then the arithmetic on contiguous arrays, which the compiler vectorises.
  for (auto* v : {&s.e_theta, &s.e_sin, &s.e_cross_x, &s.e_cross_y, &s.e_cross_z, &s.e_dot}) v->resize(E);
  double* __restrict et = s.e_theta.data();
  double* __restrict es = s.e_sin.data();
  double* __restrict ex = s.e_cross_x.data();
  double* __restrict ey = s.e_cross_y.data();
  double* __restrict ez = s.e_cross_z.data();
  double* __restrict ed = s.e_dot.data();
  for (std::size_t e = 0; e < E; ++e) {
    const MeanValueScratch::Vertex& A = U[mesh.edges[e][0]];
    const MeanValueScratch::Vertex& B = U[mesh.edges[e][1]];
    ex[e] = A.uy * B.uz - A.uz * B.uy;
    ey[e] = A.uz * B.ux - A.ux * B.uz;
    ez[e] = A.ux * B.uy - A.uy * B.ux;
    ed[e] = A.ux * B.ux + A.uy * B.uy + A.uz * B.uz;
  }
  EdgeAngles(E, ed, ex, ey, ez, et, es);
  std::fill(weights.begin(), weights.end(), 0.0);
  double sum = 0.0;
  double snap_dist = eps_face, snap_bary[3] = {0, 0, 0};
  std::size_t snap_tri = mesh.triangles.size();
  // Four independent products (triangle t into t mod 4), so the multiplications do not wait on
  // each other; Σ arg = Σ_j (2π k_j + arg Z_j).
  WindingAccumulator winding[4];
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Eigen::Vector3i& v = mesh.triangles[t];
    const std::size_t i0 = static_cast<std::size_t>(v[0]), i1 = static_cast<std::size_t>(v[1]),
                      i2 = static_cast<std::size_t>(v[2]);
    const MeanValueScratch::Vertex &U0 = U[i0], &U1 = U[i1], &U2 = U[i2];
    // det[u_0 u_1 u_2] = u_0 · (u_1 × u_2)
    const double det = U0.ux * (U1.uy * U2.uz - U1.uz * U2.uy) + U0.uy * (U1.uz * U2.ux - U1.ux * U2.uz) +
                       U0.uz * (U1.ux * U2.uy - U1.uy * U2.ux);
    // Distance from x to the triangle's plane: 6·volume / (2·area), volume = det·d_0 d_1 d_2 / 6;
    // compared without dividing: plane < eps ⟺ |det|/(2·area) < eps / (d_0 d_1 d_2).
    const double inv_ddd = U0.inv_d * U1.inv_d * U2.inv_d;
    if (!(std::abs(det) * mesh.inv_double_area[t] >= eps_face * inv_ddd)) {
      const double plane = std::abs(det) * mesh.inv_double_area[t] / inv_ddd;
      double bary[3];
      const Eigen::Vector3d q = ClosestOnTriangle(x, P.row(v[0]), P.row(v[1]), P.row(v[2]), bary);
      const double dist = (q - x).norm();
      if (dist < eps_face) {  // on the surface: remember the closest such triangle
        if (dist < snap_dist) {
          snap_dist = dist;
          snap_tri = t;
          std::copy(bary, bary + 3, snap_bary);
        }
        continue;
      }
      // In the plane, outside the triangle: the contribution vanishes there (it is O(plane/dist))
      // and its evaluation loses accuracy as 1e-16·dist/plane, so skip it below kSkipRatio.
      if (!(plane >= kSkipRatio * dist)) continue;
    }
    const Eigen::Vector3i& te = mesh.tri_edges[t];
    auto edge = [&](int e) { return MeanValueScratch::Edge{et[e], es[e], ed[e], ex[e], ey[e], ez[e]}; };
    const MeanValueScratch::Edge G0 = edge(te[0]), G1 = edge(te[1]), G2 = edge(te[2]);
    // n_i is the normal of (x, p_{i+1}, p_{i+2}); the edge stores it for (min, max).
    const double s0 = v[1] < v[2] ? 1.0 : -1.0, s1 = v[2] < v[0] ? 1.0 : -1.0, s2 = v[0] < v[1] ? 1.0 : -1.0;
    if (want_winding) winding[t & 3].Add(1.0 + G0.cos_theta + G1.cos_theta + G2.cos_theta, det);
    const double a0 = 0.5 * s0 * G0.theta, a1 = 0.5 * s1 * G1.theta, a2 = 0.5 * s2 * G2.theta;
    const double m0 = a0 * G0.nx + a1 * G1.nx + a2 * G2.nx;
    const double m1 = a0 * G0.ny + a1 * G1.ny + a2 * G2.ny;
    const double m2 = a0 * G0.nz + a1 * G1.nz + a2 * G2.nz;
    // μ_i = (n_i·m)/(n_i·u_i), n_i·u_i = det / sin θ_i; the coordinate gets μ_i / d_i.
    const double inv_det = 1.0 / det;
    const double w0 = s0 * (G0.nx * m0 + G0.ny * m1 + G0.nz * m2) * G0.sin_theta * inv_det * U0.inv_d;
    const double w1 = s1 * (G1.nx * m0 + G1.ny * m1 + G1.nz * m2) * G1.sin_theta * inv_det * U1.inv_d;
    const double w2 = s2 * (G2.nx * m0 + G2.ny * m1 + G2.nz * m2) * G2.sin_theta * inv_det * U2.inv_d;
    weights[i0] += w0;
    weights[i1] += w1;
    weights[i2] += w2;
    sum += w0 + w1 + w2;
  }
  if (snap_tri < mesh.triangles.size()) {  // on a triangle: the exact surface value at the closest point
    std::fill(weights.begin(), weights.end(), 0.0);
    for (int i = 0; i < 3; ++i) weights[static_cast<std::size_t>(mesh.triangles[snap_tri][i])] += snap_bary[i];
    MeanValuePoint r;
    r.on_surface = true;
    return r;
  }
  const double wn = winding[0].Winding() + winding[1].Winding() + winding[2].Winding() + winding[3].Winding();
  return Normalise(weights, sum, 4.0 * kPi * wn);
}

#endif  // !EXO_MEAN_VALUE_LANES_ONLY

// ---- Several points at once ----------------------------------------------------------------------
// The same coordinates for kMeanValueWidth points, one per lane of a vector of doubles (GCC/Clang
// vector extensions: 8 lanes in zmm registers in the AVX-512 build, 4 in ymm in the AVX2 build,
// SSE2 pairs in the baseline's 4), so every load of the cage's data serves all the lanes and
// nothing is gathered. MeanValueCoordinatesLanes takes kMeanValueLanes (8) points: the 4-lane
// builds run twice, on lanes 0-3 and 4-7 of the same 8-lane layout. Every operation of a lane is
// the lane's own IEEE operation, in the same order in every build (no FMA contraction, no
// reassociation: core/CMakeLists.txt), so the three builds give the same bits.
//
// Each triangle evaluates its three edges itself (an edge is evaluated twice, once per triangle)
// instead of reading a per-edge scratch: the only per-point scratch is the unit vectors
// (#R × lanes × 4 doubles). With c_i = u_{i+1} × u_{i+2}, d_i = u_{i+1}·u_{i+2}, s_i = |c_i| and
// θ_i = atan2(s_i, d_i): m = ½ Σ θ_j c_j / s_j, w_i = (c_i·m) / (det · |p_i − x|) — MeanValueKernel's
// (n_i·m) sin θ_i / (det · |p_i − x|), n_i = c_i / s_i — so the two agree to rounding.
//
// Each edge gives k_j = θ_j / (2 s_j) as one quotient num_j / den_j. An edge seen under a small
// angle (d_j > 0 and s_j² ≤ kSmallT: θ_j ≤ 20.3°) takes it from s_j² alone, k = G(s²)/2 with G(T) =
// asin(√T)/√T ≈ P(T)/Q(T) ([5/5] Padé): no square root, no arctangent. The other edges take
// AtanRatio's (Cephes) arctangent a + a·z·P(z)/Q(z), z = a², a = N/D, multiplied out over D:
// a·(1 + z·P/Q) = N·(Q̃ + T·P̃) / (D·Q̃) with T = N², P̃ = D⁸·P(T/D²), Q̃ = D¹⁰·Q(T/D²) (Horner in
// T with powers of D²), s_j = √(s_j²) and AtanRatio's reductions: θ = A + σ·r (A ∈ {0, π/4, π/2,
// 3π/4, π, ...}, σ = ±1: the reductions' constants), k = ½(A·D·Q̃ + σ·N·(Q̃ + T·P̃)) / (D·Q̃·s).
// A triangle whose three edges are small in every lane (nearly all of them, away from the point)
// skips the second form; a lane's value never depends on the other lanes'. The triangle's three
// quotients and 1/det come from one division: q = 1/(den_0·den_1·den_2·det), k_0/det =
// num_0·den_1·den_2·q, ... (each a few roundings of the exact; the products stay far from
// overflow: |u| = 1 bounds every factor, and a lane where they vanish is near the triangle's
// plane, left to MeanValueKernel).
//
// A lane whose point is within kVertexEps of a vertex or nearer than kFaceEps to a triangle's plane
// (where MeanValueKernel snaps to the surface or skips the triangle) is not computed: its bit in
// the result is 0 and the caller runs MeanValueKernel for it.
#ifndef EXO_MEAN_VALUE_WIDTH
#define EXO_MEAN_VALUE_WIDTH 4
#endif
constexpr int kMeanValueWidth = EXO_MEAN_VALUE_WIDTH;
typedef double Lane __attribute__((vector_size(8 * EXO_MEAN_VALUE_WIDTH)));
// A lane's share of the 8-lane layout: lanes [h·W, h·W + W) of it are the W lanes of pass h.
constexpr std::size_t kLaneSlots = static_cast<std::size_t>(kMeanValueLanes / kMeanValueWidth);

inline Lane Splat(double v) {
  Lane r;
  for (int l = 0; l < kMeanValueWidth; ++l) r[l] = v;
  return r;
}
inline Lane LaneSqrt(Lane v) {
#if defined(EXO_MEAN_VALUE_AVX512)
  // Two ymm square roots: on this project's Zen 5 one zmm vsqrtpd takes three times a ymm one.
  typedef double Half __attribute__((vector_size(32)));
  const Half lo = (Half)_mm256_sqrt_pd((__m256d)__builtin_shufflevector(v, v, 0, 1, 2, 3));
  const Half hi = (Half)_mm256_sqrt_pd((__m256d)__builtin_shufflevector(v, v, 4, 5, 6, 7));
  return __builtin_shufflevector(lo, hi, 0, 1, 2, 3, 4, 5, 6, 7);
#elif defined(EXO_MEAN_VALUE_AVX2)
  return (Lane)_mm256_sqrt_pd((__m256d)v);
#else
  Lane r;
  for (int l = 0; l < kMeanValueWidth; ++l) r[l] = std::sqrt(v[l]);
  return r;
#endif
}
inline Lane LaneAbs(Lane v) { return v < 0.0 ? -v : v; }
template <class Mask>
inline bool AllLanes(Mask m) {
  bool all = true;
  for (int l = 0; l < kMeanValueWidth; ++l) all &= m[l] != 0;
  return all;
}
// Q̃ + T·P̃ and Q̃ of the multiplied-out arctangent (the block comment above), E = D².
inline void LaneAtanTerms(Lane T, Lane E, Lane& top, Lane& q) {
  const Lane E2 = E * E, E3 = E2 * E, E4 = E3 * E, E5 = E4 * E;
  const Lane p = (((-8.750608600031904122785e-1 * T - 1.615753718733365076637e1 * E) * T -
                   7.500855792314704667340e1 * E2) * T - 1.228866684490136173410e2 * E3) * T -
                 6.485021904942025371773e1 * E4;
  q = ((((T + 2.485846490142306297962e1 * E) * T + 1.650270098316988542046e2 * E2) * T +
        4.328810604912902668951e2 * E3) * T + 4.853903996359136964868e2 * E4) * T +
      1.945506571482613964425e2 * E5;
  top = q + T * p;
}
// k = θ/(2s) = num/den for an edge under a small angle (d > 0, s² = T ≤ kSmallT: θ ≤ 20.3°):
// k = G(T)/2, G(T) = asin(√T)/√T ≈ P(T)/Q(T), the [5/5] Padé approximant (relative error below
// 2.5e-17 there; Q has no zero there), P halved.
constexpr double kSmallT = 0.12;
inline void LaneEdgeSmall(Lane T, Lane& num, Lane& den) {
  num = ((((0.1446265365804407105129 * T - 7.392341981822235124116) * T + 65.78145829598267159353) * T -
          205.3052065741114372226) * T + 259.8318925993731749947) * T -
        114.2195730116381717856;
  den = ((((T - 26.42788982230899708646) * T + 181.0030928546742828564) * T - 486.4336398969147721082) * T +
         557.7369762026257405846) * T -
        228.4391460232763435713;
}
// Any edge: θ = atan2(s, d) through Atan2FirstQuadrant's and AtanRatio's reductions.
inline void LaneEdgeGeneral(Lane s, Lane d, Lane& num, Lane& den) {
  const Lane ad = LaneAbs(d);
  const auto swap = s > ad;
  const Lane n = swap ? ad : s, m = swap ? s : ad;
  const auto big = n > 0.66 * m;
  const Lane N = big ? n - m : n, D = big ? n + m : m;
  Lane top, q;
  LaneAtanTerms(N * N, D * D, top, q);
  // AtanRatio = c1 + r (c1 = π/4 when big), Atan2FirstQuadrant g = swap ? π/2 − (c1 + r) : c1 + r,
  // θ = d < 0 ? π − g : g: θ = A + σ·r.
  const Lane c1 = big ? Splat(0.25 * kPi) : Splat(0.0);
  const Lane g0 = swap ? 0.5 * kPi - c1 : c1;
  const Lane sg = swap ? Splat(-1.0) : Splat(1.0);
  const Lane A = d < 0.0 ? kPi - g0 : g0;
  const Lane sigma = d < 0.0 ? -sg : sg;
  const Lane rden = D * q;
  num = 0.5 * (A * rden + sigma * (N * top));
  den = rden * s;
}

// Returns the lanes computed (bit l for lane l of the kMeanValueWidth given); their weights,
// normalised, are W[kLaneSlots·r] (one Lane per refined point r, every kLaneSlots), with `out[l]`.
unsigned MeanValueLanesKernel(const MeanValueMesh& mesh, const Eigen::Vector3d* x, Lane* __restrict U,
                              Lane* __restrict W, MeanValuePoint* out) {
  const Points3d& P = *mesh.points;
  const std::size_t R = static_cast<std::size_t>(P.rows()), T = mesh.triangles.size();
  Lane X, Y, Z;
  for (int l = 0; l < kMeanValueWidth; ++l) {
    X[l] = x[l].x();
    Y[l] = x[l].y();
    Z[l] = x[l].z();
  }
  const double eps_vertex = kVertexEps * mesh.scale, eps_face = kFaceEps * mesh.scale;
  const double* p = P.data();
  auto bad = X != X;  // all false: the lanes left to MeanValueKernel
  for (std::size_t j = 0; j < R; ++j) {
    const Lane dx = p[3 * j] - X, dy = p[3 * j + 1] - Y, dz = p[3 * j + 2] - Z;
    const Lane d = LaneSqrt(dx * dx + dy * dy + dz * dz);
    bad |= d < eps_vertex;
    const Lane inv = 1.0 / d;
    U[4 * j] = dx * inv;
    U[4 * j + 1] = dy * inv;
    U[4 * j + 2] = dz * inv;
    U[4 * j + 3] = inv;
    W[kLaneSlots * j] = Splat(0.0);
  }
  // One triangle's contributions w_0, w_1, w_2, its complex factor of the winding number and its
  // near-the-plane lanes; the loop takes two triangles at a time (independent until they are
  // added up, in triangle order, so the pairs change no bit) for the processor to overlap.
  typedef decltype(X != X) Mask;
  struct Contribution {
    Lane w0, w1, w2, zr, zi;
    Mask near;
  };
  auto triangle = [&](std::size_t t) {
    const Eigen::Vector3i& v = mesh.triangles[t];
    const Lane* A = U + 4 * static_cast<std::size_t>(v[0]);
    const Lane* B = U + 4 * static_cast<std::size_t>(v[1]);
    const Lane* C = U + 4 * static_cast<std::size_t>(v[2]);
    const Lane ax = A[0], ay = A[1], az = A[2], bx = B[0], by = B[1], bz = B[2], cx = C[0], cy = C[1], cz = C[2];
    // c_0 = u_1 × u_2, c_1 = u_2 × u_0, c_2 = u_0 × u_1; det = u_0 · c_0.
    const Lane c0x = by * cz - bz * cy, c0y = bz * cx - bx * cz, c0z = bx * cy - by * cx;
    const Lane c1x = cy * az - cz * ay, c1y = cz * ax - cx * az, c1z = cx * ay - cy * ax;
    const Lane c2x = ay * bz - az * by, c2y = az * bx - ax * bz, c2z = ax * by - ay * bx;
    const Lane det = ax * c0x + ay * c0y + az * c0z;
    const Lane inv_ddd = A[3] * B[3] * C[3];
    Contribution r;
    r.near = ~(LaneAbs(det) * mesh.inv_double_area[t] >= eps_face * inv_ddd);
    const Lane d0 = bx * cx + by * cy + bz * cz, d1 = cx * ax + cy * ay + cz * az, d2 = ax * bx + ay * by + az * bz;
    const Lane t0 = c0x * c0x + c0y * c0y + c0z * c0z;
    const Lane t1 = c1x * c1x + c1y * c1y + c1z * c1z;
    const Lane t2 = c2x * c2x + c2y * c2y + c2z * c2z;
    const auto small0 = (d0 > 0.0) & (t0 <= kSmallT);
    const auto small1 = (d1 > 0.0) & (t1 <= kSmallT);
    const auto small2 = (d2 > 0.0) & (t2 <= kSmallT);
    Lane n0, n1, n2, e0, e1, e2;
    LaneEdgeSmall(t0, n0, e0);
    LaneEdgeSmall(t1, n1, e1);
    LaneEdgeSmall(t2, n2, e2);
    if (!AllLanes(small0 & small1 & small2)) {
      Lane g0, g1, g2, f0, f1, f2;
      LaneEdgeGeneral(LaneSqrt(t0), d0, g0, f0);
      LaneEdgeGeneral(LaneSqrt(t1), d1, g1, f1);
      LaneEdgeGeneral(LaneSqrt(t2), d2, g2, f2);
      n0 = small0 ? n0 : g0;
      e0 = small0 ? e0 : f0;
      n1 = small1 ? n1 : g1;
      e1 = small1 ? e1 : f1;
      n2 = small2 ? n2 : g2;
      e2 = small2 ? e2 : f2;
    }
    // One division: k_j / det = num_j / (den_j · det), q = 1/(den_0 den_1 den_2 det); m' = m / det.
    const Lane e01 = e0 * e1;
    const Lane q = 1.0 / (e01 * e2 * det);
    const Lane k0 = n0 * (e1 * e2 * q), k1 = n1 * (e0 * e2 * q), k2 = n2 * (e01 * q);
    const Lane mx = k0 * c0x + k1 * c1x + k2 * c2x, my = k0 * c0y + k1 * c1y + k2 * c2y,
               mz = k0 * c0z + k1 * c1z + k2 * c2z;
    r.w0 = (c0x * mx + c0y * my + c0z * mz) * A[3];
    r.w1 = (c1x * mx + c1y * my + c1z * mz) * B[3];
    r.w2 = (c2x * mx + c2y * my + c2z * mz) * C[3];
    r.zr = 1.0 + d0 + d1 + d2;
    r.zi = det;
    return r;
  };
  Lane sum = Splat(0.0), re = Splat(1.0), im = Splat(0.0), turns = Splat(0.0);
  auto add = [&](std::size_t t, const Contribution& r) {
    const Eigen::Vector3i& v = mesh.triangles[t];
    bad |= r.near;
    W[kLaneSlots * static_cast<std::size_t>(v[0])] += r.w0;
    W[kLaneSlots * static_cast<std::size_t>(v[1])] += r.w1;
    W[kLaneSlots * static_cast<std::size_t>(v[2])] += r.w2;
    sum += r.w0 + r.w1 + r.w2;
    // The winding number as in WindingAccumulator::Add, one product per lane.
    const Lane zr = r.zr, zi = r.zi;
    const Lane nr = re * zr - im * zi, ni = re * zi + im * zr;
    turns += ((zi > 0.0) & (im >= 0.0) & (ni < 0.0)) ? Splat(1.0) : Splat(0.0);
    turns -= ((zi < 0.0) & (im < 0.0) & (ni >= 0.0)) ? Splat(1.0) : Splat(0.0);
    const Lane m = LaneAbs(nr) > LaneAbs(ni) ? LaneAbs(nr) : LaneAbs(ni);
    const Lane f = m > 0x1p200 ? Splat(0x1p-200) : ((m < 0x1p-200) & (m > 0.0)) ? Splat(0x1p200) : Splat(1.0);
    re = nr * f;
    im = ni * f;
  };
  std::size_t t = 0;
  for (; t + 2 <= T; t += 2) {
    const Contribution r0 = triangle(t), r1 = triangle(t + 1);
    add(t, r0);
    add(t + 1, r1);
  }
  if (t < T) add(t, triangle(t));
  // Normalise; a lane whose sum vanished, or with a weight that is no number, is not finite.
  const Lane inv = 1.0 / sum;
  auto finite = (sum == sum) & (LaneAbs(sum) < std::numeric_limits<double>::infinity()) & (sum != 0.0);
  for (std::size_t j = 0; j < R; ++j) {
    const Lane w = W[kLaneSlots * j] * inv;
    finite &= LaneAbs(w) < std::numeric_limits<double>::infinity();  // false for NaN too
    W[kLaneSlots * j] = w;
  }
  unsigned done = 0;
  for (int l = 0; l < kMeanValueWidth; ++l) {
    if (bad[l]) continue;
    done |= 1u << l;
    out[l] = MeanValuePoint{};
    out[l].winding = turns[l] + std::atan2(im[l], re[l]) / (2.0 * kPi);
    if (!finite[l]) {
      out[l].finite = false;
      for (std::size_t j = 0; j < R; ++j) W[kLaneSlots * j][l] = 0.0;
    }
  }
  return done;
}

// All kMeanValueLanes points: kLaneSlots passes of kMeanValueWidth lanes. U: #R × 4 Lanes,
// W: #R × kMeanValueLanes doubles, both aligned to a Lane.
unsigned MeanValueLanesAll(const MeanValueMesh& mesh, const Eigen::Vector3d* x, double* U, double* W,
                           MeanValuePoint* out) {
  unsigned done = 0;
  for (std::size_t h = 0; h < kLaneSlots; ++h)
    done |= MeanValueLanesKernel(mesh, x + h * kMeanValueWidth, reinterpret_cast<Lane*>(U),
                                 reinterpret_cast<Lane*>(W + h * kMeanValueWidth), out + h * kMeanValueWidth)
            << (h * kMeanValueWidth);
  return done;
}

// w = b·S for the kMeanValueLanes lanes: w[8k + l] = Σ_n S(rows[n], k) · b[8·rows[n] + l] over the
// column's entries in increasing row order (the order of the scalar b·S of BindCage before).
void ComposeLanesKernel(std::size_t C, const std::int32_t* col_offsets, const std::int32_t* rows, const double* values,
                        const double* b, double* w) {
  const Lane* __restrict bl = reinterpret_cast<const Lane*>(b);
  Lane* __restrict wl = reinterpret_cast<Lane*>(w);
  for (std::size_t k = 0; k < C; ++k)
    for (std::size_t h = 0; h < kLaneSlots; ++h) {
      Lane acc = Splat(0.0);
      for (std::int32_t n = col_offsets[k]; n < col_offsets[k + 1]; ++n)
        acc += values[n] * bl[kLaneSlots * static_cast<std::size_t>(rows[n]) + h];
      wl[kLaneSlots * k + h] = acc;
    }
}
