// Geodesic distances through CGAL. This is the one translation unit that includes CGAL's
// Surface_mesh, Heat_method_3 and Surface_mesh_shortest_path (slow to compile: keep it alone), and
// CHOLMOD (Eigen's CholmodSupport), the heat method's sparse Cholesky factorisations.
#ifndef CGAL_EIGEN3_ENABLED
#define CGAL_EIGEN3_ENABLED 1
#endif
#include "exo/core/offline/geodesic_distances.h"

#include <dlfcn.h>
#include <sys/mman.h>
#include <xmmintrin.h>

#include <Eigen/CholmodSupport>

#include <CGAL/Eigen_solver_traits.h>
#include <CGAL/Eigen_sparse_matrix.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Heat_method_3/Surface_mesh_geodesic_distances_3.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_shortest_path.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <list>
#include <memory>
#include <mutex>
#include <numeric>
#include <string>
#include <thread>
#include <unordered_map>

#include "exo/core/offline/error.h"
#include "exo/core/parallel.h"

namespace exo::core {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using VertexIndex = SurfaceMesh::Vertex_index;

std::int32_t Find(std::vector<std::int32_t>& parent, std::int32_t a) {
  while (parent[a] != a) a = parent[a] = parent[parent[a]];
  return a;
}

// The heat method with CHOLMOD's supernodal Cholesky (both of its matrices, M + tL and L + 1e-8·I,
// are symmetric positive definite) instead of CGAL's default, Eigen's SimplicialLDLT: the
// supernodal factorisation runs dense BLAS kernels on the supernodes and is many times faster on
// large meshes.
using EigenCholmod = CGAL::Eigen_solver_traits<Eigen::CholmodSupernodalLLT<CGAL::Eigen_sparse_matrix<double>::EigenType>>;

// What one heat method's construction shares between its two factorisations: M + tL and L + 1e-8·I
// have the same pattern (M is diagonal, L has every diagonal entry), so the fill-reducing ordering
// and the supernodal symbolic analysis — CHOLMOD's default tries AMD and METIS and keeps the
// better, the larger part of a factorisation's time on a big mesh — are done once, for the first
// matrix, and copied for the second. The analysis depends on the pattern alone, so the factors
// are those of two separate analyses, bit for bit.
struct SharedAnalysis {
  cholmod_common common{};
  cholmod_factor* symbolic = nullptr;     // the first matrix's analysis, not factorised
  std::vector<int> outer, inner;          // its pattern (lower triangle's view: the whole matrix)
  // Two threads: the first matrix's numeric factorisation runs on a thread of its own while CGAL
  // goes on to the second matrix, whose factorisation (on the calling thread) then waits for it.
  bool parallel = false;
  class HeatSolver* pending = nullptr;    // the first matrix's solver while its thread runs
  SharedAnalysis() { cholmod_start(&common); }
  ~SharedAnalysis() {
    if (symbolic) cholmod_free_factor(&symbolic, &common);
    cholmod_finish(&common);
  }
  SharedAnalysis(const SharedAnalysis&) = delete;
  SharedAnalysis& operator=(const SharedAnalysis&) = delete;
};
thread_local SharedAnalysis* t_shared_analysis = nullptr;  // set while a heat method is built
std::atomic<detail::HeatSolverPath> g_heat_path{detail::HeatSolverPath::kSharedAnalysis};

// OpenMP inside CHOLMOD (its supernodal factorisation zeroes and copies large supernodes with up
// to 4 threads, CHOLMOD_OMP_NUM_THREADS, whatever the machine) runs serially while a heat method
// is built: on a shared or small machine the extra threads spin in their barriers for little
// gain (the BLAS does the arithmetic). omp_set_max_active_levels(0) makes every parallel region
// inactive (one thread); the previous level is restored after. Looked up at run time: libgomp is
// CHOLMOD's dependency, not the project's.
class SerialOpenMp {
 public:
  SerialOpenMp() {
    get_ = reinterpret_cast<int (*)()>(dlsym(RTLD_DEFAULT, "omp_get_max_active_levels"));
    set_ = reinterpret_cast<void (*)(int)>(dlsym(RTLD_DEFAULT, "omp_set_max_active_levels"));
    if (get_ && set_) {
      saved_ = get_();
      set_(0);
    }
  }
  ~SerialOpenMp() {
    if (get_ && set_) set_(saved_);
  }
  SerialOpenMp(const SerialOpenMp&) = delete;
  SerialOpenMp& operator=(const SerialOpenMp&) = delete;

