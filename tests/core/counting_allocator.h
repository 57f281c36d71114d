// A global allocator that counts every allocation and the bytes asked for, for the steady-state
// allocation tests and the decoder's budget test. Every global operator new is counted; in builds
// without ASan, malloc / calloc / realloc are counted too (Eigen allocates with malloc); under
// ASan, bytes are counted by its malloc hook, which sees every allocation. Include it in exactly
// one file of an executable of its own, since replacing the global allocator affects everything
// linked with it.
#pragma once

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>

namespace {
std::atomic<int64_t> g_allocations{0};
std::atomic<int64_t> g_allocated_bytes{0};
}  // namespace

// Allocations so far in this process.
inline int64_t AllocationCount() { return g_allocations.load(); }
// Bytes asked for by every allocation so far (never decreases: an upper bound of the peak).
inline int64_t AllocatedBytes() { return g_allocated_bytes.load(); }

#if defined(__SANITIZE_ADDRESS__)
extern "C" int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*,
                                                                             size_t),
                                                         void (*free_hook)(const volatile void*));
namespace {
void CountBytesHook(const volatile void*, size_t n) {
  g_allocated_bytes.fetch_add(static_cast<int64_t>(n), std::memory_order_relaxed);
}
[[maybe_unused]] const int g_bytes_hook =
    __sanitizer_install_malloc_and_free_hooks(&CountBytesHook, nullptr);
}  // namespace
#define FADELINK_COUNT_BYTES(n) static_cast<void>(n)
#else
#define FADELINK_COUNT_BYTES(n) \
  g_allocated_bytes.fetch_add(static_cast<int64_t>(n), std::memory_order_relaxed)
#endif

#if !defined(__SANITIZE_ADDRESS__)
extern "C" void* __libc_malloc(size_t);
#define FADELINK_RAW_MALLOC __libc_malloc
#else
#define FADELINK_RAW_MALLOC std::malloc
#endif

void* operator new(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  FADELINK_COUNT_BYTES(n);
  if (void* p = FADELINK_RAW_MALLOC(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n) { return operator new(n); }
void* operator new(size_t n, std::align_val_t a) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  FADELINK_COUNT_BYTES(n);
  const size_t al = static_cast<size_t>(a);
  if (void* p = std::aligned_alloc(al, (n + al - 1) / al * al)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n, std::align_val_t a) { return operator new(n, a); }
// Every form is replaced, nothrow included, so no allocation and release pair mixes ours with
// the runtime's (ASan checks that they match).
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  try {
    return operator new(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](size_t n, const std::nothrow_t& t) noexcept { return operator new(n, t); }
void* operator new(size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  try {
    return operator new(n, a);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](size_t n, std::align_val_t a, const std::nothrow_t& t) noexcept {
  return operator new(n, a, t);
}
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { std::free(p); }

#if !defined(__SANITIZE_ADDRESS__)
// glibc's own entry points; ours interpose for the whole process (shared libraries included).
extern "C" {
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* malloc(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  FADELINK_COUNT_BYTES(n);
  return __libc_malloc(n);
}
void* calloc(size_t n, size_t m) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  FADELINK_COUNT_BYTES(n * m);
  return __libc_calloc(n, m);
}
void* realloc(void* p, size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  FADELINK_COUNT_BYTES(n);
  return __libc_realloc(p, n);
}
}
#endif
