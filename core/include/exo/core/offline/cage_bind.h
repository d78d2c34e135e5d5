// exo/core/offline/cage_bind.h — binding points to a Catmull-Clark cage (MacCracken & Joy 1996)
// through 3D mean value coordinates (Ju, Schaefer & Warren 2005, "Mean value coordinates for
// closed triangular meshes").
//
//   cage (coarse, any genus, creases and corners)
//     → RefineCage: OpenSubdiv Far, Catmull-Clark, uniform refinement to `level`; the stencil
//       matrix S (#R by #C) gives the refined points Q = S·P, and the refined quads are split
//       into triangles;
//     → MeanValueCoordinates: per bound point x, weights b (1 by #R) with x = Σ_r b_r Q_r;
//     → BindCage: W = B·S (#B by #C), the runtime table of exo/core/cage.h.
//
// Only cage_refine.cpp sees OpenSubdiv; this header has none of it.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "exo/core/cage.h"
#include "exo/core/mesh.h"
#include "exo/core/parallel.h"

namespace exo::core {

/// #N by 3 double points, row-major.
using Points3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// A closed polygon cage with sharpness tags (OpenSubdiv's: 0 smooth, ≥ 10 infinitely sharp).
struct Cage {
  Mesh mesh;          ///< positions #C by 3 (world) and polygon faces; normals ignored
  std::string name;   ///< names the cage in errors (its file)
  struct Crease {
    std::int32_t a = 0, b = 0;  ///< the edge's end points (cage vertex indices from 0)
    float sharpness = 0.0f;
  };
  struct Corner {
    std::int32_t vertex = 0;
    float sharpness = 0.0f;
  };
  std::vector<Crease> creases;
  std::vector<Corner> corners;

  /// Checks that a cage can be bound with mean value coordinates: at least 4 vertices, every face
  /// with ≥ 3 distinct vertices and non-zero area, every vertex used, every edge shared by exactly
  /// two faces with opposite directions (closed, manifold, consistently oriented), every vertex's
  /// faces one fan (manifold vertices), creases on edges, corners on vertices, finite sharpness ≥ 0.
  /// Open cages are rejected: mean value coordinates are only defined for closed surfaces.
  /// False, with a reason naming the face, edge or vertex (from 0), when it cannot. RefineCage
  /// checks it and throws InputError "name: reason".
  bool IsValid(std::string* error) const;
};

/// The refined cage: topology, rest points and the stencils from the coarse points.
struct RefinedCage {
  int level = 0;
  std::int32_t coarse_count = 0;                ///< #C
  Points3d coarse_points;                       ///< #C by 3: P, the rest coarse cage points (world)
  Points3d points;                              ///< #R by 3: Q = S·P at rest (world)
  std::vector<std::int32_t> face_offsets{0};    ///< #RF+1: the refined polygons (quads for level ≥ 1)
  std::vector<std::int32_t> face_vertices;
  std::vector<Eigen::Vector3i> triangles;       ///< #T: the refined polygons split into triangles
  /// S as CSR: refined point r = Σ_{n in [offsets[r], offsets[r+1])} weights[n] · P[indices[n]].
  std::vector<std::int32_t> stencil_offsets;
  std::vector<std::int32_t> stencil_indices;
  std::vector<double> stencil_weights;