 private:
  int (*get_)() = nullptr;
  void (*set_)(int) = nullptr;
  int saved_ = 0;
};

// CHOLMOD's large blocks on transparent huge pages. A million-vertex factor is about 600 MB
// (CHOLMOD zeroes it supernode by supernode as it factorises): on 4 KB pages that is 150,000 page
// faults a factor, each a trap into the kernel. SuiteSparse takes its allocator from
// SuiteSparse_config (set once, here, before main: the header asks for it to be set before
// threads start); blocks of 4 MB and more are mapped by themselves, 2 MB aligned, with
// madvise(MADV_HUGEPAGE) — which takes effect where /sys/kernel/mm/transparent_hugepage/enabled
// is `madvise` or `always` and is harmless elsewhere — and smaller ones stay with malloc. Where
// the memory lies changes no arithmetic. Blocks from before (or from anyone else) are told apart
// by a registry of the mapped ones, so free() always reaches the allocator that made the block.
namespace huge_blocks {
constexpr std::size_t kPage = std::size_t{2} << 20;
constexpr std::size_t kMin = std::size_t{4} << 20;

struct Registry {
  std::mutex mutex;
  std::unordered_map<void*, std::size_t> length;  // mapped blocks: start → mapped length
};
Registry& TheRegistry() {
  static Registry* r = new Registry;  // never destroyed: blocks may be freed during exit
  return *r;
}
void* Map(std::size_t bytes) {
  const std::size_t len = (bytes + kPage - 1) & ~(kPage - 1);
  void* raw = mmap(nullptr, len + kPage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) return nullptr;
  const auto a = reinterpret_cast<std::uintptr_t>(raw);
  const std::uintptr_t start = (a + kPage - 1) & ~(kPage - 1), end = start + len, raw_end = a + len + kPage;
  if (start > a) munmap(raw, start - a);
  if (raw_end > end) munmap(reinterpret_cast<void*>(end), raw_end - end);
  void* p = reinterpret_cast<void*>(start);
  madvise(p, len, MADV_HUGEPAGE);
  Registry& r = TheRegistry();
  std::lock_guard lock(r.mutex);
  r.length[p] = len;
  return p;
}
// The mapped length of a block of ours, 0 for any other pointer (malloc's are never 2 MB aligned
// but by chance: the registry decides).
std::size_t Length(void* p) {
  if (!p || (reinterpret_cast<std::uintptr_t>(p) & (kPage - 1)) != 0) return 0;
  Registry& r = TheRegistry();
  std::lock_guard lock(r.mutex);
  const auto it = r.length.find(p);
  return it == r.length.end() ? 0 : it->second;
}
void Unmap(void* p, std::size_t len) {
  {
    Registry& r = TheRegistry();
    std::lock_guard lock(r.mutex);
    r.length.erase(p);
  }
  munmap(p, len);
}
void* Malloc(std::size_t n) { return n >= kMin ? Map(n) : std::malloc(n); }
void* Calloc(std::size_t count, std::size_t size) {
  if (size != 0 && count > std::numeric_limits<std::size_t>::max() / size) return nullptr;
  return count * size >= kMin ? Map(count * size) : std::calloc(count, size);  // mappings come zeroed
}
void Free(void* p) {
  if (const std::size_t len = Length(p)) Unmap(p, len);
  else std::free(p);
}
void* Realloc(void* p, std::size_t n) {
  const std::size_t len = Length(p);
  if (len == 0) return p || n < kMin ? std::realloc(p, n) : Map(n);
  if (n <= len) return p;  // shrinks in place
  void* q = Map(n);
  if (!q) return nullptr;
  std::memcpy(q, p, len);
  Unmap(p, len);
  return q;
}
const bool kInstalled = [] {
  SuiteSparse_config.malloc_func = Malloc;
  SuiteSparse_config.calloc_func = Calloc;
  SuiteSparse_config.realloc_func = Realloc;
  SuiteSparse_config.free_func = Free;
  return true;
}();
}  // namespace huge_blocks

// The heat method's matrices, as CGAL::Eigen_sparse_matrix<double> builds them but without its
// triplet list (16 bytes an add_coef call, 15 calls a face for the Laplacian, the list doubled as it
// grows, then sorted through a transposed copy: on a million vertices about 2 GB of memory touched
// and freed, and the page faults with it). Entries accumulate in place — the diagonal in its own
// array, up to kSlots off-diagonal rows a column inline, more in an overflow map — and
// assemble_matrix() writes the compressed columns, rows in order. Every entry is its first value
// plus the later ones in call order, as setFromTriplets sums duplicates: the same matrix, bit for
// bit. Single columns (the source delta, the divergence) are dense: the solver reads them so.
class HeatMatrix {
 public:
  using NT = double;
  using EigenType = Eigen::SparseMatrix<double>;

  HeatMatrix() = default;
  HeatMatrix(int rows, int columns) : rows_(rows), cols_(columns) { Reset(); }
  HeatMatrix(std::size_t rows, std::size_t columns) : HeatMatrix(static_cast<int>(rows), static_cast<int>(columns)) {}
  explicit HeatMatrix(int dimension) : HeatMatrix(dimension, dimension) {}
  explicit HeatMatrix(EigenType m)
      : rows_(static_cast<int>(m.rows())), cols_(static_cast<int>(m.cols())), built_(true), matrix_(std::move(m)) {
    matrix_.makeCompressed();
  }

