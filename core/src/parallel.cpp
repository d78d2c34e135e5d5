#include "exo/core/parallel.h"

#include <algorithm>

namespace exo::core {

namespace {

// > 0 while this thread runs a chunk of a ThreadPool (as a worker or as the caller): a
// ParallelFor from there runs inline, so it never waits for the threads that are running it.
thread_local int t_chunk_depth = 0;

struct ChunkScope {
  ChunkScope() { ++t_chunk_depth; }
  ~ChunkScope() { --t_chunk_depth; }
  ChunkScope(const ChunkScope&) = delete;
  ChunkScope& operator=(const ChunkScope&) = delete;
};

// The chunks in order on the calling thread; an exception leaves at once (later chunks skipped).
void RunInline(std::size_t count, std::size_t grain, FunctionRef<void(std::size_t, std::size_t)>& fn) {
  for (std::size_t b = 0; b < count; b += grain) fn(b, std::min(count, b + grain));
}

}  // namespace

void SerialRunner::ParallelFor(std::size_t count, std::size_t grain,
                               FunctionRef<void(std::size_t, std::size_t)> fn) {
  if (count == 0) return;
  if (grain == 0) grain = count;
  RunInline(count, grain, fn);
}

ThreadPool::ThreadPool(int threads) {
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  workers_.reserve(static_cast<std::size_t>(threads - 1));
  for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  for (auto& t : workers_) t.join();
}

// Claims and runs chunks of call_ until none is left or one has thrown. Only threads that have
// joined the call (the caller, and workers counted in joined_) run this.
void ThreadPool::RunChunks() {
  Call& c = call_;
  ChunkScope scope;
  while (!c.failed.load(std::memory_order_relaxed)) {
    const std::size_t i = c.next.fetch_add(1, std::memory_order_relaxed);
    if (i >= c.chunks) return;
    const std::size_t b = i * c.grain;
    try {
      (*c.fn)(b, std::min(c.count, b + c.grain));
    } catch (...) {
      c.failed.store(true, std::memory_order_relaxed);
      std::lock_guard<std::mutex> lock(mutex_);
      if (!error_) error_ = std::current_exception();
      return;
    }
  }
}

void ThreadPool::WorkerLoop() {
  std::size_t seen = 0;  // the generation this worker last joined
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      // Join only an open call, and only once per generation: a worker that wakes after the call
      // it was woken for has closed sleeps again and never reads that call's state.
      wake_.wait(lock, [&] { return stop_ || (open_ && generation_ != seen); });
      if (stop_) return;
      seen = generation_;
      ++joined_;
    }
    RunChunks();
    std::lock_guard<std::mutex> lock(mutex_);
    if (--joined_ == 0) left_.notify_one();
  }
}

void ThreadPool::ParallelFor(std::size_t count, std::size_t grain,
                             FunctionRef<void(std::size_t, std::size_t)> fn) {
  if (count == 0) return;
  if (grain == 0) grain = std::max<std::size_t>(1, count / (4 * static_cast<std::size_t>(thread_count())));
  const std::size_t chunks = (count - 1) / grain + 1;
  if (workers_.empty() || chunks == 1 || t_chunk_depth > 0) {
    RunInline(count, grain, fn);
    return;
  }
  std::lock_guard<std::mutex> call_lock(call_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    call_.fn = &fn;
    call_.count = count;
    call_.grain = grain;
    call_.chunks = chunks;
    call_.next.store(0, std::memory_order_relaxed);
    call_.failed.store(false, std::memory_order_relaxed);
    error_ = nullptr;
    ++generation_;
    open_ = true;
  }
  wake_.notify_all();
  RunChunks();  // returns when every chunk is claimed (or one threw)
  std::exception_ptr error;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    // Close the call (no worker joins it any more), then wait for those that joined to leave:
    // after this, no thread reads call_ or fn until the next call opens.
    open_ = false;
    left_.wait(lock, [&] { return joined_ == 0; });
    error = std::move(error_);
    error_ = nullptr;
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace exo::core
