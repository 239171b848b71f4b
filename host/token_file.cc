#include "host/token_file.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>

#include "runtime/core/config.h"

namespace dtrt {

#define TOK_ERR(code, ...) make_status(code, "token file: " __VA_ARGS__)

Status parse_token_file(const uint8_t* bytes, size_t size, TokenFileHeader* header, std::vector<uint8_t>* data,
                        uint32_t expect_channels, TokenProvenance* provenance) {
  if (!header) return TOK_ERR(StatusCode::kInvalidArgument, "null header output");
  TokenFileHeader h;
  DTRT_RETURN_IF_ERROR(decode_token_header(bytes, size, &h));
  if (expect_channels && h.channels != expect_channels)
    return TOK_ERR(StatusCode::kShapeMismatch, "channels %u, expected %u", h.channels, expect_channels);
  const size_t payload = token_payload_bytes(h);
  const size_t want = h.header_bytes + payload;
  if (size < want)
    return TOK_ERR(StatusCode::kInvalidArgument,
                   "truncated: %zu bytes, header says %u + %ux%ux%u %s = %zu", size, h.header_bytes, h.grid_h,
                   h.grid_w, h.channels, dtype_traits(static_cast<DType>(h.dtype)).name, want);
  if (size > want)
    return TOK_ERR(StatusCode::kInvalidArgument, "extra bytes after the %ux%ux%u %s tokens (expected %zu bytes)",
                   h.grid_h, h.grid_w, h.channels, dtype_traits(static_cast<DType>(h.dtype)).name, want);
  TokenProvenance prov;
  if (h.version >= kTokenProvenanceVersion)
    DTRT_RETURN_IF_ERROR(decode_token_provenance(bytes + kTokenHeaderBytes, size - kTokenHeaderBytes, h.camera_valid, &prov));
  if (provenance) *provenance = prov;
  if (data) {
    try {
      data->assign(bytes + h.header_bytes, bytes + want);
    } catch (const std::exception& e) {
      return TOK_ERR(StatusCode::kInternal, "%s", e.what());
    }
  }
  *header = h;
  return Status::Ok();
}

namespace {
// "token file: <what>" → "token file <path>: <what>".
Status with_path(const Status& st, const std::string& path) {
  if (st.ok()) return st;
  const char* what = std::strstr(st.message, "token file: ");
  return make_status(st.code, "token file %s: %s", path.c_str(),
                     what ? what + std::strlen("token file: ") : st.message);
}
}  // namespace

Status read_token_file(const std::string& path, TokenFileHeader* header, std::vector<uint8_t>* data,
                       uint32_t expect_channels, TokenProvenance* provenance) {
  if (!header) return TOK_ERR(StatusCode::kInvalidArgument, "null header output");
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return TOK_ERR(StatusCode::kIoError, "cannot open %s: %s", path.c_str(), std::strerror(errno));
  Status st;
  try {
    // Header first, so that a wrong file is rejected without reading it all.
    std::vector<uint8_t> bytes(kTokenHeaderBytes);
    size_t got = std::fread(bytes.data(), 1, kTokenHeaderBytes, f);
    TokenFileHeader h;
    st = decode_token_header(bytes.data(), got, &h);
    if (st.ok()) {
      const size_t rest = h.header_bytes - kTokenHeaderBytes + token_payload_bytes(h);
      bytes.resize(kTokenHeaderBytes + rest + 1);  // one more byte to detect trailing data
      got += std::fread(bytes.data() + kTokenHeaderBytes, 1, rest + 1, f);
      st = parse_token_file(bytes.data(), got, header, data, expect_channels, provenance);
    }
    if (std::ferror(f)) st = TOK_ERR(StatusCode::kIoError, "read error");
  } catch (const std::exception& e) {
    st = TOK_ERR(StatusCode::kIoError, "reading failed: %s", e.what());
  }
  std::fclose(f);
  return with_path(st, path);
}

Status encode_token_file(const TokenFileHeader& header, const void* data, const TokenProvenance* provenance,
                         std::vector<uint8_t>* out) {
  TokenFileHeader h = header;
  if (provenance) {
    mark_token_provenance(&h);
    DTRT_RETURN_IF_ERROR(validate_token_provenance(*provenance, h.camera_valid));
  }
  DTRT_RETURN_IF_ERROR(validate_token_header(h));
  if (!data || !out) return TOK_ERR(StatusCode::kInvalidArgument, "null data");
  if (h.version >= kTokenProvenanceVersion && !provenance)
    return TOK_ERR(StatusCode::kInvalidArgument, "version %u needs its provenance block", h.version);
  try {
    const size_t payload = token_payload_bytes(h);
    out->assign(h.header_bytes + payload, 0);
    encode_token_header(h, out->data());
    if (provenance) encode_token_provenance(*provenance, out->data() + kTokenHeaderBytes);
    std::memcpy(out->data() + h.header_bytes, data, payload);
    return Status::Ok();
  } catch (const std::exception& e) {
    return TOK_ERR(StatusCode::kInternal, "%s", e.what());
  }
}

Status write_token_file(const std::string& path, const TokenFileHeader& header, const void* data,
                        const TokenProvenance* provenance) {
  std::vector<uint8_t> bytes;
  DTRT_RETURN_IF_ERROR(encode_token_file(header, data, provenance, &bytes));
  const std::string tmp = path + ".tmp";
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return TOK_ERR(StatusCode::kIoError, "cannot create %s: %s", tmp.c_str(), std::strerror(errno));
  bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  if (std::fclose(f) != 0) ok = false;
  if (!ok) {
    std::remove(tmp.c_str());
    return TOK_ERR(StatusCode::kIoError, "writing %s failed", tmp.c_str());
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    std::remove(tmp.c_str());
    return TOK_ERR(StatusCode::kIoError, "renaming %s to %s failed: %s", tmp.c_str(), path.c_str(), std::strerror(e));
  }
  return Status::Ok();
}

}  // namespace dtrt
