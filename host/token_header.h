// The 64-byte little-endian header of a scene-token file (.dtt, docs/formats.md) and of
// every slot of the shared-memory ring: the struct, its checks and its explicit
// (de)serialisation. Plain code: no allocation, no exceptions, so the ECU image
// (firmware/embedded/) uses it too; the file reading and writing is host/token_file.h.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/core/config.h"
#include "runtime/core/status.h"
#include "runtime/core/tensor.h"

namespace dtrt {

// Version 2 added frame_ok (offset 56, where version 1 has a reserved zero word); readers
// take both, a version-1 header reading as frame_ok = 1. Version 3 (a token file with
// provenance) is the same 64 bytes followed by a 512-byte TokenProvenance block, the
// payload starting at header_bytes = 576. The 64 bytes alone are version 2: what the
// shared-memory ring and the ECU image carry.
constexpr uint32_t kTokenFileVersion = 3;        // the newest version readers take
constexpr uint32_t kTokenFileOldestVersion = 1;
constexpr uint32_t kTokenFrameHeaderVersion = 2;  // the 64-byte header without provenance
constexpr uint32_t kTokenProvenanceVersion = 3;   // 64 bytes + provenance
constexpr uint32_t kTokenHeaderBytes = 64;
constexpr uint32_t kTokenProvenanceBytes = 512;
constexpr uint32_t kTokenProvenanceHeaderBytes = kTokenHeaderBytes + kTokenProvenanceBytes;  // 576

struct TokenFileHeader {
  char magic[8] = {'D', 'T', 'T', 'O', 'K', 'E', 'N', '\0'};  // "DTTOKEN\0"
  uint32_t version = kTokenFrameHeaderVersion;  // 3 when a TokenProvenance follows
  uint32_t header_bytes = kTokenHeaderBytes;    // 64; 576 in version 3 (where the payload starts)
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

// Where a frame set's tokens came from (version 3, docs/formats.md "Provenance"): enough to
// join the tokens back to their source — the sample, each camera's capture time — and to
// the exact model and rig that made them.
enum class TokenSource : uint32_t { kLive = 0, kRecording = 1, kDataset = 2, kSynthetic = 3 };
enum class TokenClock : uint32_t { kMonotonic = 0, kUnixEpoch = 1 };  // of the timestamps
// The model's precision as dt-quant --precision names it (an int8 model keeps some bf16 and fp32
// layers by its precision rules, docs/quantization.md): the model hash names the exact file.
enum class ModelPrecision : uint32_t { kF32 = 0, kBF16 = 1, kI8 = 2 };
const char* token_source_name(uint32_t s);      // "live", "recording", "dataset", "synthetic", "?"
const char* token_clock_name(uint32_t c);       // "monotonic", "unix-epoch", "?"
const char* model_precision_name(uint32_t p);   // "fp32", "bf16", "int8", "?"

struct ProvenanceCamera {
  char name[32];          // the rig camera's name (nuScenes: the channel), NUL-terminated
  uint64_t timestamp_ns;  // its frame's capture time; 0 for a camera not in the set
};

struct TokenProvenance {
  uint32_t source = 0;     // TokenSource
  uint32_t n_cams = 0;     // cameras described: the rig's camera count, 1..kMaxCams
  uint32_t precision = 0;  // ModelPrecision of the model's weights
  uint32_t clock = 0;      // TokenClock of every timestamp (and of the header's capture time)
  char sample_id[64] = {};          // nuScenes sample token, or the recording's frame number; printable ASCII
  uint8_t model_sha256[32] = {};    // SHA-256 of the model file's bytes (sha256sum MODEL.dtm)
  uint8_t rig_sha256[32] = {};      // SHA-256 of rig_to_json(the rig at the model input)
  ProvenanceCamera cams[kMaxCams] = {};  // [0, n_cams) in rig order; the rest zero
};

// Every field: enums in range, n_cams 1..kMaxCams, sample_id and the names non-empty,
// NUL-terminated printable ASCII, unused cameras zero, no camera_valid bit at or above
// n_cams. kInvalidArgument naming the field.
Status validate_token_provenance(const TokenProvenance& p, uint32_t camera_valid);
// The 512 bytes at offset 64 of a version-3 file: source, n_cams, precision, clock (u32
// each), sample_id[64], model_sha256[32], rig_sha256[32], 8 × {name[32], u64 timestamp_ns},
// 48 reserved zero bytes.
void encode_token_provenance(const TokenProvenance& p, uint8_t out[kTokenProvenanceBytes]);
// Decodes and validates (against the header's camera_valid).
Status decode_token_provenance(const uint8_t* bytes, size_t size, uint32_t camera_valid, TokenProvenance* out);
// The header of a file that carries provenance: version 3, header_bytes 576.
inline void mark_token_provenance(TokenFileHeader* h) {
  h->version = kTokenProvenanceVersion, h->header_bytes = kTokenProvenanceHeaderBytes;
}

}  // namespace dtrt
