// tests/alloc_counter.h — counts the process's operator new calls (alloc_counter.cpp replaces the
// global operator new and delete of every test executable), so a test can check that a runtime
// call allocates nothing:
//   exo::test::AllocationCounter count;
//   job.Run();
//   EXPECT_EQ(count.allocations(), 0u);
// Counts every thread (a pool's workers too). Eigen's dynamic matrices allocate through malloc,
// not operator new; the runtime kernels use fixed-size Eigen types only.
#pragma once

#include <cstddef>

namespace exo::test {

/// operator new calls so far in this process, on every thread.
std::size_t AllocationCount();

/// The operator new calls made since it was constructed.
class AllocationCounter {
 public:
  AllocationCounter() : start_(AllocationCount()) {}
  std::size_t allocations() const { return AllocationCount() - start_; }

 private:
  std::size_t start_;
};

}  // namespace exo::test
