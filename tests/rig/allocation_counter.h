// tests/rig/allocation_counter.h — counts operator new calls while a scope is alive.
#pragma once

#include <atomic>

namespace exo::test {

extern std::atomic<bool> g_count_allocations;
extern std::atomic<long> g_allocations;

/// Counts every allocation (any thread) from construction to count().
class AllocationCounter {
 public:
  AllocationCounter() {
    g_allocations.store(0);
    g_count_allocations.store(true);
  }
  ~AllocationCounter() { g_count_allocations.store(false); }
  long count() const { return g_allocations.load(); }
};

}  // namespace exo::test
