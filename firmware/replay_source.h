// Replay: recorded frames played back as a camera, for regression runs.
//
//   replay:FILE.dtraw   a raw frame dump (firmware/dtraw.h) read with pread through
//                       DtrawReader (firmware/dtraw_reader.h) into one of kReplayBuffers
//                       buffers made at open(): a file that shrinks while it plays is an
//                       error for that frame and then a shorter stream, never SIGBUS; a
//                       partial last frame is left out with a warning
//   replay:DIR          DIR/frames.dtraw if it exists, else every DIR/*.ppm (binary P6,
//                       maxval 255, all the same size) in name order as RGB24 frames,
//                       read once at open()
// Options: fps=N (default: on demand, one frame whenever asked), loop=1 (start again at
// the end; otherwise the stream ends: FrameWait::kEnd), stall_after=N.
// Delivered frames are stamped with the replay clock (CLOCK_MONOTONIC now, or the fps
// schedule), not the recorded time, so that frame sync works the same as live.
//
// FrameRecorder (firmware/frame_recorder.h) writes the dumps.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "firmware/camera_source.h"
#include "firmware/dtraw_reader.h"

namespace dtrt {

struct ReplayOptions {
  char path[112] = {0};
  uint32_t fps = 0;
  bool loop = false;
  uint64_t stall_after = UINT64_MAX;
};

class ReplaySource final : public CameraSource {
 public:
  explicit ReplaySource(const ReplayOptions& opts) : opts_(opts) {}
  ~ReplaySource() override;
  Status open() override;
  const ImageLayout& layout() const override { return layout_; }
  Status start() override;
  FrameWait next_frame(uint64_t deadline_ns, CameraFrame* frame, Status* error) override;
  void release(const CameraFrame& frame) override;
  void stop() override;
  uint64_t next_ready_ns() const override;
  bool on_demand() const override { return opts_.fps == 0; }
  void describe(char* buf, size_t n) const override;
  uint64_t frame_count() const { return n_frames_; }

 private:
  Status open_dtraw(const char* file);
  Status open_ppm_dir(const char* dir);

  ReplayOptions opts_;
  ImageLayout layout_;
  FrameWait next_dtraw_frame(uint64_t k, uint64_t stamp, CameraFrame* frame, Status* error);
  void fill_frame(const uint8_t* data, uint64_t k, uint64_t stamp, int32_t buffer, CameraFrame* frame);

  // A .dtraw read frame by frame into buffers_ (frame sync holds at most a candidate and
  // a newer frame per camera: three buffers always leave one free), or the PPM frames
  // read into `ppm_`.
  static constexpr int kReplayBuffers = 3;
  DtrawReader reader_;
  std::vector<uint8_t> buffers_;
  bool in_use_[kReplayBuffers] = {};
  std::vector<uint8_t> ppm_;
  const uint8_t* first_ = nullptr;  // frame 0
  size_t record_bytes_ = 0, plane1_offset_ = 0;  // bytes per buffered frame; plane 1 within it
  uint64_t n_frames_ = 0;
  bool from_ppm_ = false;
  bool started_ = false;
  uint64_t t0_ = 0, period_ns_ = 0, next_ = 0, delivered_ = 0;
};

// The registry's make for "replay:PATH" (firmware/camera_registry.h).
Status make_replay_source(const CameraSpec& spec, const CameraContext& ctx, std::unique_ptr<CameraSource>* out);

}  // namespace dtrt
