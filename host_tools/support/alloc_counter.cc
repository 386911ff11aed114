// The process-wide allocator interposition behind alloc_counter.h.
#include "support/alloc_counter.h"

#include <atomic>
#include <cstdlib>
#include <new>

namespace {
std::atomic<long> g_allocs{0};
std::atomic<bool> g_counting{false};
void note() {
  if (g_counting.load(std::memory_order_relaxed)) {
    g_allocs.fetch_add(1, std::memory_order_relaxed);
  }
}
}  // namespace

namespace cutbox::alloc_counter {
void reset() noexcept { g_allocs = 0; }
void set_counting(bool on) noexcept { g_counting = on; }
long count() noexcept { return g_allocs.load(); }
}  // namespace cutbox::alloc_counter

extern "C" void* __libc_malloc(std::size_t);               // NOLINT(bugprone-reserved-identifier)
extern "C" void* __libc_calloc(std::size_t, std::size_t);  // NOLINT(bugprone-reserved-identifier)
extern "C" void* __libc_realloc(void*, std::size_t);       // NOLINT(bugprone-reserved-identifier)
extern "C" void __libc_free(void*);                        // NOLINT(bugprone-reserved-identifier)

// Interpose the C allocator: every malloc in the process goes through here.
extern "C" void* malloc(std::size_t n) {  // NOLINT
  note();
  return __libc_malloc(n);
}
extern "C" void* calloc(std::size_t a, std::size_t b) {  // NOLINT
  note();
  return __libc_calloc(a, b);
}
extern "C" void* realloc(void* p, std::size_t n) {  // NOLINT
  note();
  return __libc_realloc(p, n);
}
void* operator new(std::size_t n) {
  note();
  void* p = __libc_malloc(n == 0 ? 1 : n);
  if (p == nullptr) {
    throw std::bad_alloc();
  }
  return p;
}
void* operator new[](std::size_t n) { return operator new(n); }
// __libc_free is exact (calling std::free here trips -Wmismatched-new-delete).
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __libc_free(p); }
