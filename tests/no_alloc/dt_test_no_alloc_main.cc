// Counts heap calls made while the runtime plans, inits and runs 10 frames.
// The process's malloc family is replaced (symbol interposition) by counting wrappers
// around glibc's own allocator; operator new/delete go through malloc/free in libstdc++,
// and are also replaced here to be sure. Loading the model file and the rig (host work)
// happens before counting starts.
//   dt-test-no-alloc MODEL.dtm RIG.json
#include <malloc.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "firmware/rig_file.h"
#include "tools/common/host_runtime.h"

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_calls{0};
inline void note() {
  if (g_counting.load(std::memory_order_relaxed)) g_calls.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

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

using namespace dtrt;

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: dt-test-no-alloc MODEL.dtm RIG.json\n");
    return 2;
  }
  HostModel model;
  Rig rig;
  Status s = load_model(argv[1], &model);
  if (s.ok()) s = load_rig_file(argv[2], &rig);
  if (!s.ok()) {
    std::fprintf(stderr, "no-alloc: %s\n", s.message);
    return 1;
  }
  // Caller-side memory, made before counting: the tokenizer object and the arena.
  static Tokenizer tok;
  size_t need = 0;
  if (!(s = required_arena_bytes(model.file.config, TokenizerOptions(), &need)).ok()) return 1;
  uint8_t* arena = static_cast<uint8_t*>(std::malloc(need));
  std::memset(arena, 0, need);

  // The counter must be able to see a call, or a zero below would mean nothing.
  g_counting = true;
  void* probe = std::malloc(16);
  g_counting = false;
  std::free(probe);
  if (g_calls.load() != 1) {
    std::fprintf(stderr, "no-alloc: the malloc hook does not count (saw %ld calls for one malloc)\n", g_calls.load());
    return 1;
  }
  g_calls = 0;

  g_counting = true;
  s = tok.init(model.file, rig, arena, need, TokenizerOptions());
  const long init_calls = g_calls.exchange(0);
  long frame_calls = 0;
  for (int f = 0; f < 10 && s.ok(); ++f) {
    float* in = tok.input().f32();
    for (int64_t i = 0; i < tok.input().numel(); ++i) in[i] = static_cast<float>((i * 7 + f) % 13) * 0.1f - 0.6f;
    s = tok.run();
  }
  frame_calls = g_calls.exchange(0);
  g_counting = false;
  if (!s.ok()) {
    std::fprintf(stderr, "no-alloc: %s\n", s.message);
    return 1;
  }
  std::printf("no-alloc: %s preset: heap calls during init %ld, during 10 frames %ld\n", model.file.config.preset,
              init_calls, frame_calls);
  std::free(arena);
  return init_calls == 0 && frame_calls == 0 ? 0 : 1;
}