  void swap(HeatMatrix& o) noexcept {
    std::swap(rows_, o.rows_);
    std::swap(cols_, o.cols_);
    std::swap(built_, o.built_);
    matrix_.swap(o.matrix_);
    dense_.swap(o.dense_);
    touched_.swap(o.touched_);
    diag_.swap(o.diag_);
    diag_set_.swap(o.diag_set_);
    count_.swap(o.count_);
    slot_row_.swap(o.slot_row_);
    slot_value_.swap(o.slot_value_);
    overflow_.swap(o.overflow_);
    overflow_entries_.swap(o.overflow_entries_);
  }

  int row_dimension() const { return rows_; }
  int column_dimension() const { return cols_; }
  bool dense_column() const { return cols_ == 1 && !built_; }
  // The single column's values (dense_column()): entries never set are +0.
  const Eigen::VectorXd& dense() const { return dense_; }

  void add_coef(std::size_t i_, std::size_t j_, double v) {
    const auto i = static_cast<std::int32_t>(i_), j = static_cast<std::int32_t>(j_);
    if (built_) {
      matrix_.coeffRef(i, j) += v;
    } else if (cols_ == 1) {
      Accumulate(dense_[i], touched_[i], v);
    } else if (i == j) {
      Accumulate(diag_[i], diag_set_[i], v);
    } else {
      *Slot(i, j, true) += v;
    }
  }
  // new_coef: a new entry (CGAL keeps it as a triplet, so a second one adds); else the entry is
  // replaced.
  void set_coef(std::size_t i_, std::size_t j_, double v, bool new_coef = false) {
    const auto i = static_cast<std::int32_t>(i_), j = static_cast<std::int32_t>(j_);
    if (new_coef && !built_) {
      add_coef(i_, j_, v);
    } else if (cols_ == 1 && !built_) {
      dense_[i] = v;
      touched_[i] = 1;
    } else {
      assemble_matrix();
      matrix_.coeffRef(i, j) = v;
    }
  }
  void assemble_matrix() const {
    if (built_) return;
    const_cast<HeatMatrix*>(this)->Assemble();
  }
  const EigenType& eigen_object() const {
    assemble_matrix();
    matrix_.makeCompressed();
    return matrix_;
  }

  friend HeatMatrix operator*(const double& c, const HeatMatrix& m) { return HeatMatrix(EigenType(c * m.eigen_object())); }
  friend HeatMatrix operator+(const HeatMatrix& a, const HeatMatrix& b) {
    return HeatMatrix(EigenType(a.eigen_object() + b.eigen_object()));
  }

