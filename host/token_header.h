// The 64-byte little-endian header of a scene-token file (.dtt, docs/formats.md) and of
// every slot of the shared-memory ring: the struct, its checks and its explicit
// (de)serialisation. Plain code: no allocation, no exceptions, so the ECU image
// (firmware/embedded/) uses it too; the file reading and writing is host/token_file.h.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/core/status.h"
#include "runtime/core/tensor.h"

namespace dtrt {

// Version 2 added frame_ok (offset 56, where version 1 has a reserved zero word); readers
// take both, a version-1 header reading as frame_ok = 1.
constexpr uint32_t kTokenFileVersion = 2;
constexpr uint32_t kTokenFileOldestVersion = 1;
constexpr uint32_t kTokenHeaderBytes = 64;

struct TokenFileHeader {
  char magic[8] = {'D', 'T', 'T', 'O', 'K', 'E', 'N', '\0'};  // "DTTOKEN\0"
  uint32_t version = kTokenFileVersion;
  uint32_t header_bytes = kTokenHeaderBytes;
  uint64_t frame_id = 0;
  uint64_t capture_timestamp_ns = 0;
  uint32_t camera_valid = 0;  // bit c set: camera c delivered this frame (c < kMaxCams)
  uint32_t dtype = static_cast<uint32_t>(DType::kF32);  // dtrt::DType: F32, BF16 or I8
  float scale = 1.0f;         // value = stored · scale for I8; exactly 1.0 for F32 / BF16
  uint32_t grid_h = 32, grid_w = 32;
  uint32_t channels = 0;      // C, the token width (c_tok)
  uint32_t frame_ok = 1;      // 1: every token finite; 0: a per-frame fault (non-finite tokens), do not use
  uint32_t reserved = 0;      // must be zero
};
static_assert(sizeof(TokenFileHeader) == 64, "TokenFileHeader is a file format");

// Bytes of the payload the header describes (grid_h·grid_w·channels·dtype size), or 0 if
// the header is invalid.
size_t token_payload_bytes(const TokenFileHeader& h);

// Every field: magic, version, header_bytes, dtype (F32/BF16/I8), scale, grid 32×32,
// channels in [1, 65536], camera_valid bits below kMaxCams, frame_ok 0 or 1 (1 in version
// 1), reserved zero. Returns
// kInvalidArgument (malformed) or kUnsupported (newer version, non-token dtype) with a
// message naming the field; file readers add kIoError and kShapeMismatch (channels).
Status validate_token_header(const TokenFileHeader& h);

// Explicit little-endian (de)serialisation of the 64 header bytes.
void encode_token_header(const TokenFileHeader& h, uint8_t out[64]);
// Decodes and validates; `size` is the number of bytes available at `bytes`.
Status decode_token_header(const uint8_t* bytes, size_t size, TokenFileHeader* out);

}  // namespace dtrt
