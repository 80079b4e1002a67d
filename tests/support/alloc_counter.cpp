// Interposes glibc's malloc family in the test executables and forwards to the __libc_ entry points.
#include "support/alloc_counter.hpp"

#include <cstdlib>

#if defined(__SANITIZE_ADDRESS__)
#define KERB_COUNT_ALLOCATIONS 0
#else
#define KERB_COUNT_ALLOCATIONS 1
#endif

namespace {
thread_local std::size_t g_allocations = 0;
}

namespace kerb::test {
bool allocation_counting_enabled() {
  return KERB_COUNT_ALLOCATIONS != 0;
}
std::size_t allocation_count() {
  return g_allocations;
}
}  // namespace kerb::test

#if KERB_COUNT_ALLOCATIONS
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);

void* malloc(std::size_t size) {
  ++g_allocations;
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) {
  ++g_allocations;
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) {
  ++g_allocations;
  return __libc_realloc(p, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) {
  ++g_allocations;
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) {
  ++g_allocations;
  *out = __libc_memalign(alignment, size);
  return *out ? 0 : 12;  // ENOMEM
}
}
#endif