 private:
  static constexpr int kSlots = 8;
  static void Accumulate(double& value, char& set, double v) {
    value = set ? value + v : v;  // the first value as it is (−0 stays −0), then sums in order
    set = 1;
  }
  void Reset() {
    if (cols_ == 1) {
      dense_ = Eigen::VectorXd::Zero(rows_);
      touched_.assign(static_cast<std::size_t>(rows_), 0);
    } else {
      diag_.assign(static_cast<std::size_t>(cols_), 0.0);
      diag_set_.assign(static_cast<std::size_t>(cols_), 0);
      count_.assign(static_cast<std::size_t>(cols_), 0);  // the slots come with the first off-diagonal entry
    }
  }
  // The off-diagonal entry (i, j); `create`: a new one gets its first value through the return
  // (it is set to −0, and −0 + v is v for every v, −0 included).
  double* Slot(std::int32_t i, std::int32_t j, bool create) {
    if (slot_row_.empty()) {
      slot_row_.resize(static_cast<std::size_t>(cols_) * kSlots);
      slot_value_.resize(static_cast<std::size_t>(cols_) * kSlots);
    }
    const std::size_t base = static_cast<std::size_t>(j) * kSlots;
    const int n = count_[static_cast<std::size_t>(j)];
    for (int k = 0; k < n; ++k)
      if (slot_row_[base + k] == i) return &slot_value_[base + k];
    if (n < kSlots) {
      if (!create) return nullptr;
      slot_row_[base + n] = i;
      slot_value_[base + n] = -0.0;
      count_[static_cast<std::size_t>(j)] = static_cast<std::uint8_t>(n + 1);
      return &slot_value_[base + n];
    }
    const std::uint64_t key = static_cast<std::uint64_t>(static_cast<std::uint32_t>(j)) << 32 | static_cast<std::uint32_t>(i);
    auto [it, fresh] = overflow_.try_emplace(key, overflow_entries_.size());
    if (fresh) overflow_entries_.push_back({i, j, -0.0});
    return &overflow_entries_[it->second].value;
  }
  void Assemble() {
    built_ = true;
    matrix_ = EigenType(rows_, cols_);
    if (cols_ == 1) {
      std::vector<Eigen::Triplet<double, int>> t;
      for (int i = 0; i < rows_; ++i)
        if (touched_[static_cast<std::size_t>(i)]) t.emplace_back(i, 0, dense_[i]);
      matrix_.setFromTriplets(t.begin(), t.end());
      dense_ = {};
      touched_ = {};
      return;
    }
    std::vector<int> extra(static_cast<std::size_t>(cols_) + 1, 0);
    for (const auto& e : overflow_entries_) ++extra[static_cast<std::size_t>(e.col) + 1];
    std::vector<int> outer(static_cast<std::size_t>(cols_) + 1, 0);
    for (int j = 0; j < cols_; ++j)
      outer[j + 1] = outer[j] + diag_set_[j] + count_[j] + extra[j + 1];
    for (int j = 0; j < cols_; ++j) extra[j + 1] += extra[j];  // overflow entries by column
    std::vector<std::size_t> order(overflow_entries_.size());
    {
      std::vector<int> fill(extra.begin(), extra.end() - 1);
      for (std::size_t k = 0; k < overflow_entries_.size(); ++k) order[fill[overflow_entries_[k].col]++] = k;
    }
    const int nnz = outer[cols_];
    matrix_.resizeNonZeros(nnz);
    int* outer_ptr = matrix_.outerIndexPtr();
    int* inner = matrix_.innerIndexPtr();
    double* value = matrix_.valuePtr();
    for (int j = 0; j <= cols_; ++j) outer_ptr[j] = outer[j];
    for (int j = 0; j < cols_; ++j) {
      int at = outer[j];
      const std::size_t base = static_cast<std::size_t>(j) * kSlots;
      auto put = [&](int row, double v) {  // insertion into the column's sorted rows
        int k = at++;
        while (k > outer[j] && inner[k - 1] > row) {
          inner[k] = inner[k - 1];
          value[k] = value[k - 1];
          --k;
        }
        inner[k] = row;
        value[k] = v;
      };
      if (diag_set_[j]) put(j, diag_[j]);
      for (int k = 0; k < count_[j]; ++k) put(slot_row_[base + k], slot_value_[base + k]);
      for (int k = extra[j]; k < extra[j + 1]; ++k) put(overflow_entries_[order[k]].row, overflow_entries_[order[k]].value);
    }
    diag_ = {};
    diag_set_ = {};
    count_ = {};
    slot_row_ = {};
    slot_value_ = {};
    overflow_ = {};
    overflow_entries_ = {};
  }

  struct Entry {
    std::int32_t row, col;
    double value;
  };
  int rows_ = 0, cols_ = 0;
  mutable bool built_ = false;
  mutable EigenType matrix_;
  Eigen::VectorXd dense_;
  std::vector<char> touched_;
  std::vector<double> diag_;
  std::vector<char> diag_set_;
  std::vector<std::uint8_t> count_;
  std::vector<std::int32_t> slot_row_;
  std::vector<double> slot_value_;
  std::unordered_map<std::uint64_t, std::size_t> overflow_;
  std::vector<Entry> overflow_entries_;
};

// CGAL's SparseLinearAlgebraWithFactorTraits_d over CHOLMOD's supernodal LLᵀ, as EigenCholmod
// (Eigen's CholmodSupernodalLLT: the lower triangle, final_asis, no shift) computes it, but with
// the symbolic analysis shared through t_shared_analysis.
class HeatSolver {
 public:
  using NT = double;
  using Matrix = HeatMatrix;
  using Vector = CGAL::Eigen_vector<double>;
  using Index = Eigen::Index;

  HeatSolver() {
    cholmod_start(&common_);
    common_.final_asis = 1;
    common_.supernodal = CHOLMOD_SUPERNODAL;
  }
  ~HeatSolver() {
    Finish();
    if (factor_) cholmod_free_factor(&factor_, &common_);
    cholmod_finish(&common_);
  }
  HeatSolver(const HeatSolver&) = delete;
  HeatSolver& operator=(const HeatSolver&) = delete;

