// exo/core/job.h — the one shape of every runtime job, and running it over a TaskRunner.
//
// A job is a plain struct (ozz-animation's model): const inputs as spans, outputs as spans, no
// ownership, no allocation, no exceptions. Every per-item job (per vertex, per control point, per
// instance) follows the same contract, so an engine programmer learns it once:
//
//  - Spans cover the WHOLE buffers; the job works on the items [begin, end) of them. `end` defaults
//    to kJobEnd, meaning size(). Item i of the job reads input i and writes output i (jobs with a
//    bind table that reorders — FfdJob's evaluation order — say so in their header).
//  - size() is the number of items of the whole job; Slice(b, e) returns the same job restricted to
//    [b, e) (absolute indices into [0, size())). A job and any partition of it into slices write
//    bit-for-bit the same outputs.
//  - Validate(const char** reason = nullptr) checks shapes in O(1) (bind tables are checked once,
//    by their own IsValid, after binding or loading). On failure it returns false and, when
//    `reason` is not null, points it at a static string naming the field and the problem; nothing
//    is allocated.
//  - Run() validates, then writes only the items of its range; false (nothing written) when invalid.
//  - Vertex attributes an engine keeps interleaved (positions, normals, tangents) are
//    StridedSpan<Vec3f> / StridedSpan<Vec4f>: a pointer, a count and a byte stride. A packed
//    std::span converts implicitly (stride = sizeof(T)) and is the fast path; any stride gives the
//    same bits as the packed layout.
//
// RunParallel(job, runner) validates once and runs the slices on a TaskRunner (exo/core/parallel.h).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <type_traits>
#include <utility>

#include "exo/core/parallel.h"

namespace exo::core {

/// `end` of a job's range meaning "to the end" (size()).
inline constexpr std::size_t kJobEnd = std::numeric_limits<std::size_t>::max();

/// [begin, end) of a job with `size` items, end = kJobEnd resolved. Callers check
/// JobRangeIsValid first.
struct ResolvedRange {
  std::size_t begin = 0, end = 0;
  std::size_t count() const { return end - begin; }
};
inline ResolvedRange ResolveJobRange(std::size_t begin, std::size_t end, std::size_t size) {
  return {begin, end == kJobEnd ? size : end};
}
inline bool JobRangeIsValid(std::size_t begin, std::size_t end, std::size_t size) {
  const std::size_t e = end == kJobEnd ? size : end;
  return begin <= e && e <= size;
}

/// Sets *reason (when not null) and returns false: `return Fail(reason, "out_positions: too short");`
inline bool Fail(const char** reason, const char* why) {
  if (reason) *reason = why;
  return false;
}

/// A view of `size` elements of T placed `stride` bytes apart (an attribute of an interleaved
/// vertex buffer). T is Vec3f, Vec4f or another type of floats with no alignment requirement; the
/// stride is at least sizeof(T) and a multiple of alignof(T). Converts implicitly from std::span
/// (packed), and from StridedSpan<U> when U* converts to T* (non-const to const).
template <class T>
class StridedSpan {
 public:
  using Byte = std::conditional_t<std::is_const_v<T>, const unsigned char, unsigned char>;

  StridedSpan() = default;
  StridedSpan(T* first, std::size_t size, std::size_t stride_bytes)
      : data_(reinterpret_cast<Byte*>(first)), size_(size), stride_(stride_bytes) {}
  /// Packed, from a std::span or anything that converts to one (a std::vector, an array).
  template <class R, class = std::enable_if_t<std::is_convertible_v<R&&, std::span<T>> &&
                                              !std::is_base_of_v<StridedSpan, std::remove_cvref_t<R>>>>
  StridedSpan(R&& r)  // NOLINT(google-explicit-constructor)
      : StridedSpan(std::span<T>(std::forward<R>(r))) {}
  StridedSpan(std::span<T> s)  // NOLINT(google-explicit-constructor)
      : data_(reinterpret_cast<Byte*>(s.data())), size_(s.size()), stride_(sizeof(T)) {}
  template <class U, class = std::enable_if_t<std::is_convertible_v<U (*)[], T (*)[]> &&
                                              !std::is_same_v<U, T>>>
  StridedSpan(const StridedSpan<U>& s)  // NOLINT(google-explicit-constructor)
      : data_(reinterpret_cast<Byte*>(s.data())), size_(s.size()), stride_(s.stride()) {}