  std::int32_t point_count() const { return static_cast<std::int32_t>(points.rows()); }
  /// Q' = S·P' for any coarse points (#C by 3 → #R by 3).
  Points3d Refine(const Points3d& coarse) const;
};

/// Refines a cage (Cage::IsValid first; this checks it and throws). level ≥ 0 (0: the cage itself, S = I).
/// @throws InputError naming cage.name when OpenSubdiv rejects the topology.
RefinedCage RefineCage(const Cage& cage, int level);

/// Where a point was found by MeanValueCoordinates.
struct MeanValuePoint {
  bool on_surface = false;  ///< on a vertex or a triangle (within eps): weights are the surface value
  bool finite = true;       ///< false only when the sum of weights vanished (weights are then 0)
  double winding = 0.0;     ///< generalised winding number Σ Ω_t / 4π (±1 inside, 0 outside)
};

/// A triangle mesh prepared for MeanValueCoordinates: its edges, shared by the two triangles on
/// each side, so each angle at x is computed once. Built once, read by any number of threads.
struct MeanValueMesh {
  const Points3d* points = nullptr;          ///< #R by 3 (not owned; must outlive this)
  std::vector<Eigen::Vector3i> triangles;    ///< #T oriented triangles (either orientation, consistent)
  std::vector<Eigen::Vector2i> edges;        ///< #E end points, smaller index first
  std::vector<Eigen::Vector3i> tri_edges;    ///< #T: edge opposite corner 0, 1, 2 of each triangle
  std::vector<double> inv_double_area;       ///< #T: 1 / (2·area), 0 for a degenerate triangle
  double scale = 1.0;                        ///< bounding box diagonal (sets the eps of "on the surface")
};
MeanValueMesh MakeMeanValueMesh(const Points3d& points, std::span<const Eigen::Vector3i> triangles);

/// Per-thread scratch of MeanValueCoordinates (sized on first use).
struct MeanValueScratch {
  struct Vertex {
    double ux, uy, uz, inv_d;  // unit vector from x to the point, 1 / distance
  };
  struct Edge {
    double theta, sin_theta, cos_theta, nx, ny, nz;  // angle at x, unit normal of (x, a, b)
  };
  std::vector<Vertex> vertices;  // #R, one cache line each with the fields a triangle reads together
  std::vector<double> e_theta, e_sin, e_cross_x, e_cross_y, e_cross_z, e_dot;  // #E: the Edge fields
  std::size_t bytes() const;
};

/// 3D mean value coordinates of x with respect to the closed triangle mesh (Ju, Schaefer &
/// Warren 2005), per triangle, in double. For a triangle with unit vectors u_i = (p_i − x)/d_i,
/// θ_i the angle at x of the edge opposite corner i and n_i the unit normal of (x, edge):
///   m = ½ Σ_i θ_i n_i (the triangle's mean vector, §3.2),  μ_i = (n_i·m)/(n_i·u_i),  w_{p_i} += μ_i / d_i,
/// then weights = w / Σ w. The robust cases of their Figure 4: a point within eps of a vertex gets
/// that vertex's weight 1; within eps of a triangle, the barycentric coordinates of its closest
/// point there (the exact surface value); a triangle whose plane holds x outside it is skipped.
/// eps = 1e-6 × the mesh's bounding box diagonal for triangles (float points on the surface snap
/// to it), 1e-12 × for vertices; "in the plane" is plane distance < 1e-8 × distance to the
/// triangle. The mean vector form is the paper's Figure 4 algebra without its √(1 − c_i²) step,
/// whose cancellation costs ~1e-16/δ² relative accuracy at distance δ from a face
/// (MeanValueCoordinatesReference keeps that step, and is compared with this away from the
/// faces). The angles come from one arctangent per edge, shared by its two triangles. With
/// `winding`, the generalised winding number Σ Ω_t / 4π comes with it (Van Oosterom & Strackee
/// solid angles, tan(Ω/2) = det / (1 + Σ u_i·u_j), summed as the turning of a complex product).
/// @param[out] weights #R weights, Σ = 1 (or all 0 when !finite)
MeanValuePoint MeanValueCoordinates(const MeanValueMesh& mesh, const Eigen::Vector3d& x, std::span<double> weights,
                                    MeanValueScratch& scratch, bool winding = true);

/// How many points MeanValueCoordinatesLanes computes at once.
inline constexpr int kMeanValueLanes = 8;

/// Per-thread scratch of MeanValueCoordinatesLanes (sized on first use).
struct MeanValueLanesScratch {
  std::vector<double> vertices, weight_storage;
  /// The last call's weights: lane l's weight of refined point r at weights[kMeanValueLanes·r + l]
  /// (#R × 8, 64-byte aligned, in weight_storage). Writable: BindCage puts the lanes that
  /// MeanValueCoordinates computed there.
  double* weights = nullptr;
  std::size_t bytes() const;
};

/// Which build of MeanValueCoordinatesLanes and ComposeLanes runs: the widest the CPU dispatch
/// allows (exo/core/cpu.h: AVX-512 when CpuHasAvx512(), AVX2 when CpuHasAvx2Fma(), else the
/// portable one), or one named, for the tests that compare the builds (a build the dispatch does
/// not allow runs the widest it does). All give the same bits.
enum class MeanValueBuild { kDispatch, kPortable, kAvx2, kAvx512 };

/// MeanValueCoordinates of eight points at once, one per lane (8 doubles in zmm registers in the
/// AVX-512 build; twice 4 lanes in the AVX2 build, or in SSE2 pairs in the portable build): each
/// triangle is read once for the lanes and evaluates its own three edges. The same formulas as
/// MeanValueCoordinates (to rounding: ~1e-15 of the weights' size apart) for points off the
/// surface; a point within 1e-12 × scale of a cage vertex, or nearer than 1e-6 × scale to the
/// plane of some triangle (where MeanValueCoordinates snaps to the surface or skips a triangle),
/// is not computed here: its lane's bit is 0 in the result and the caller runs
/// MeanValueCoordinates for it. Computed lanes have on_surface false and, like
/// MeanValueCoordinates, zero weights when !finite.
/// @return the lanes computed (bit l: lane l, x[l], out[l], scratch.weights)
unsigned MeanValueCoordinatesLanes(const MeanValueMesh& mesh, const Eigen::Vector3d x[kMeanValueLanes],
                                   MeanValueLanesScratch& scratch, MeanValuePoint out[kMeanValueLanes],
                                   MeanValueBuild build = MeanValueBuild::kDispatch);

/// w = b·S for eight lanes at once: w[8k + l] = Σ_n values[n] · b[8·rows[n] + l] for n in
/// [col_offsets[k], col_offsets[k+1]), in that order (S by columns, rows increasing).
/// b: #R × 8, w: #C × 8, both 64-byte aligned.
void ComposeLanes(std::size_t C, const std::int32_t* col_offsets, const std::int32_t* rows, const double* values,
                  const double* b, double* w, MeanValueBuild build = MeanValueBuild::kDispatch);

/// The same coordinates computed the textbook way, Figure 4 of the paper line by line
/// (θ_i = 2 asin(l_i/2), h = Σθ_i/2, c_i = 2 sin h sin(h − θ_i)/(sin θ_{i+1} sin θ_{i−1}) − 1,
/// s_i = sign(det[u_1 u_2 u_3]) √(1 − c_i²), w_i = (θ_i − c_{i+1}θ_{i−1} − c_{i−1}θ_{i+1})/(d_i sin θ_{i+1} s_{i−1});
/// on the triangle when π − h < eps; skipped when |s_i| ≤ eps), with std::asin and std::sin:
/// the reference the fast path is tested against (accurate away from the faces).
MeanValuePoint MeanValueCoordinatesReference(const Points3d& points, std::span<const Eigen::Vector3i> triangles,
                                             const Eigen::Vector3d& x, std::span<double> weights);

/// Distance from x to the triangle mesh (closest point on any triangle).
double DistanceToTriangles(const Points3d& points, std::span<const Eigen::Vector3i> triangles,
                           const Eigen::Vector3d& x);

/// What happens to bound points outside the cage (|winding| < 1/2).
enum class CageOutside {
  kKeep,     ///< unchanged (zero row)
  kAll,      ///< mean value coordinates extended outside (defined, but less well behaved: not
             ///< positive, not bounded by the cage, large far away)
  kFalloff,  ///< the extended displacement scaled by φ(d/falloff), φ(t) = (1 − t)²(1 + 2t) on [0, 1],
             ///< 0 beyond; d = distance to the refined cage. φ(0) = 1 keeps the map continuous.
};

struct CageBindOptions {
  CageOutside outside = CageOutside::kKeep;
  double falloff = 0.0;  ///< kFalloff: the distance where the effect reaches 0 (> 0)
  /// Relative pruning threshold: weights with |w| < prune·max|w| of their row are dropped and the
  /// rest renormalised to Σ = 1 (translations stay exact). The change of a point is bounded by
  /// ‖w' − w‖₁ · max_k ‖D_k − t‖ for every translation t (D = cage displacements); the largest
  /// ‖w' − w‖₁ is reported. 0: no pruning.
  double prune = 0.0;
  /// Storage: CSR when nonzeros ≤ csr_fill · #B·#C (1: always CSR, 0: dense unless all zero).
  /// `exo bench --filter cage` measured the dense kernel (4 rows per vector) about 3× faster per
  /// stored weight than CSR, and CSR costs 8 bytes per weight against 4: CSR pays below ~30% fill.
  double csr_fill = 0.25;
  /// Error budget of the compressed layout, relative to the cage's size (the refined cage's
  /// bounding box diagonal L): every row's weights w' differ from the exact ones w by
  /// ‖w' − w‖₁ ≤ tolerance, and w' keeps w's affine moments (Σ w'_k = Σ w_k, Σ w'_k P_k = Σ w_k P_k),
  /// so a point moves at most ‖w' − w‖₁ · max_k ‖D_k − a(P_k)‖ away from the exact table's result,
  /// for every affine map a (D the cage displacements): within tolerance × L while the cage's
  /// points stay within L of some affine image of the rest cage. Per region of
  /// CageTable::kRegionRows rows the bind keeps the rank that meets the budget with the fewest
  /// floats, or the exact rows when they are fewer. The ranks come from the leading eigenvectors
  /// of the region's WpᵀWp (Wp: the rows beyond their affine moments), found by subspace
  /// iteration on a block of 48 (96, … when a region needs more; the full eigen-decomposition
  /// once the block would reach #C / 2). 0: the exact table (dense or CSR).
  double tolerance = 1e-4;
  /// Compressed regions whose points reproduce affine maps (every point inside) may take the
  /// int16 encoding (exo/core/cage.h): 16-bit V and U with a float scale per rank, α derived from
  /// the rest point, U fitted to the rounded V, the rank raised (up to 12 more) until the rows as
  /// stored are within `tolerance`; false: the float encoding only.
  bool int16 = true;
  /// Called now and then with (points done, total) from any thread (serialised).
  std::function<void(std::size_t, std::size_t)> progress;

