// Allocation counter for zero-allocation checks: linking alloc_counter.cc
// interposes malloc, calloc, realloc and the global operator new/delete of the
// whole process, and counts every allocation made while counting is on.
// Used by tests/unit/alloc_test.cc, tests/unit/loop_alloc_test.cc and
// cutbox-soak. Not with the sanitizers: they replace the allocator themselves.
#pragma once

namespace cutbox::alloc_counter {

/// Zeroes the count.
void reset() noexcept;
/// Counts allocations from now on (true) or stops counting (false).
void set_counting(bool on) noexcept;
/// Allocations counted since the last reset().
long count() noexcept;

}  // namespace cutbox::alloc_counter
