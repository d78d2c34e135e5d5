// The counting global allocator of the rig tests (rig/allocation_counter.h): while counting is on,
// every operator new on any thread adds one. It lives in the offline rig test executable, with the
// tests that use it (rig_test_util.h is what puts this file there).
#include <atomic>
#include <cstdlib>
#include <new>

#include "rig/allocation_counter.h"
#include "rig/rig_test_util.h"

namespace exo::test {
std::atomic<bool> g_count_allocations{false};
std::atomic<long> g_allocations{0};
}  // namespace exo::test

void* operator new(std::size_t n) {
  if (exo::test::g_count_allocations.load(std::memory_order_relaxed)) exo::test::g_allocations.fetch_add(1);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

