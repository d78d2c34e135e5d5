// The task runners' contract (exo/core/parallel.h): every chunk exactly once per call, whatever
// the sequence of calls; nested calls inline; concurrent callers serialised; a chunk's exception
// rethrown to the caller after every thread has left; no allocation.
#include <gtest/gtest.h>

#include <array>
#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

#include "alloc_counter.h"
#include "exo/core/parallel.h"

namespace exo::core {
namespace {

#if defined(__SANITIZE_THREAD__)
constexpr int kStressPairs = 20000;  // ThreadSanitizer runs the pool some 20 times slower
#else
constexpr int kStressPairs = 150000;
#endif

// Alternating small and large calls on one pool: a worker that woke late for the small call must
// never take a chunk of the large one (that chunk would run twice and another never).
TEST(ThreadPool, AlternatingSizesRunEveryChunkExactlyOnce) {
  ThreadPool pool(4);
  std::array<std::atomic<int>, 256> runs{};
  std::size_t bad = 0;
  for (int pair = 0; pair < kStressPairs && bad == 0; ++pair)
    for (const std::size_t count : {std::size_t{2}, std::size_t{256}}) {
      pool.ParallelFor(count, 1, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) runs[i].fetch_add(1, std::memory_order_relaxed);
      });
      for (std::size_t i = 0; i < runs.size(); ++i) {
        const int expected = i < count ? 1 : 0;
        if (runs[i].exchange(0, std::memory_order_relaxed) != expected) ++bad;
      }
    }
  EXPECT_EQ(bad, 0u) << "chunks run twice or not at all";
}

TEST(ThreadPool, ChunksCoverTheRangeForAnyGrain) {
  ThreadPool pool(3);
  for (const std::size_t count : {1u, 2u, 7u, 100u, 1001u})
    for (const std::size_t grain : {0u, 1u, 3u, 64u, 5000u}) {
      std::vector<std::atomic<int>> runs(count);
      pool.ParallelFor(count, grain, [&](std::size_t b, std::size_t e) {
        ASSERT_LT(b, e);
        if (grain > 0) {
          ASSERT_EQ(b % grain, 0u);
          ASSERT_EQ(e, std::min(count, b + grain));
        }
        for (std::size_t i = b; i < e; ++i) runs[i].fetch_add(1);
      });
      for (std::size_t i = 0; i < count; ++i) ASSERT_EQ(runs[i].load(), 1) << count << " " << grain << " " << i;
    }
}

// A chunk that calls ParallelFor on the same pool (or another pool that calls back into the
// first) runs the inner call inline on its own thread instead of waiting for busy workers.
TEST(ThreadPool, NestedCallsRunInlineOnTheCallingThread) {
  ThreadPool pool(4), other(3);
  constexpr std::size_t kOuter = 16, kInner = 50;
  std::vector<std::atomic<int>> runs(kOuter * kInner);
  std::atomic<int> foreign_thread{0};
  for (int round = 0; round < 200; ++round) {
    pool.ParallelFor(kOuter, 1, [&](std::size_t ob, std::size_t) {
      const std::thread::id outer = std::this_thread::get_id();
      TaskRunner& inner_runner = ob % 2 ? static_cast<TaskRunner&>(pool) : other;
      inner_runner.ParallelFor(kInner, 7, [&](std::size_t b, std::size_t e) {
        if (std::this_thread::get_id() != outer) foreign_thread.fetch_add(1);
        // Back into the first pool from the innermost level.
        pool.ParallelFor(e - b, 1, [&](std::size_t ib, std::size_t ie) {
          for (std::size_t i = ib; i < ie; ++i) runs[ob * kInner + b + i].fetch_add(1);
        });
      });
    });
    for (auto& r : runs) ASSERT_EQ(r.exchange(0), 1);
  }
  EXPECT_EQ(foreign_thread.load(), 0);
}

// Several threads calling ParallelFor on one pool at once: every call completes with each chunk
// run once, and chunks of two calls never run at the same time.
TEST(ThreadPool, ConcurrentCallersAreSerialised) {
  ThreadPool pool(4);
  constexpr int kCallers = 4, kCalls = 300;
  constexpr std::size_t kCount = 64;
  std::array<std::atomic<int>, kCallers> inside{};
  std::atomic<int> overlaps{0}, bad{0};
  std::vector<std::thread> callers;
  for (int c = 0; c < kCallers; ++c)
    callers.emplace_back([&, c] {
      std::array<std::atomic<int>, kCount> runs{};
      for (int call = 0; call < kCalls; ++call) {
        pool.ParallelFor(kCount, 4, [&](std::size_t b, std::size_t e) {
          inside[static_cast<std::size_t>(c)].fetch_add(1);
          for (int d = 0; d < kCallers; ++d)
            if (d != c && inside[static_cast<std::size_t>(d)].load() != 0) overlaps.fetch_add(1);
          for (std::size_t i = b; i < e; ++i) runs[i].fetch_add(1);
          std::this_thread::sleep_for(std::chrono::microseconds(10));  // long enough to be preempted
          inside[static_cast<std::size_t>(c)].fetch_sub(1);
        });
        for (auto& r : runs)
          if (r.exchange(0) != 1) bad.fetch_add(1);
      }
    });
  for (auto& t : callers) t.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_EQ(overlaps.load(), 0);
}

