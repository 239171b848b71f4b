// The drivetok frame loop as a function, so that tests can run the real program in their
// own process (tests/camera/dt_test_loop_alloc_main.cc counts its heap calls) while
// firmware/drivetok_main.cc is a one-line main. Options: drivetok --help (firmware/drivetok_args.h).
#pragma once
#include <cstdint>
#include <memory>

namespace dtrt {

struct V4l2Syscalls;
class CameraSource;
class TokenSink;

struct DrivetokHooks {
  void* ctx = nullptr;
  // After every source is streaming, the tokenizer is initialised and the sinks are
  // open: from here to `finished` the loop must not touch the heap.
  void (*started)(void* ctx) = nullptr;
  void (*finished)(void* ctx, long frame_sets) = nullptr;  // after the last set, before shutdown
  V4l2Syscalls* v4l2 = nullptr;  // non-null: V4L2 sources use these system calls (a fake device)
  // Fault injection (tests/soak): each camera's source once it is open, and each sink once
  // it is open, may be replaced by a wrapper that forwards to it (at start-up, before
  // `started`).
  void (*wrap_source)(void* ctx, uint32_t camera, std::unique_ptr<CameraSource>* source) = nullptr;
  void (*wrap_sink)(void* ctx, std::unique_ptr<TokenSink>* sink) = nullptr;
  void (*set_starting)(void* ctx, long set) = nullptr;  // before each frame set is collected
};

// Exit status: 0 ok, 1 error, 2 usage, 3 no frame set could be tokenised (every camera
// stalled for the whole run).
int drivetok_main(int argc, char** argv, const DrivetokHooks* hooks = nullptr);

}  // namespace dtrt