  bool factor(const Matrix& a, NT& d) {
    d = 1;
    Finish();
    if (factor_) cholmod_free_factor(&factor_, &common_);
    const auto& m = a.eigen_object();
    cholmod_sparse view = Eigen::viewAsCholmod(m.selfadjointView<Eigen::Lower>());
    SharedAnalysis* shared = t_shared_analysis;
    const bool compressed = m.isCompressed();
    if (shared && shared->symbolic && compressed && SamePattern(*shared, m)) {
      factor_ = cholmod_copy_factor(shared->symbolic, &common_);
    } else {
      factor_ = cholmod_analyze(&view, &common_);
      if (shared && !shared->symbolic && factor_ && compressed) {
        shared->symbolic = cholmod_copy_factor(factor_, &shared->common);
        shared->outer.assign(m.outerIndexPtr(), m.outerIndexPtr() + m.outerSize() + 1);
        shared->inner.assign(m.innerIndexPtr(), m.innerIndexPtr() + m.nonZeros());
      }
    }
    if (!factor_) return false;
    if (shared && shared->parallel && !shared->pending && shared->symbolic && compressed) {
      // The first matrix (M + tL, a temporary of CGAL's): factorised from a copy on a thread of
      // its own; the solve CGAL's construction makes with it (a placeholder source whose
      // distances no one reads) gets a stand-in, and the second factor() waits for the thread.
      owned_ = m;
      shared->pending = this;
      worker_ = std::thread([this] {
        SerialOpenMp serial;  // (an OpenMP setting of the thread, which a new thread does not inherit)
        const Eigen::SparseMatrix<double>& own_matrix = owned_;
        cholmod_sparse own = Eigen::viewAsCholmod(own_matrix.selfadjointView<Eigen::Lower>());
        Numeric(own);
      });
      return true;
    }
    bool ok = Numeric(view);
    if (shared && shared->pending) {
      ok = shared->pending->Finish() && ok;
      shared->pending = nullptr;
    }
    return ok;
  }
  // Waits for a factorisation running on its own thread; false when it failed.
  bool Finish() {
    if (worker_.joinable()) {
      worker_.join();
      owned_ = {};
    }
    return ok_;
  }
  // B dense: cholmod_solve, as Eigen's dense solve.
  bool linear_solver(const Vector& b, Vector& x) { return Solve(b, x, false); }
  // B sparse: Eigen's sparse solve is cholmod_spsolve, which solves the dense column and keeps
  // its nonzeros: the same numbers, −0 read back as +0.
  bool linear_solver(const Matrix& b, Vector& x) {
    if (b.dense_column()) return Solve(b.dense(), x, true);
    Eigen::VectorXd dense = b.eigen_object().col(0);
    return Solve(dense, x, true);
  }

 private:
  static bool SamePattern(const SharedAnalysis& s, const Eigen::SparseMatrix<double>& m) {
    return s.outer.size() == static_cast<std::size_t>(m.outerSize()) + 1 &&
           s.inner.size() == static_cast<std::size_t>(m.nonZeros()) &&
           std::equal(s.outer.begin(), s.outer.end(), m.outerIndexPtr()) &&
           std::equal(s.inner.begin(), s.inner.end(), m.innerIndexPtr());
  }
  bool Numeric(cholmod_sparse& view) {
    double beta[2] = {0.0, 0.0};
    // Subnormals flushed to zero (FTZ) and read as zero (DAZ) on this thread while it factorises:
    // M + tL's factor decays fast away from the diagonal, and products of its smallest entries
    // (some below 1e-200) underflow, which costs microcode assists on every such operation.
    const unsigned csr = _mm_getcsr();
    _mm_setcsr(csr | 0x8040);  // FTZ (bit 15) | DAZ (bit 6)
    cholmod_factorize_p(&view, beta, nullptr, 0, factor_, &common_);
    _mm_setcsr(csr);
    ok_ = factor_->minor == factor_->n;
    return ok_;
  }
  bool Solve(const Eigen::VectorXd& b, Vector& x, bool positive_zeros) {
    if (worker_.joinable()) {
      // CGAL's construction solves once with a placeholder source before it factorises the
      // second matrix and throws the result away (every estimate solves again): 1, 2, 3, …
      // stand in for it (distinct values: every face has a gradient, no 0/0).
      x.resize(b.size());
      for (Eigen::Index i = 0; i < b.size(); ++i) x[i] = static_cast<double>(i + 1);
      return true;
    }
    if (!factor_) return false;
    Eigen::VectorXd rhs = b;
    cholmod_dense bd{};
    bd.nrow = bd.d = static_cast<std::size_t>(rhs.size());
    bd.ncol = 1;
    bd.nzmax = bd.nrow;
    bd.x = rhs.data();
    bd.xtype = CHOLMOD_REAL;
    bd.dtype = CHOLMOD_DOUBLE;
    cholmod_dense* xd = cholmod_solve(CHOLMOD_A, factor_, &bd, &common_);
    if (!xd) return false;
    x.resize(rhs.size());
    const double* v = static_cast<const double*>(xd->x);
    for (Eigen::Index i = 0; i < rhs.size(); ++i) x[i] = positive_zeros ? v[i] + 0.0 : v[i];
    cholmod_free_dense(&xd, &common_);
    return true;
  }
  cholmod_common common_{};
  cholmod_factor* factor_ = nullptr;
  bool ok_ = false;
  Eigen::SparseMatrix<double> owned_;  // the matrix factorised on worker_
  std::thread worker_;
};

using Heat = CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SurfaceMesh, CGAL::Heat_method_3::Intrinsic_Delaunay,
                                                                    CGAL::Default, HeatSolver>;
using HeatEigen = CGAL::Heat_method_3::Surface_mesh_geodesic_distances_3<SurfaceMesh, CGAL::Heat_method_3::Intrinsic_Delaunay,
                                                                         CGAL::Default, EigenCholmod>;

// A mesh with its heat method (the intrinsic Delaunay triangulation and both factorisations, with
// the time step CGAL derives from the mesh's mean edge length), kept for later calls with the same
// mesh. The key is the mesh itself: its points (as CGAL holds them) and triangles.
struct HeatEntry {
  std::vector<double> points;                          // x, y, z per vertex
  std::vector<std::array<std::int32_t, 3>> triangles;  // as added to `mesh`
  std::uint64_t hash = 0;
  SurfaceMesh mesh;
  std::unique_ptr<Heat> heat;             // refers to `mesh`
  std::unique_ptr<HeatEigen> heat_eigen;  // or this (detail::HeatSolverPath::kEigenCholmod)
  std::mutex mutex;                       // one solve at a time (the heat object keeps its sources)

