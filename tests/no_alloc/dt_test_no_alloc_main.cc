// Counts heap calls made while the runtime inits and runs 10 frames (tests/lib/heap_hooks.h
// replaces the malloc family and operator new/delete with counting wrappers). Loading the
// model file and the rig (host work) happens before counting starts.
//   dt-test-no-alloc MODEL.dtm RIG.json
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "firmware/rig_file.h"
#include "tools/common/host_runtime.h"

#include "tests/lib/heap_hooks.h"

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
  heap_counting(true);
  void* probe = std::malloc(16);
  const long probe_calls = heap_counting(false);
  std::free(probe);
  if (probe_calls != 1) {
    std::fprintf(stderr, "no-alloc: the malloc hook does not count (saw %ld calls for one malloc)\n", probe_calls);
    return 1;
  }

  heap_counting(true);
  s = tok.init(model.file, rig, arena, need, TokenizerOptions());
  const long init_calls = heap_counting(true);
  long frame_calls = 0;
  for (int f = 0; f < 10 && s.ok(); ++f) {
    float* in = tok.input().f32();
    for (int64_t i = 0; i < tok.input().numel(); ++i) in[i] = static_cast<float>((i * 7 + f) % 13) * 0.1f - 0.6f;
    s = tok.run();
  }
  frame_calls = heap_counting(false);
  if (!s.ok()) {
    std::fprintf(stderr, "no-alloc: %s\n", s.message);
    return 1;
  }
  std::printf("no-alloc: %s preset: heap calls during init %ld, during 10 frames %ld\n", model.file.config.preset,
              init_calls, frame_calls);
  std::free(arena);
  return init_calls == 0 && frame_calls == 0 ? 0 : 1;
}
