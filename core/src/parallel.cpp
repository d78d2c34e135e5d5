#include "exo/core/parallel.h"

#include <algorithm>

namespace exo::core {

void SerialRunner::ParallelFor(std::size_t count, std::size_t grain,
                               FunctionRef<void(std::size_t, std::size_t)> fn) {
  if (count == 0) return;
  if (grain == 0) grain = count;
  for (std::size_t b = 0; b < count; b += grain) fn(b, std::min(count, b + grain));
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

void ThreadPool::RunChunks(Job& job) {
  for (;;) {
    const std::size_t c = job.next.fetch_add(1, std::memory_order_relaxed);
    if (c >= job.chunks) return;
    const std::size_t b = c * job.grain;
    (*job.fn)(b, std::min(job.count, b + job.grain));
    if (job.done.fetch_add(1, std::memory_order_acq_rel) + 1 == job.chunks) {
      std::lock_guard<std::mutex> lock(mutex_);
      finished_.notify_all();
    }
  }
}

void ThreadPool::WorkerLoop() {
  std::size_t seen = 0;
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      ++active_;
    }
    RunChunks(job_);
    std::lock_guard<std::mutex> lock(mutex_);
    if (--active_ == 0) finished_.notify_all();
  }
}

void ThreadPool::ParallelFor(std::size_t count, std::size_t grain,
                             FunctionRef<void(std::size_t, std::size_t)> fn) {
  if (count == 0) return;
  if (grain == 0) grain = std::max<std::size_t>(1, count / (4 * static_cast<std::size_t>(thread_count())));
  const std::size_t chunks = (count + grain - 1) / grain;
  if (workers_.empty() || chunks == 1) {
    for (std::size_t b = 0; b < count; b += grain) fn(b, std::min(count, b + grain));
    return;
  }
  std::lock_guard<std::mutex> call_lock(call_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    job_.fn = &fn;
    job_.count = count;
    job_.grain = grain;
    job_.chunks = chunks;
    job_.next.store(0, std::memory_order_relaxed);
    job_.done.store(0, std::memory_order_relaxed);
    ++generation_;
  }
  wake_.notify_all();
  RunChunks(job_);
  std::unique_lock<std::mutex> lock(mutex_);
  // Wait for every chunk and for every worker to have left the job, so that no worker reads job_
  // while the next call resets it.
  finished_.wait(lock, [&] {
    return job_.done.load(std::memory_order_acquire) == job_.chunks && active_ == 0;
  });
}

}  // namespace exo::core