  // threads ≥ 2: the two numeric factorisations run side by side (the same factors, bit for bit).
  void Build(int threads) {
    if (g_heat_path.load() == detail::HeatSolverPath::kEigenCholmod) {
      heat_eigen = std::make_unique<HeatEigen>(mesh);
      return;
    }
    SharedAnalysis shared;
    shared.parallel = threads >= 2;
    SerialOpenMp serial;
    t_shared_analysis = &shared;
    try {
      heat = std::make_unique<Heat>(mesh);
    } catch (...) {
      t_shared_analysis = nullptr;
      throw;
    }
    t_shared_analysis = nullptr;
    if (shared.pending && !shared.pending->Finish())  // (the second factor() has waited already)
      throw InputError("the heat method's factorisation failed");
  }
  // The distances from `source` into `map` (a vertex property of `mesh`).
  template <class Map>
  void Solve(VertexIndex source, Map map) {
    auto run = [&](auto& h) {
      h.clear_sources();
      h.add_source(source);
      h.estimate_geodesic_distances(map);
    };
    if (heat) run(*heat);
    else run(*heat_eigen);
  }
};

std::uint64_t HashBytes(std::uint64_t h, const void* data, std::size_t n) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 0x100000001b3ULL;  // FNV-1a
  return h;
}

class HeatCache {
 public:
  // The entry for this mesh: from the cache when an equal mesh is there, else a new one (the
  // factorisations happen here), cached when it fits. `mesh` is consumed.
  std::shared_ptr<HeatEntry> Get(SurfaceMesh&& mesh, std::vector<std::array<std::int32_t, 3>>&& triangles,
                                 int threads) {
    auto e = std::make_shared<HeatEntry>();
    e->points.reserve(3 * mesh.number_of_vertices());
    for (VertexIndex v : mesh.vertices()) {
      const Kernel::Point_3& p = mesh.point(v);
      // + 0.0 makes −0 into +0: the same point whichever zero it has (a warp that moved it by 0
      // gives +0), as the byte hash needs.
      e->points.insert(e->points.end(), {p.x() + 0.0, p.y() + 0.0, p.z() + 0.0});
    }
    e->triangles = std::move(triangles);
    std::uint64_t h = 0xcbf29ce484222325ULL;
    h = HashBytes(h, e->points.data(), e->points.size() * sizeof(double));
    h = HashBytes(h, e->triangles.data(), e->triangles.size() * sizeof(e->triangles[0]));
    e->hash = h;
    std::lock_guard lock(mutex_);
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      const HeatEntry& c = **it;
      if (c.hash == h && c.points == e->points && c.triangles == e->triangles) {
        ++stats_.hits;
        entries_.splice(entries_.begin(), entries_, it);  // most recently used first
        return entries_.front();
      }
    }
    // Factorised under the lock: two binds of one mesh then share a single factorisation.
    e->mesh = std::move(mesh);
    e->Build(threads);
    ++stats_.factorisations;
    const std::size_t nv = e->mesh.number_of_vertices();
    if (nv <= limit_) {
      entries_.push_front(e);
      vertices_ += nv;
      while (vertices_ > limit_) {
        vertices_ -= entries_.back()->mesh.number_of_vertices();
        entries_.pop_back();
      }
    }
    return e;
  }
  GeodesicCacheStats Stats() {
    std::lock_guard lock(mutex_);
    GeodesicCacheStats s = stats_;
    s.entries = entries_.size();
    s.vertices = vertices_;
    s.limit_vertices = limit_;
    return s;
  }
  void Clear() {
    std::lock_guard lock(mutex_);
    entries_.clear();
    vertices_ = 0;
    stats_ = {};
  }
  void SetLimit(std::size_t vertices) {
    std::lock_guard lock(mutex_);
    limit_ = vertices;
    while (vertices_ > limit_) {
      vertices_ -= entries_.back()->mesh.number_of_vertices();
      entries_.pop_back();
    }
  }

 private:
  std::mutex mutex_;
  std::list<std::shared_ptr<HeatEntry>> entries_;
  std::size_t vertices_ = 0, limit_ = kDefaultGeodesicCacheVertices;
  GeodesicCacheStats stats_;
};

