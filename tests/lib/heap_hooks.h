// Heap-call counting for test programs: replaces the process's malloc family and
// operator new/delete (symbol interposition) with wrappers around glibc's allocator that
// count calls while heap_counting(true). Include in exactly one file of a program.
// Not usable under AddressSanitizer, which owns malloc itself.
#pragma once
#include <malloc.h>

#include <atomic>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <new>

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace heap_hooks {
inline std::atomic<bool> g_counting{false};
inline std::atomic<long> g_calls{0};
inline void note() {
  if (g_counting.load(std::memory_order_relaxed)) g_calls.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace heap_hooks
using heap_hooks::note;

// Start or stop counting; returns the calls counted since the last call and resets.
inline long heap_counting(bool on) {
  heap_hooks::g_counting = on;
  return heap_hooks::g_calls.exchange(0);
}

// The counter must be able to see a call, or a count of zero would mean nothing: one
// malloc must count as one. Prints why and returns false when it does not.
inline bool heap_counter_sees_calls(const char* who) {
  heap_counting(true);
  void* probe = std::malloc(16);
  const long calls = heap_counting(false);
  std::free(probe);
  if (calls != 1) std::fprintf(stderr, "%s: the malloc hook does not count (saw %ld calls for one malloc)\n", who, calls);
  return calls == 1;
}

extern "C" {
void* malloc(size_t n) { note(); return __libc_malloc(n); }
void* calloc(size_t a, size_t b) { note(); return __libc_calloc(a, b); }
void* realloc(void* p, size_t n) { note(); return __libc_realloc(p, n); }
void free(void* p) { if (p) note(); __libc_free(p); }
void* memalign(size_t a, size_t n) { note(); return __libc_memalign(a, n); }
void* aligned_alloc(size_t a, size_t n) { note(); return __libc_memalign(a, n); }
int posix_memalign(void** out, size_t a, size_t n) {
  note();
  *out = __libc_memalign(a, n);
  return *out ? 0 : 12;
}
}
void* operator new(size_t n) { note(); void* p = __libc_malloc(n ? n : 1); if (!p) std::abort(); return p; }
void* operator new[](size_t n) { note(); void* p = __libc_malloc(n ? n : 1); if (!p) std::abort(); return p; }
void operator delete(void* p) noexcept { if (p) note(); __libc_free(p); }
void operator delete[](void* p) noexcept { if (p) note(); __libc_free(p); }
void operator delete(void* p, size_t) noexcept { if (p) note(); __libc_free(p); }
void operator delete[](void* p, size_t) noexcept { if (p) note(); __libc_free(p); }

