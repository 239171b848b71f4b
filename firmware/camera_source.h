// Camera sources: what the frame loop needs from a camera stream, whatever delivers it
// (docs/cameras.md). One interface; the kinds are rows of one table
// (firmware/camera_registry.cc: v4l2, libcamera, synthetic, replay), each made by a
// function in the source's own file.
//
// Life cycle, all from one thread:  open() → start() → { next_frame() → release() }* → stop().
// open() negotiates the stream and fixes layout(); start() maps every buffer and starts
// streaming; after that nothing allocates. A frame is referenced where it lies (the
// driver's mmap'ed buffer, the mapped dump file, the render buffer) until release().
//
// What a source is asked for is a CameraSpec (firmware/camera_spec.h).
#pragma once
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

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
  // A replayed recording: the frame's own capture time and sequence as recorded. Frame sync
  // runs on timestamp_ns (the replay clock, so it behaves as live); the published tokens
  // carry these (docs/cameras.md "replay").
  bool recorded = false;
  uint64_t recorded_ns = 0, recorded_sequence = 0;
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

struct CameraSpec;  // firmware/camera_spec.h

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

// What making a source needs besides its spec. Unless the spec says size=, the synthetic
// source renders the rig camera's image scaled to just cover the model input (the model
// input itself when the aspect ratios agree), and V4L2 and libcamera ask for the rig
// camera's image size.
struct CameraContext {
  RigCamera cam{};                 // the rig camera the source stands for
  uint32_t model_w = 0, model_h = 0;  // the model input
  V4l2Syscalls* v4l2 = nullptr;    // tests: V4L2 system calls of a fake device
};

// One row of the source table (firmware/camera_registry.cc).
using MakeCameraSource = Status (*)(const CameraSpec& spec, const CameraContext& ctx,
                                    std::unique_ptr<CameraSource>* out);
struct CameraSourceKind {
  const char* name;  // the spec's KIND: "v4l2"
  const char* arg;   // what follows ':' ("/dev/videoN"); null: the kind takes no argument
  const char* keys;  // the option keys it takes, comma separated: "fmt,size,fps,buffers"
  const char* help;  // one line for the usage text
  MakeCameraSource make;
};

}  // namespace dtrt
