#include "firmware/frame_recorder.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "host/output_file.h"

namespace dtrt {

Status FrameRecorder::open(const char* path, const ImageLayout& layout) {
  close();
  DTRT_RETURN_IF_ERROR(make_dtraw_header(layout, &h_));
  std::snprintf(path_, sizeof path_, "%s", path);
  fd_ = ::open(path, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) return make_status(StatusCode::kIoError, "cannot create %s: %s", path, std::strerror(errno));
  layout_ = layout;
  frames_ = 0;
  if (!write_all_fd(fd_, &h_, sizeof h_)) return make_status(StatusCode::kIoError, "writing %s: %s", path, std::strerror(errno));
  return Status::Ok();
}

Status FrameRecorder::write(const CameraFrame& frame) {
  if (fd_ < 0) return make_status(StatusCode::kInvalidArgument, "recorder not open");
  static const uint8_t kZeros[64] = {0};
  uint8_t rec[64] = {0};
  for (int i = 0; i < 8; ++i) {
    rec[i] = static_cast<uint8_t>(frame.timestamp_ns >> (8 * i));
    rec[8 + i] = static_cast<uint8_t>(frame.sequence >> (8 * i));
  }
  const size_t b0 = image_plane_bytes(layout_, 0), b1 = image_plane_bytes(layout_, 1);
  if (frame.image.bytes[0] < b0 || (b1 && frame.image.bytes[1] < b1))
    return make_status(StatusCode::kInvalidArgument, "recorder %s: short frame", path_);
  bool ok = write_all_fd(fd_, rec, 64) && write_all_fd(fd_, frame.image.plane[0], b0);
  size_t at = b0;
  if (ok && b1) {
    ok = write_all_fd(fd_, kZeros, h_.plane1_offset - b0) && write_all_fd(fd_, frame.image.plane[1], b1);
    at = h_.plane1_offset + b1;
  }
  for (size_t pad = h_.record_bytes - 64 - at; ok && pad > 0;) {
    const size_t n = pad < 64 ? pad : 64;
    ok = write_all_fd(fd_, kZeros, n);
    pad -= n;
  }
  if (!ok) return make_status(StatusCode::kIoError, "writing %s: %s", path_, std::strerror(errno));
  ++frames_;
  return Status::Ok();
}

void FrameRecorder::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

}  // namespace dtrt