  bool IsValid(std::string* error) const;
};

/// What the bind did (`exo deform --report`).
struct CageBindSummary {
  std::size_t points = 0, inside = 0, on_surface = 0, outside = 0, outside_moved = 0, degenerate = 0;
  std::int32_t coarse_points = 0, refined_points = 0, triangles = 0;
  double mvc_seconds = 0.0;
  std::size_t table_bytes = 0, scratch_bytes = 0;
  std::size_t nonzeros = 0;
  bool dense = true;
  double prune_l1_max = 0.0;  ///< max over points of ‖w' − w‖₁ (0 without pruning)
  // The compressed layout (tolerance > 0).
  bool compressed = false;
  double cage_size = 0.0;              ///< L, the refined cage's bounding box diagonal
  double tolerance = 0.0;              ///< the options' tolerance (relative to L)
  double weight_error_l1_max = 0.0;    ///< max over points of ‖w' − w‖₁ of the stored weights (≤ tolerance)
  std::size_t regions = 0, regions_low_rank = 0;
  /// Regions whose rank search went beyond the subspace iteration's blocks (48, then 96 … while
  /// below #C / 2 vectors) and used the full eigen-decomposition.
  std::size_t regions_full_eigen = 0;
  /// Low-rank regions stored in the int16 encoding (exo/core/cage.h: 16-bit V and U with a scale
  /// per rank, α derived from the rest point), chosen where it meets the budget.
  std::size_t regions_quantized = 0;
  double mean_rank = 0.0;              ///< over the low-rank regions
};

/// Binds rest points to a refined cage: W = B·S, one row per point.
/// @param[in] points #B by 3 rest positions (world)
CageTable BindCage(const RefinedCage& refined, std::span<const Vec3f> points, const CageBindOptions& options,
                   TaskRunner& runner, CageBindSummary* summary = nullptr);

}  // namespace exo::core