  T& operator[](std::size_t i) const { return *reinterpret_cast<T*>(data_ + i * stride_); }
  T* data() const { return reinterpret_cast<T*>(data_); }
  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  /// Bytes from one element to the next.
  std::size_t stride() const { return stride_; }
  /// True when the elements are contiguous (stride == sizeof(T)): the kernels' fast path.
  bool packed() const { return stride_ == sizeof(T); }
  /// The elements as a std::span; only when packed().
  std::span<T> as_span() const { return {data(), size_}; }
  /// Elements [offset, offset + count).
  StridedSpan subspan(std::size_t offset, std::size_t count) const {
    return StridedSpan(&(*this)[offset], count, stride_);
  }
  /// A stride no kernel can mis-read: at least sizeof(T), a multiple of alignof(T).
  bool stride_is_valid() const { return stride_ >= sizeof(T) && stride_ % alignof(T) == 0; }
  /// True when an element of this and an element of `other` may share a byte: exact for two spans
  /// of the same stride (attributes interleaved in one buffer do not overlap), otherwise true
  /// whenever the address ranges [this[0], this[size)) and [other[0], other[size)) intersect.
  template <class U>
  bool overlaps(const StridedSpan<U>& other) const {
    if (empty() || other.empty()) return false;
    const auto a = reinterpret_cast<std::uintptr_t>(data());
    const auto b = reinterpret_cast<std::uintptr_t>(other.data());
    const std::uintptr_t a_end = a + (size_ - 1) * stride_ + sizeof(T);
    const std::uintptr_t b_end = b + (other.size() - 1) * other.stride() + sizeof(U);
    if (!(a < b_end && b < a_end)) return false;
    if (stride_ != other.stride()) return true;
    // Same stride s: the elements meet iff other's start lies, modulo s, within an element of this
    // or less than sizeof(U) before one.
    const std::uintptr_t d = (b >= a ? b - a : stride_ - (a - b) % stride_) % stride_;
    return d < sizeof(T) || d + sizeof(U) > stride_;
  }
  /// True when both view the same elements (same first element, size and stride).
  template <class U>
  bool same_as(const StridedSpan<U>& other) const {
    return static_cast<const void*>(data()) == static_cast<const void*>(other.data()) && size_ == other.size() &&
           stride_ == other.stride();
  }

 private:
  Byte* data_ = nullptr;
  std::size_t size_ = 0;
  std::size_t stride_ = sizeof(T);
};

/// An output that may be its input itself (in place) but must not overlap it otherwise.
template <class T, class U>
bool SameOrDisjoint(const StridedSpan<T>& out, const StridedSpan<U>& in) {
  return out.same_as(in) || !out.overlaps(in);
}

/// Slice() of a job with `begin`/`end` members: the same job over [b, e).
template <class Job>
Job SliceOf(Job job, std::size_t b, std::size_t e) {
  job.begin = b;
  job.end = e;
  return job;
}

/// Validates `job`, then runs its slices on `runner` in chunks of `grain` items. Returns false (and
/// writes nothing) when the job is invalid, with the job's reason in *reason when not null.
template <class Job>
bool RunParallel(const Job& job, TaskRunner& runner, std::size_t grain = kDefaultVertexGrain,
                 const char** reason = nullptr) {
  if (!job.Validate(reason)) return false;
  runner.ParallelFor(job.size(), grain, [&](std::size_t b, std::size_t e) { job.Slice(b, e).Run(); });
  return true;
}
template <class Job>
bool RunParallel(const Job& job, TaskRunner& runner, const char** reason) {
  return RunParallel(job, runner, kDefaultVertexGrain, reason);
}

/// The cofactor matrix det(J)·J^-T, the map of normals under a map with Jacobian J
/// (n' ∝ cof(J) n); defined, unlike J^-T, where J is singular.
template <class Scalar>
Eigen::Matrix<Scalar, 3, 3> Cofactor(const Eigen::Matrix<Scalar, 3, 3>& J) {
  Eigen::Matrix<Scalar, 3, 3> c;
  c.col(0) = J.col(1).cross(J.col(2));
  c.col(1) = J.col(2).cross(J.col(0));
  c.col(2) = J.col(0).cross(J.col(1));
  return c;
}

/// Normalises v, or returns 0 when it has no length.
inline Eigen::Vector3f SafeNormalized(const Eigen::Vector3f& v) {
  const float n = v.norm();
  return n > 0.0f ? Eigen::Vector3f(v / n) : Eigen::Vector3f::Zero();
}

}  // namespace exo::core
