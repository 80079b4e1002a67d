// Counts heap allocations (every malloc-family call, so Eigen's and the standard library's alike),
// so tests can assert that a hot loop allocates nothing (a Drake-style guard).
#pragma once

#include <cstddef>

namespace kerb::test {

/// True when allocations are counted (not under AddressSanitizer, which owns malloc itself).
bool allocation_counting_enabled();

/// Number of malloc-family calls made by this thread since the program started.
std::size_t allocation_count();

/// Counts allocations between construction and count().
class AllocationGuard {
 public:
  AllocationGuard() : start_(allocation_count()) {}
  /// Allocations made by this thread since construction.
  std::size_t count() const { return allocation_count() - start_; }

 private:
  std::size_t start_;
};

}  // namespace kerb::test
