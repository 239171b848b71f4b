// Replay: recorded frames played back as a camera, for regression runs.
//
//   replay:FILE.dtraw   a raw frame dump (the format below), mapped read-only: frames are
//                       referenced in the mapping, nothing is copied
//   replay:DIR          DIR/frames.dtraw if it exists, else every DIR/*.ppm (binary P6,
//                       maxval 255, all the same size) in name order as RGB24 frames,
//                       read once at open()
// Options: fps=N (default: on demand, one frame whenever asked), loop=1 (start again at
// the end; otherwise the stream ends: FrameWait::kEnd), stall_after=N.
// Delivered frames are stamped with the replay clock (CLOCK_MONOTONIC now, or the fps
// schedule), not the recorded time, so that frame sync works the same as live.
//
// The raw dump (.dtraw, little-endian), written by FrameRecorder (drivetok --record DIR):
//   header, 64 bytes: "DTRAW\0\0\0", u32 version = 1, u32 header_bytes = 64, u32 format
//     (PixelFormat), u32 width, u32 height, u32 stride[2], u32 matrix (YuvMatrix),
//     u32 plane1_offset, u32 record_bytes, u32 frame_bytes, u32 reserved[3] = 0
//   then records of record_bytes (a multiple of 64): u64 capture_timestamp_ns,
//     u64 sequence, 48 zero bytes, then the frame: plane 0 (image_plane_bytes), plane 1
//     at plane1_offset from the frame's start (NV12), zero padding.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "firmware/camera_source.h"

namespace dtrt {

struct DtrawHeader {
  char magic[8];
  uint32_t version, header_bytes, format, width, height, stride[2], matrix, plane1_offset, record_bytes, frame_bytes;
  uint32_t reserved[3];
};
static_assert(sizeof(DtrawHeader) == 64, "DtrawHeader is a file format");

// The header for frames of this layout.
DtrawHeader dtraw_header(const ImageLayout& layout);
// Every field checked; *layout is the stream the file holds.
Status parse_dtraw_header(const uint8_t* bytes, size_t size, ImageLayout* layout, DtrawHeader* out);

// Writes frames of one camera to a .dtraw file with write(2): no allocation per frame.
class FrameRecorder {
 public:
  ~FrameRecorder() { close(); }
  Status open(const char* path, const ImageLayout& layout);
  Status write(const CameraFrame& frame);
  void close();
  uint64_t frames() const { return frames_; }

 private:
  int fd_ = -1;
  DtrawHeader h_{};
  ImageLayout layout_;
  uint64_t frames_ = 0;
  char path_[256] = {0};
};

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
  void release(const CameraFrame&) override {}  // frames stay in the mapping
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
  // A .dtraw mapping, or the PPM frames read into `ppm_`.
  void* map_ = nullptr;
  size_t map_bytes_ = 0;
  std::vector<uint8_t> ppm_;
  const uint8_t* first_ = nullptr;  // frame 0
  size_t record_bytes_ = 0, frame_offset_ = 0, plane1_offset_ = 0;
  uint64_t n_frames_ = 0;
  bool from_ppm_ = false;
  bool started_ = false;
  uint64_t t0_ = 0, period_ns_ = 0, next_ = 0, delivered_ = 0;
};

}  // namespace dtrt