// An exception thrown in a worker's chunk reaches the caller (not std::terminate); the chunks not
// yet claimed are skipped, and the pool serves the next call normally.
TEST(ThreadPool, AWorkersExceptionReachesTheCaller) {
  ThreadPool pool(4);
  const std::thread::id caller = std::this_thread::get_id();
  for (int round = 0; round < 50; ++round) {
    std::atomic<int> ran{0};
    try {
      pool.ParallelFor(1000, 1, [&](std::size_t, std::size_t) {
        ran.fetch_add(1);
        if (std::this_thread::get_id() != caller) throw std::runtime_error("a worker's chunk failed");
        std::this_thread::sleep_for(std::chrono::microseconds(50));
      });
      FAIL() << "no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "a worker's chunk failed");
    }
    EXPECT_LT(ran.load(), 500) << "the chunks after the failure should be skipped";
  }
  // Every chunk throws: still exactly one exception, from one of them.
  EXPECT_THROW(pool.ParallelFor(64, 1, [](std::size_t b, std::size_t) { throw static_cast<int>(b); }), int);
  // The pool still runs every chunk once.
  std::vector<std::atomic<int>> runs(300);
  pool.ParallelFor(runs.size(), 1, [&](std::size_t b, std::size_t) { runs[b].fetch_add(1); });
  for (auto& r : runs) EXPECT_EQ(r.load(), 1);
}

// The caller's own chunk throws while workers still run theirs: ParallelFor rethrows only after
// they have finished (what the chunk function captures must stay valid until then).
TEST(ThreadPool, TheCallersExceptionWaitsForTheWorkers) {
  ThreadPool pool(4);
  const std::thread::id caller = std::this_thread::get_id();
  for (int round = 0; round < 20; ++round) {
    std::atomic<int> in_flight{0};
    EXPECT_THROW(pool.ParallelFor(16, 1,
                                  [&](std::size_t, std::size_t) {
                                    in_flight.fetch_add(1);
                                    if (std::this_thread::get_id() == caller) {
                                      // Throw once a worker is inside a chunk.
                                      const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(5);
                                      while (in_flight.load() < 2 && std::chrono::steady_clock::now() < give_up)
                                        std::this_thread::yield();
                                      in_flight.fetch_sub(1);
                                      throw std::runtime_error("the caller's chunk failed");
                                    }
                                    std::this_thread::sleep_for(std::chrono::milliseconds(2));
                                    in_flight.fetch_sub(1);
                                  }),
                 std::runtime_error);
    EXPECT_EQ(in_flight.load(), 0) << "ParallelFor returned while workers were still running chunks";
  }
}

TEST(ThreadPool, AnExceptionInANestedCallReachesTheOuterCaller) {
  ThreadPool pool(3);
  EXPECT_THROW(pool.ParallelFor(8, 1,
                                [&](std::size_t b, std::size_t) {
                                  pool.ParallelFor(8, 1, [&](std::size_t ib, std::size_t) {
                                    if (b == 5 && ib == 3) throw std::logic_error("inner");
                                  });
                                }),
               std::logic_error);
}

TEST(SerialRunner, RunsChunksInOrderAndStopsAtAnException) {
  SerialRunner serial;
  std::vector<std::size_t> begins;
  serial.ParallelFor(10, 3, [&](std::size_t b, std::size_t e) {
    begins.push_back(b);
    EXPECT_EQ(e, std::min<std::size_t>(10, b + 3));
  });
  EXPECT_EQ(begins, (std::vector<std::size_t>{0, 3, 6, 9}));
  begins.clear();
  EXPECT_THROW(serial.ParallelFor(10, 1,
                                  [&](std::size_t b, std::size_t) {
                                    begins.push_back(b);
                                    if (b == 4) throw std::runtime_error("4");
                                  }),
               std::runtime_error);
  EXPECT_EQ(begins.size(), 5u);
}

TEST(ThreadPool, ParallelForAllocatesNothing) {
  ThreadPool pool(4);
  std::atomic<std::size_t> sum{0};
  auto fn = [&](std::size_t b, std::size_t e) { sum.fetch_add(e - b, std::memory_order_relaxed); };
  pool.ParallelFor(1000, 10, fn);  // warm-up: the workers are started and waiting
  const test::AllocationCounter count;
  for (int i = 0; i < 2000; ++i) {
    pool.ParallelFor(1000, 10, fn);
    pool.ParallelFor(3, 1, fn);
  }
  EXPECT_EQ(count.allocations(), 0u);
  EXPECT_EQ(sum.load(), 2001u * 1000u + 2000u * 3u);
  // The counter does count: a vector allocates.
  const test::AllocationCounter check;
  std::vector<int> v(10);
  EXPECT_GE(check.allocations(), 1u);
}

}  // namespace
}  // namespace exo::core
