#include "host/token_header.h"

#include <cmath>
#include <cstring>

#include "runtime/core/config.h"

namespace dtrt {

namespace {

constexpr char kMagic[8] = {'D', 'T', 'T', 'O', 'K', 'E', 'N', '\0'};
constexpr uint32_t kMaxChannels = 65536;

#define TOK_ERR(code, ...) make_status(code, "token file: " __VA_ARGS__)

void put32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
void put64(uint8_t* p, uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
uint32_t get32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}
uint64_t get64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

bool token_dtype_supported(uint32_t d) {
  return d == static_cast<uint32_t>(DType::kF32) || d == static_cast<uint32_t>(DType::kBF16) ||
         d == static_cast<uint32_t>(DType::kI8);
}

}  // namespace

Status validate_token_header(const TokenFileHeader& h) {
  const StatusCode kBad = StatusCode::kInvalidArgument;
  if (std::memcmp(h.magic, kMagic, sizeof kMagic) != 0)
    return TOK_ERR(kBad, "bad magic (not a DTTOKEN file)");
  if (h.version == 0) return TOK_ERR(kBad, "version 0 is invalid");
  if (h.version < kTokenFileOldestVersion || h.version > kTokenFileVersion)
    return TOK_ERR(StatusCode::kUnsupported, "version %u, this reader supports versions %u to %u", h.version,
                   kTokenFileOldestVersion, kTokenFileVersion);
  const uint32_t want_bytes = h.version >= kTokenProvenanceVersion ? kTokenProvenanceHeaderBytes : kTokenHeaderBytes;
  if (h.header_bytes != want_bytes)
    return TOK_ERR(kBad, "header_bytes %u, must be %u in version %u", h.header_bytes, want_bytes, h.version);
  if (!dtype_is_valid(h.dtype)) return TOK_ERR(kBad, "unknown dtype %u", h.dtype);
  if (!token_dtype_supported(h.dtype))
    return TOK_ERR(StatusCode::kUnsupported, "dtype %s is not a token dtype (F32, BF16 or I8)",
                   dtype_traits(static_cast<DType>(h.dtype)).name);
  if (h.dtype == static_cast<uint32_t>(DType::kI8)) {
    if (!std::isfinite(h.scale) || !(h.scale > 0.0f))
      return TOK_ERR(kBad, "scale %g must be finite and positive for I8", static_cast<double>(h.scale));
  } else if (h.scale != 1.0f) {
    return TOK_ERR(kBad, "scale %g must be 1 for %s", static_cast<double>(h.scale),
                   dtype_traits(static_cast<DType>(h.dtype)).name);
  }
  if (h.grid_h != kTokGrid || h.grid_w != kTokGrid)
    return TOK_ERR(kBad, "grid %ux%u, scene tokens are %ux%u", h.grid_h, h.grid_w, kTokGrid, kTokGrid);
  if (h.channels == 0 || h.channels > kMaxChannels)
    return TOK_ERR(kBad, "channels %u out of range [1, %u]", h.channels, kMaxChannels);
  if (h.camera_valid >> kMaxCams)
    return TOK_ERR(kBad, "camera_valid 0x%x has bits above camera %u", h.camera_valid, kMaxCams - 1);
  if (h.frame_ok > 1 || (h.version == 1 && h.frame_ok != 1))
    return TOK_ERR(kBad, "frame_ok %u must be 0 or 1 (version 1 has no such field: 1)", h.frame_ok);
  if (h.reserved) return TOK_ERR(kBad, "reserved fields must be zero");
  return Status::Ok();
}

size_t token_payload_bytes(const TokenFileHeader& h) {
  if (!validate_token_header(h).ok()) return 0;
  return static_cast<size_t>(h.grid_h) * h.grid_w * h.channels * dtype_traits(static_cast<DType>(h.dtype)).bytes;
}

void encode_token_header(const TokenFileHeader& h, uint8_t out[64]) {
  std::memset(out, 0, 64);
  std::memcpy(out, h.magic, 8);
  put32(out + 8, h.version);
  put32(out + 12, h.header_bytes);
  put64(out + 16, h.frame_id);
  put64(out + 24, h.capture_timestamp_ns);
  put32(out + 32, h.camera_valid);
  put32(out + 36, h.dtype);
  uint32_t s;
  std::memcpy(&s, &h.scale, 4);
  put32(out + 40, s);
  put32(out + 44, h.grid_h);
  put32(out + 48, h.grid_w);
  put32(out + 52, h.channels);
  put32(out + 56, h.version == 1 ? 0 : h.frame_ok);  // version 1: a reserved zero word
  put32(out + 60, h.reserved);
}

Status decode_token_header(const uint8_t* bytes, size_t size, TokenFileHeader* out) {
  if (!out || (!bytes && size)) return TOK_ERR(StatusCode::kInvalidArgument, "null argument");
  if (size < kTokenHeaderBytes)
    return TOK_ERR(StatusCode::kInvalidArgument, "truncated header: %zu bytes, need %u", size, kTokenHeaderBytes);
  TokenFileHeader h;
  std::memcpy(h.magic, bytes, 8);
  h.version = get32(bytes + 8);
  h.header_bytes = get32(bytes + 12);
  h.frame_id = get64(bytes + 16);
  h.capture_timestamp_ns = get64(bytes + 24);
  h.camera_valid = get32(bytes + 32);
  h.dtype = get32(bytes + 36);
  const uint32_t s = get32(bytes + 40);
  std::memcpy(&h.scale, &s, 4);
  h.grid_h = get32(bytes + 44);
  h.grid_w = get32(bytes + 48);
  h.channels = get32(bytes + 52);
  h.frame_ok = get32(bytes + 56);
  if (h.version == 1) {  // no frame_ok yet: its word is reserved, zero
    if (h.frame_ok != 0) return TOK_ERR(StatusCode::kInvalidArgument, "reserved fields must be zero");
    h.frame_ok = 1;
  }
  h.reserved = get32(bytes + 60);
  DTRT_RETURN_IF_ERROR(validate_token_header(h));
  *out = h;
  return Status::Ok();
}

namespace {
// NUL-terminated, non-empty, printable ASCII, zero after the NUL (so a file has one spelling).
bool clean_text(const char* s, size_t n) {
  size_t len = 0;
  while (len < n && s[len]) {
    if (s[len] < 0x20 || s[len] > 0x7e) return false;
    ++len;
  }
  if (len == 0 || len == n) return false;
  for (size_t i = len; i < n; ++i)
    if (s[i]) return false;
  return true;
}
bool all_zero(const void* p, size_t n) {
  const uint8_t* b = static_cast<const uint8_t*>(p);
  for (size_t i = 0; i < n; ++i)
    if (b[i]) return false;
  return true;
}
constexpr size_t kCamOffset = 144;  // within the block: after the four words, sample_id and the two hashes
constexpr size_t kCamBytes = 40;
}  // namespace

const char* token_source_name(uint32_t s) {
  static const char* const k[] = {"live", "recording", "dataset", "synthetic"};
  return s < 4 ? k[s] : "?";
}
const char* token_clock_name(uint32_t c) { return c == 0 ? "monotonic" : c == 1 ? "unix-epoch" : "?"; }
const char* model_precision_name(uint32_t p) {
  static const char* const k[] = {"fp32", "bf16", "int8"};
  return p < 3 ? k[p] : "?";
}

Status validate_token_provenance(const TokenProvenance& p, uint32_t camera_valid) {
  const StatusCode kBad = StatusCode::kInvalidArgument;
  if (p.source > 3) return TOK_ERR(kBad, "provenance: source %u unknown", p.source);
  if (p.precision > 2) return TOK_ERR(kBad, "provenance: precision %u unknown", p.precision);
  if (p.clock > 1) return TOK_ERR(kBad, "provenance: clock %u unknown", p.clock);
  if (p.n_cams == 0 || p.n_cams > kMaxCams) return TOK_ERR(kBad, "provenance: n_cams %u out of range [1, %u]", p.n_cams, kMaxCams);
  if (camera_valid >> p.n_cams)
    return TOK_ERR(kBad, "provenance: camera_valid 0x%x names a camera at or above n_cams %u", camera_valid, p.n_cams);
  if (!clean_text(p.sample_id, sizeof p.sample_id))
    return TOK_ERR(kBad, "provenance: sample_id must be 1..63 printable ASCII characters");
  for (uint32_t c = 0; c < kMaxCams; ++c) {
    const ProvenanceCamera& k = p.cams[c];
    if (c < p.n_cams && !clean_text(k.name, sizeof k.name))
      return TOK_ERR(kBad, "provenance: camera %u name must be 1..31 printable ASCII characters", c);
    if (c >= p.n_cams && (!all_zero(k.name, sizeof k.name) || k.timestamp_ns))
      return TOK_ERR(kBad, "provenance: camera %u is beyond n_cams %u and must be zero", c, p.n_cams);
  }
  return Status::Ok();
}

void encode_token_provenance(const TokenProvenance& p, uint8_t out[kTokenProvenanceBytes]) {
  std::memset(out, 0, kTokenProvenanceBytes);
  put32(out, p.source);
  put32(out + 4, p.n_cams);
  put32(out + 8, p.precision);
  put32(out + 12, p.clock);
  std::memcpy(out + 16, p.sample_id, 64);
  std::memcpy(out + 80, p.model_sha256, 32);
  std::memcpy(out + 112, p.rig_sha256, 32);
  for (uint32_t c = 0; c < kMaxCams; ++c) {
    std::memcpy(out + kCamOffset + c * kCamBytes, p.cams[c].name, 32);
    put64(out + kCamOffset + c * kCamBytes + 32, p.cams[c].timestamp_ns);
  }
}

Status decode_token_provenance(const uint8_t* bytes, size_t size, uint32_t camera_valid, TokenProvenance* out) {
  if (!out || !bytes) return TOK_ERR(StatusCode::kInvalidArgument, "null argument");
  if (size < kTokenProvenanceBytes)
    return TOK_ERR(StatusCode::kInvalidArgument, "truncated provenance: %zu bytes, need %u", size, kTokenProvenanceBytes);
  TokenProvenance p;
  p.source = get32(bytes), p.n_cams = get32(bytes + 4), p.precision = get32(bytes + 8), p.clock = get32(bytes + 12);
  std::memcpy(p.sample_id, bytes + 16, 64);
  std::memcpy(p.model_sha256, bytes + 80, 32);
  std::memcpy(p.rig_sha256, bytes + 112, 32);
  for (uint32_t c = 0; c < kMaxCams; ++c) {
    std::memcpy(p.cams[c].name, bytes + kCamOffset + c * kCamBytes, 32);
    p.cams[c].timestamp_ns = get64(bytes + kCamOffset + c * kCamBytes + 32);
  }
  const size_t used = kCamOffset + kMaxCams * kCamBytes;
  if (!all_zero(bytes + used, kTokenProvenanceBytes - used))
    return TOK_ERR(StatusCode::kInvalidArgument, "provenance: reserved bytes must be zero");
  DTRT_RETURN_IF_ERROR(validate_token_provenance(p, camera_valid));
  *out = p;
  return Status::Ok();
}

}  // namespace dtrt