HeatCache& TheHeatCache() {
  static HeatCache cache;
  return cache;
}

}  // namespace

GeodesicCacheStats GeodesicCacheStatistics() { return TheHeatCache().Stats(); }
void detail::SetHeatSolverPath(HeatSolverPath path) { g_heat_path.store(path); }
void ClearGeodesicCache() { TheHeatCache().Clear(); }
void SetGeodesicCacheLimit(std::size_t vertices) { TheHeatCache().SetLimit(vertices); }

std::vector<double> GeodesicDistances(std::span<const Vec3f> positions, FaceSpans faces,
                                      std::span<const std::int32_t> sources, GeodesicMethod method,
                                      double max_distance, TaskRunner* runner) {
  const int threads = runner ? runner->thread_count() : 1;
  const auto nv = static_cast<std::int32_t>(positions.size());
  constexpr double kInf = std::numeric_limits<double>::infinity();
  std::vector<double> out(sources.size() * static_cast<std::size_t>(nv), kInf);

  // Only vertices used by faces enter the CGAL mesh (isolated ones would make the Laplacian
  // singular); `local` maps mesh vertices to CGAL's, -1 for unused ones.
  std::vector<std::int32_t> local(static_cast<std::size_t>(nv), -1);
  for (std::int32_t v : faces.vertices) local[v] = 0;
  SurfaceMesh sm;
  std::vector<std::int32_t> global;
  for (std::int32_t v = 0; v < nv; ++v)
    if (local[v] == 0) {
      local[v] = static_cast<std::int32_t>(global.size());
      global.push_back(v);
      {
        const Vec3f& p = positions[static_cast<std::size_t>(v)];
        sm.add_vertex(Kernel::Point_3(p.x(), p.y(), p.z()));
      }
    }
  // Connected components (union-find over faces): the heat method has no meaning across them.
  std::vector<std::int32_t> parent(global.size());
  std::iota(parent.begin(), parent.end(), 0);
  std::vector<std::array<std::int32_t, 3>> triangles;  // CGAL-local vertex indices
  double longest_edge = 0;
  for (std::int32_t f = 0; f < faces.count(); ++f) {
    const auto face = faces.face(f);
    for (std::size_t c = 1; c + 1 < face.size(); ++c) {
      const std::int32_t a = local[face[0]], b = local[face[c]], d = local[face[c + 1]];
      const Kernel::Point_3 &pa = sm.point(VertexIndex(a)), &pb = sm.point(VertexIndex(b)),
                            &pd = sm.point(VertexIndex(d));
      if (a == b || b == d || a == d || CGAL::collinear(pa, pb, pd))
        throw InputError("face " + std::to_string(f) + " (OBJ face " + std::to_string(f + 1) +
                         ") has a degenerate triangle; the geodesic metric needs non-degenerate faces");
      if (sm.add_face(VertexIndex(a), VertexIndex(b), VertexIndex(d)) == SurfaceMesh::null_face())
        throw InputError("face " + std::to_string(f) + " (OBJ face " + std::to_string(f + 1) +
                         ") makes the mesh non-manifold or inconsistently oriented; the geodesic metric "
                         "needs an oriented manifold surface");
      triangles.push_back({a, b, d});
      longest_edge = std::max({longest_edge, std::sqrt(CGAL::squared_distance(pa, pb)),
                               std::sqrt(CGAL::squared_distance(pb, pd)), std::sqrt(CGAL::squared_distance(pd, pa))});
      parent[Find(parent, a)] = Find(parent, b);
      parent[Find(parent, b)] = Find(parent, d);
    }
  }

  // One source at a time. For a finite max_distance the work can shrink to a patch about the
  // source: a path shorter than max_distance stays inside the ball of that radius, so the triangles
  // with a corner within max_distance + the longest edge hold every such path, and exact distances
  // below max_distance are the same on that patch. The heat method gets a patch twice as wide (its
  // Poisson step is global; the margin keeps the patch's boundary away from the distances asked
  // for) and the whole mesh when that patch would hold more than half the triangles.
  // Patches fall back to the whole mesh when they are no valid Surface_mesh (two fans touching at
  // one vertex).
  struct Patch {
    SurfaceMesh mesh;
    std::vector<std::int32_t> of;      // CGAL-local vertex → patch vertex, or −1
    std::vector<std::int32_t> origin;  // patch vertex → CGAL-local vertex
    std::vector<std::array<std::int32_t, 3>> triangles;  // patch vertices
  };
  auto make_patch = [&](std::int32_t source_local, double reach, std::size_t max_triangles, Patch& patch) {
    patch.of.assign(global.size(), -1);
    const Kernel::Point_3 ps = sm.point(VertexIndex(static_cast<std::uint32_t>(source_local)));
    const double reach2 = reach * reach;
    std::vector<char> near(global.size());
    for (std::size_t v = 0; v < global.size(); ++v)
      near[v] = CGAL::squared_distance(ps, sm.point(VertexIndex(static_cast<std::uint32_t>(v)))) <= reach2;
    std::size_t count = 0;
    for (const auto& t : triangles) count += near[t[0]] || near[t[1]] || near[t[2]];
    if (count > max_triangles) return false;
    auto vertex = [&](std::int32_t v) {
      if (patch.of[v] < 0) {
        patch.of[v] = static_cast<std::int32_t>(patch.origin.size());
        patch.origin.push_back(v);
        patch.mesh.add_vertex(sm.point(VertexIndex(static_cast<std::uint32_t>(v))));
      }
      return VertexIndex(static_cast<std::uint32_t>(patch.of[v]));
    };
    for (const auto& t : triangles) {
      if (!(near[t[0]] || near[t[1]] || near[t[2]])) continue;
      const VertexIndex a = vertex(t[0]), b = vertex(t[1]), c = vertex(t[2]);
      if (patch.mesh.add_face(a, b, c) == SurfaceMesh::null_face()) return false;
      patch.triangles.push_back({static_cast<std::int32_t>(a), static_cast<std::int32_t>(b), static_cast<std::int32_t>(c)});
    }
    return true;
  };

  using Paths = CGAL::Surface_mesh_shortest_path<CGAL::Surface_mesh_shortest_path_traits<Kernel, SurfaceMesh>>;
  // The heat method's factorisations are the cost: the whole mesh's comes from the cache (or is
  // made once, on first use, for all sources of this call), each patch's too.
  std::shared_ptr<HeatEntry> whole_heat;
  for (std::size_t s = 0; s < sources.size(); ++s) {
    double* row = out.data() + s * static_cast<std::size_t>(nv);
    const std::int32_t l = local[sources[s]];
    row[sources[s]] = 0.0;
    if (l < 0) continue;  // a vertex in no face: only itself
    Patch patch;
    bool on_patch = false;
    if (std::isfinite(max_distance)) {
      on_patch = method == GeodesicMethod::kExact
                     ? make_patch(l, max_distance + longest_edge, triangles.size(), patch)
                     : make_patch(l, 2.0 * max_distance + longest_edge, triangles.size() / 2, patch);
    }
    const VertexIndex source(static_cast<std::uint32_t>(on_patch ? patch.of[l] : l));
    std::shared_ptr<HeatEntry> heat;
    if (method == GeodesicMethod::kHeat) {
      if (on_patch) {
        heat = TheHeatCache().Get(std::move(patch.mesh), std::move(patch.triangles), threads);
      } else {
        if (!whole_heat) {
          SurfaceMesh copy = sm;
          std::vector<std::array<std::int32_t, 3>> tris = triangles;
          whole_heat = TheHeatCache().Get(std::move(copy), std::move(tris), threads);
        }
        heat = whole_heat;
      }
    }
    SurfaceMesh& target = heat ? heat->mesh : on_patch ? patch.mesh : sm;
    // A cached mesh is shared with other calls: its distance map and sources are ours until the
    // distances are copied out.
    std::unique_lock<std::mutex> heat_lock;
    if (heat) heat_lock = std::unique_lock<std::mutex>(heat->mutex);
    // (Returns the existing map when there is one.)
    auto distance_map = target.add_property_map<VertexIndex, double>("v:exo_distance", kInf).first;
    if (heat) {
      heat->Solve(source, distance_map);
    } else {
      Paths paths(target);
      paths.add_source_point(source);
      paths.build_sequence_tree();
      for (VertexIndex v : target.vertices()) {
        const double d = paths.shortest_distance_to_source_points(v).first;
        distance_map[v] = d >= 0.0 ? d : kInf;  // unreachable vertices come back negative
      }
    }
    // Vertices on the source's component (in the patch, when one was used) get their distance.
    const std::int32_t comp = Find(parent, l);
    if (on_patch) {
      for (std::size_t pv = 0; pv < patch.origin.size(); ++pv)
        if (Find(parent, patch.origin[pv]) == comp)
          row[global[static_cast<std::size_t>(patch.origin[pv])]] = distance_map[VertexIndex(static_cast<std::uint32_t>(pv))];
    } else {
      for (std::size_t v = 0; v < global.size(); ++v)
        if (Find(parent, static_cast<std::int32_t>(v)) == comp)
          row[global[v]] = distance_map[VertexIndex(static_cast<std::uint32_t>(v))];
    }
    row[sources[s]] = 0.0;
  }
  return out;
}

}  // namespace exo::core
