#include "firmware/dtraw.h"

#include <cstring>

#include "firmware/camera_source.h"

namespace dtrt {

namespace {

constexpr char kDtrawMagic[8] = {'D', 'T', 'R', 'A', 'W', '\0', '\0', '\0'};
constexpr uint32_t kDtrawVersion = 1;

uint64_t align64(uint64_t n) { return (n + 63) / 64 * 64; }

// Plane p's bytes in 64 bits (image_plane_bytes in size_t would wrap on a 32-bit target).
uint64_t plane_bytes64(const ImageLayout& l, int p) {
  if (p >= image_plane_count(l)) return 0;
  const uint64_t rows = p == 0 ? l.height : (l.height + 1) / 2;
  const uint64_t row = default_stride(l.format, l.width, p);
  return static_cast<uint64_t>(l.stride[p]) * (rows - 1) + row;
}

}  // namespace

Status make_dtraw_header(const ImageLayout& l, DtrawHeader* out) {
  DTRT_RETURN_IF_ERROR(validate_image_layout(l));
  // Strides and heights are u32 and at most 16384 rows: every product below fits in 64 bits.
  const uint64_t b0 = plane_bytes64(l, 0), b1 = plane_bytes64(l, 1);
  const uint64_t plane1_offset = b1 ? align64(b0) : 0;
  const uint64_t frame_bytes = b1 ? plane1_offset + b1 : b0;
  const uint64_t record_bytes = align64(64 + frame_bytes);
  if (record_bytes > kMaxDtrawRecordBytes)
    return make_status(StatusCode::kInvalidArgument, "raw dump: %s %ux%u with strides %u/%u needs %llu bytes per frame, "
                       "more than %llu", pixel_format_name(l.format), l.width, l.height, l.stride[0], l.stride[1],
                       static_cast<unsigned long long>(record_bytes), static_cast<unsigned long long>(kMaxDtrawRecordBytes));
  DtrawHeader h;
  std::memset(&h, 0, sizeof h);
  std::memcpy(h.magic, kDtrawMagic, 8);
  h.version = kDtrawVersion;
  h.header_bytes = 64;
  h.format = static_cast<uint32_t>(l.format);
  h.width = l.width, h.height = l.height;
  h.stride[0] = l.stride[0], h.stride[1] = l.stride[1];
  h.matrix = static_cast<uint32_t>(l.matrix);
  h.plane1_offset = static_cast<uint32_t>(plane1_offset);  // all three < 2^30, checked above
  h.frame_bytes = static_cast<uint32_t>(frame_bytes);
  h.record_bytes = static_cast<uint32_t>(record_bytes);
  *out = h;
  return Status::Ok();
}

Status parse_dtraw_header(const uint8_t* bytes, size_t size, ImageLayout* layout, DtrawHeader* out) {
  if (size < 64) return make_status(StatusCode::kInvalidArgument, "raw dump: %zu bytes, shorter than the 64-byte header", size);
  DtrawHeader h;
  std::memcpy(&h, bytes, 64);
  if (std::memcmp(h.magic, kDtrawMagic, 8) != 0) return make_status(StatusCode::kInvalidArgument, "raw dump: bad magic (not a .dtraw file)");
  if (h.version != kDtrawVersion) return make_status(StatusCode::kUnsupported, "raw dump: version %u (this build reads 1)", h.version);
  if (h.header_bytes != 64 || h.reserved[0] || h.reserved[1] || h.reserved[2])
    return make_status(StatusCode::kInvalidArgument, "raw dump: bad header_bytes or reserved fields");
  if (h.format > static_cast<uint32_t>(PixelFormat::kBGR24) || h.matrix > static_cast<uint32_t>(YuvMatrix::kBt709Full))
    return make_status(StatusCode::kInvalidArgument, "raw dump: unknown format %u or matrix %u", h.format, h.matrix);
  ImageLayout l;
  l.format = static_cast<PixelFormat>(h.format);
  l.width = h.width, l.height = h.height;
  l.stride[0] = h.stride[0], l.stride[1] = h.stride[1];
  l.matrix = static_cast<YuvMatrix>(h.matrix);
  DtrawHeader want;
  DTRT_RETURN_IF_ERROR(make_dtraw_header(l, &want));
  if (h.plane1_offset != want.plane1_offset || h.frame_bytes != want.frame_bytes || h.record_bytes != want.record_bytes)
    return make_status(StatusCode::kInvalidArgument, "raw dump: record sizes do not match the layout %s %ux%u",
                       pixel_format_name(l.format), l.width, l.height);
  *layout = l;
  *out = h;
  return Status::Ok();
}

}  // namespace dtrt
