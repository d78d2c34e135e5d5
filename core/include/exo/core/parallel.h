// exo/core/parallel.h — the small job system the runtime kernels split their work over.
//
// Kernels never own threads. They take a TaskRunner& and call ParallelFor over a vertex range;
// every chunk is independent, so the result is bit-for-bit identical whatever the split or the
// number of threads. An engine replaces ThreadPool by wrapping its own job system in a TaskRunner.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

namespace exo::core {

/// A non-owning reference to a callable: no allocation, valid while the callable lives.
template <class Signature>
class FunctionRef;

template <class R, class... Args>
class FunctionRef<R(Args...)> {
 public:
  template <class F, class = std::enable_if_t<!std::is_same_v<std::decay_t<F>, FunctionRef>>>
  FunctionRef(F&& f) noexcept  // NOLINT(google-explicit-constructor)
      : object_(const_cast<void*>(static_cast<const void*>(&f))),
        call_([](void* o, Args... a) -> R {
          return (*static_cast<std::add_pointer_t<std::remove_reference_t<F>>>(o))(
              std::forward<Args>(a)...);
        }) {}
  R operator()(Args... a) const { return call_(object_, std::forward<Args>(a)...); }

 private:
  void* object_;
  R (*call_)(void*, Args...);
};

/// Runs fn(begin, end) over sub-ranges of [0, count). Implementations decide the order and the
/// threads; callers must not depend on either.
///
/// The contract every runner keeps (SerialRunner and ThreadPool do):
///  - every chunk runs exactly once per call, and ParallelFor returns only when all have run and
///    no thread touches `fn` any more;
///  - an exception thrown by fn is caught, the chunks not yet started are skipped, and the first
///    exception is rethrown to the caller of ParallelFor once every thread has left the call (the
///    runtime kernels throw nothing; this is for callers' own chunk functions);
///  - ParallelFor allocates nothing (except what rethrowing an exception needs).
class TaskRunner {
 public:
  virtual ~TaskRunner() = default;
  /// How many threads may run chunks at once (1 for a serial runner).
  virtual int thread_count() const = 0;
  /// Splits [0, count) into chunks of `grain` items (the last may be shorter) and calls fn on each;
  /// returns when all chunks are done. grain == 0 lets the runner choose.
  virtual void ParallelFor(std::size_t count, std::size_t grain,
                           FunctionRef<void(std::size_t, std::size_t)> fn) = 0;
};

/// Runs everything on the calling thread, chunks in order.
class SerialRunner final : public TaskRunner {
 public:
  int thread_count() const override { return 1; }
  void ParallelFor(std::size_t count, std::size_t grain,
                   FunctionRef<void(std::size_t, std::size_t)> fn) override;
};

/// A fixed pool of worker threads; the calling thread works too. ParallelFor allocates nothing.
///  - Concurrent callers (ParallelFor from several threads at once) are allowed and serialised:
///    one call runs at a time, the others wait for it.
///  - Nested calls (ParallelFor from inside a chunk of any ThreadPool, this one or another) run
///    inline on the calling thread, chunk by chunk, so they can never wait for the threads that
///    are running them.
///  - Calls are generation-tagged: a worker joins only the open call of the generation it was
///    woken for, and the caller closes the call and waits for every worker that joined before it
///    returns, so no worker ever reads a call that has finished.
class ThreadPool final : public TaskRunner {
 public:
  /// threads <= 0: std::thread::hardware_concurrency().
  explicit ThreadPool(int threads = 0);
  ~ThreadPool() override;
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int thread_count() const override { return static_cast<int>(workers_.size()) + 1; }
  void ParallelFor(std::size_t count, std::size_t grain,
                   FunctionRef<void(std::size_t, std::size_t)> fn) override;

 private:
  struct Call {
    FunctionRef<void(std::size_t, std::size_t)>* fn = nullptr;
    std::size_t count = 0, grain = 1, chunks = 0;
    std::atomic<std::size_t> next{0};  // the next chunk to claim
    std::atomic<bool> failed{false};   // a chunk threw: claim no more
  };
  void WorkerLoop();
  void RunChunks();

  std::vector<std::thread> workers_;
  std::mutex call_mutex_;  // serialises ParallelFor callers
  std::mutex mutex_;       // guards everything below but call_'s atomics
  std::condition_variable wake_, left_;
  Call call_;
  std::size_t generation_ = 0;  // bumped when a call opens
  bool open_ = false;           // workers may join call_ (of generation_)
  int joined_ = 0;              // workers inside call_
  std::exception_ptr error_;    // the first exception of call_
  bool stop_ = false;
};

/// The runner's default chunk size for per-vertex kernels: large enough to amortise scheduling,
/// small enough to balance 2 to 64 threads over a million vertices.
inline constexpr std::size_t kDefaultVertexGrain = 16384;

}  // namespace exo::core
