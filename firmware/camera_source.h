// Camera sources: what the frame loop needs from a camera stream, whatever delivers it
// (docs/cameras.md). One interface, four kinds:
//   v4l2:/dev/videoN     a V4L2 capture device, mmap streaming      (firmware/v4l2_source.h)
//   libcamera:ID         a libcamera camera (Debian's 0.0.3 API)     (firmware/libcamera_source.h)
//   synthetic            the procedural scene rendered for the rig   (firmware/synthetic_source.h)
//   replay:PATH          a recorded raw dump or a directory of PPMs  (firmware/replay_source.h)
//
// Life cycle, all from one thread:  open() → start() → { next_frame() → release() }* → stop().
// open() negotiates the stream and fixes layout(); start() maps every buffer and starts
// streaming; after that nothing allocates. A frame is referenced where it lies (the
// driver's mmap'ed buffer, the mapped dump file, the render buffer) until release().
//
// Source specs: KIND[:ARG][,key=value]...  keys: fmt=YUYV|UYVY|NV12|RGB24|BGR24,
// size=WxH, fps=N, buffers=N (v4l2), loop=0|1 (replay), stall_after=N (synthetic,
// replay: stop delivering after N frames; for fault tests), seed=N (synthetic).
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>

#include "runtime/core/status.h"
#include "runtime/geometry/rig.h"
#include "runtime/kernels/ref/preprocess.h"

namespace dtrt {

uint64_t monotonic_ns();  // CLOCK_MONOTONIC, the clock of V4L2 buffer timestamps

bool parse_pixel_format(const char* name, PixelFormat* out);  // "YUYV", "UYVY", "NV12", "RGB24", "BGR24"
// Tightly packed row bytes of plane p (0 for a plane the format lacks).
uint32_t default_stride(PixelFormat f, uint32_t width, int plane);

struct CameraFrame {
  ImageRef image;             // the planes, where they lie
  uint64_t timestamp_ns = 0;  // capture time, CLOCK_MONOTONIC
  uint64_t sequence = 0;      // the source's frame counter (gaps = frames the driver dropped)
  int32_t buffer = -1;        // the source's buffer slot, for release()
};

enum class FrameWait : uint8_t {
  kFrame,    // *frame is valid until release()
  kTimeout,  // nothing by the deadline
  kEnd,      // the stream has ended for good (a replay without loop)
  kError,    // *error says why; the source may still deliver later (or not)
};

struct CameraStats {
  uint64_t frames = 0;      // delivered by next_frame
  uint64_t used = 0;        // went into a frame set
  uint64_t dropped = 0;     // superseded by a newer frame before a set took them
  uint64_t short_frames = 0;  // fewer bytes than the layout needs: requeued, not delivered
  uint64_t errors = 0;      // buffers the driver flagged as bad, failed calls
  uint64_t interrupted = 0;  // EINTR / EAGAIN retries
  uint64_t seq_gaps = 0;    // frames the driver says it dropped (sequence jumps)
};

// What a source is asked for; each key is optional (0 / false: the source's default).
struct CameraSpec {
  enum Kind : uint8_t { kV4l2, kLibcamera, kSynthetic, kReplay };
  Kind kind = kSynthetic;
  char text[128] = {0};  // the spec as written, for messages
  char arg[112] = {0};   // device path, camera id, replay path
  bool have_format = false;
  PixelFormat format = PixelFormat::kYUYV;
  uint32_t width = 0, height = 0;
  uint32_t fps = 0;
  uint32_t buffers = 0;
  bool loop = false;
  bool have_stall = false;
  uint64_t stall_after = 0;
  bool have_seed = false;
  uint64_t seed = 0;
};
// A malformed spec is kInvalidArgument with a message that quotes it.
Status parse_camera_spec(const char* text, CameraSpec* out);

class CameraSource {
 public:
  virtual ~CameraSource() = default;
  virtual Status open() = 0;
  virtual const ImageLayout& layout() const = 0;  // valid after open()
  virtual Status start() = 0;
  // The next frame not handed out before, waiting until deadline_ns (CLOCK_MONOTONIC;
  // 0: do not wait). Handles EINTR/EAGAIN itself; never blocks past the deadline.
  virtual FrameWait next_frame(uint64_t deadline_ns, CameraFrame* frame, Status* error) = 0;
  virtual void release(const CameraFrame& frame) = 0;
  virtual void stop() = 0;  // idempotent; releases every device resource
  // A descriptor that becomes readable when a frame may be ready (the loop polls all
  // cameras at once), or -1: then next_ready_ns() says when to ask again.
  virtual int wait_fd() const { return -1; }
  virtual uint64_t next_ready_ns() const { return 0; }
  // True when frames are produced when asked (synthetic or replay without fps=): their
  // timestamps say nothing about a camera's phase, so frame sync does not align them.
  virtual bool on_demand() const { return false; }
  // One line for the log: "v4l2 /dev/video0 (vivid) YUYV 640x360 single-planar, 4 buffers".
  virtual void describe(char* buf, size_t n) const = 0;
  CameraStats stats;
};

struct V4l2Syscalls;

// Builds the source for a spec. `cam` is the rig camera it stands for and (model_w,
// model_h) the model input: unless the spec says size=, the synthetic source renders the
// rig camera's image scaled to just cover the model input (the model input itself when
// the aspect ratios agree), and V4L2 and libcamera ask for the rig camera's image size.
// `v4l2` (tests) replaces the V4L2 system calls.
Status make_camera_source(const CameraSpec& spec, const RigCamera& cam, uint32_t model_w, uint32_t model_h,
                          std::unique_ptr<CameraSource>* out, V4l2Syscalls* v4l2 = nullptr);

}  // namespace dtrt
