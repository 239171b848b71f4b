// The raw frame dump (.dtraw, little-endian) of one camera, written by FrameRecorder
// (firmware/frame_recorder.h, drivetok --record DIR) and played by ReplaySource
// (firmware/replay_source.h) through DtrawReader (firmware/dtraw_reader.h):
//   header, 64 bytes: "DTRAW\0\0\0", u32 version = 1, u32 header_bytes = 64, u32 format
//     (PixelFormat), u32 width, u32 height, u32 stride[2], u32 matrix (YuvMatrix),
//     u32 plane1_offset, u32 record_bytes, u32 frame_bytes, u32 reserved[3] = 0
//   then records of record_bytes (a multiple of 64): u64 capture_timestamp_ns,
//     u64 sequence, 48 zero bytes, then the frame: plane 0 (image_plane_bytes), plane 1
//     at plane1_offset from the frame's start (NV12), zero padding.
// Every size is computed in 64 bits and must fit its u32 field and kMaxDtrawRecordBytes:
// a header whose layout implies more (a huge stride) is refused, never truncated.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/core/status.h"
#include "runtime/kernels/ref/preprocess.h"

namespace dtrt {

struct DtrawHeader {
  char magic[8];
  uint32_t version, header_bytes, format, width, height, stride[2], matrix, plane1_offset, record_bytes, frame_bytes;
  uint32_t reserved[3];
};
static_assert(sizeof(DtrawHeader) == 64, "DtrawHeader is a file format");

// One record may hold at most 1 GiB (a 16384x16384 RGB24 frame is 768 MiB).
constexpr uint64_t kMaxDtrawRecordBytes = uint64_t{1} << 30;

// The header for frames of this layout; kInvalidArgument when the layout is invalid or a
// record would exceed kMaxDtrawRecordBytes.
Status make_dtraw_header(const ImageLayout& layout, DtrawHeader* out);
// Every field checked; *layout is the stream the file holds.
Status parse_dtraw_header(const uint8_t* bytes, size_t size, ImageLayout* layout, DtrawHeader* out);

}  // namespace dtrt
