#include "host/token_file.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace dtrt {
namespace {

using Bytes = std::vector<uint8_t>;

TokenFileHeader f32_header(uint32_t channels) {
  TokenFileHeader h;
  h.frame_id = 0x0102030405060708ull;
  h.capture_timestamp_ns = 1700000000123456789ull;
  h.camera_valid = 0x3f;
  h.channels = channels;
  return h;
}

Bytes file_bytes(const TokenFileHeader& h, size_t payload) {
  Bytes b(64 + payload);
  encode_token_header(h, b.data());
  for (size_t i = 0; i < payload; ++i) b[64 + i] = static_cast<uint8_t>(i * 7);
  return b;
}

::testing::AssertionResult parse_fails(const Bytes& b, StatusCode code, const std::string& text,
                                       uint32_t expect_channels = 0) {
  TokenFileHeader h;
  std::vector<uint8_t> data;
  Status st = parse_token_file(b.data(), b.size(), &h, &data, expect_channels);
  if (st.ok()) return ::testing::AssertionFailure() << "parsed OK, expected: " << text;
  if (st.code != code)
    return ::testing::AssertionFailure() << "code " << status_code_name(st.code) << ": " << st.message;
  if (std::string(st.message).find(text) == std::string::npos)
    return ::testing::AssertionFailure() << "message \"" << st.message << "\" lacks \"" << text << "\"";
  return ::testing::AssertionSuccess();
}

TEST(TokenFile, HeaderLayoutIsFixed) {
  static_assert(sizeof(TokenFileHeader) == 64, "");
  TokenFileHeader h = f32_header(128);
  uint8_t b[64];
  encode_token_header(h, b);
  EXPECT_EQ(std::memcmp(b, "DTTOKEN\0", 8), 0);
  EXPECT_EQ(b[8], 2);    // version
  EXPECT_EQ(b[12], 64);  // header_bytes
  EXPECT_EQ(b[16], 0x08);  // frame_id, little-endian
  EXPECT_EQ(b[23], 0x01);
  EXPECT_EQ(b[32], 0x3f);  // camera_valid
  EXPECT_EQ(b[36], 0);     // dtype F32
  EXPECT_EQ(b[40] | b[41] << 8 | b[42] << 16 | b[43] << 24, 0x3f800000);  // scale 1.0f
  EXPECT_EQ(b[44], 32);
  EXPECT_EQ(b[48], 32);
  EXPECT_EQ(b[52], 128);
  EXPECT_EQ(b[53], 0);
  // The in-memory struct matches the encoding on little-endian hosts (x86, aarch64).
  EXPECT_EQ(std::memcmp(b, &h, 64), 0);
}

TEST(TokenFile, RoundTripF32File) {
  const uint32_t C = 128;
  std::vector<float> tok(32 * 32 * C);
  for (size_t i = 0; i < tok.size(); ++i) tok[i] = static_cast<float>(i) * 0.25f - 100.0f;
  TokenFileHeader h = f32_header(C);
  const std::string path = ::testing::TempDir() + "dt_tokens.dtt";
  Status st = write_token_file(path, h, tok.data());
  ASSERT_TRUE(st.ok()) << st.message;
  TokenFileHeader r;
  std::vector<uint8_t> data;
  st = read_token_file(path, &r, &data, C);
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(r.frame_id, h.frame_id);
  EXPECT_EQ(r.capture_timestamp_ns, h.capture_timestamp_ns);
  EXPECT_EQ(r.camera_valid, 0x3fu);
  EXPECT_EQ(r.dtype, static_cast<uint32_t>(DType::kF32));
  EXPECT_EQ(r.scale, 1.0f);
  EXPECT_EQ(r.grid_h, 32u);
  EXPECT_EQ(r.grid_w, 32u);
  EXPECT_EQ(r.channels, C);
  ASSERT_EQ(data.size(), tok.size() * 4);
  EXPECT_EQ(std::memcmp(data.data(), tok.data(), data.size()), 0);
  FILE* tmp = std::fopen((path + ".tmp").c_str(), "rb");
  EXPECT_EQ(tmp, nullptr) << "temporary file left behind";
  if (tmp) std::fclose(tmp);

  // Wrong channels for the model reading it.
  st = read_token_file(path, &r, &data, 384);
  EXPECT_EQ(st.code, StatusCode::kShapeMismatch);
  EXPECT_NE(std::string(st.message).find("channels 128, expected 384"), std::string::npos) << st.message;
  EXPECT_NE(std::string(st.message).find(path), std::string::npos) << st.message;
  std::remove(path.c_str());
}

TEST(TokenFile, RoundTripI8AndBf16InMemory) {
  TokenFileHeader h = f32_header(64);
  h.dtype = static_cast<uint32_t>(DType::kI8);
  h.scale = 0.0125f;
  Bytes b = file_bytes(h, 32 * 32 * 64);
  TokenFileHeader r;
  std::vector<uint8_t> data;
  Status st = parse_token_file(b.data(), b.size(), &r, &data);
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(r.scale, 0.0125f);
  EXPECT_EQ(data.size(), 32u * 32 * 64);
  EXPECT_EQ(token_payload_bytes(r), 32u * 32 * 64);
  h.dtype = static_cast<uint32_t>(DType::kBF16);
  h.scale = 1.0f;
  b = file_bytes(h, 32 * 32 * 64 * 2);
  EXPECT_TRUE(parse_token_file(b.data(), b.size(), &r, nullptr).ok());
}

TEST(TokenFile, WrongMagicAndVersion) {
  TokenFileHeader h = f32_header(8);
  Bytes b = file_bytes(h, 32 * 32 * 8 * 4);
  Bytes bad = b;
  bad[0] = 'X';
  EXPECT_TRUE(parse_fails(bad, StatusCode::kInvalidArgument, "bad magic"));
  bad = b;
  bad[7] = 'X';  // the NUL is part of the magic
  EXPECT_TRUE(parse_fails(bad, StatusCode::kInvalidArgument, "bad magic"));
  bad = b;
  bad[8] = 4;
  EXPECT_TRUE(parse_fails(bad, StatusCode::kUnsupported, "version 4"));
  bad = b;
  bad[8] = 3;  // version 3 has the provenance block: its header is 576 bytes, not 64
  EXPECT_TRUE(parse_fails(bad, StatusCode::kInvalidArgument, "header_bytes 64, must be 576"));
  bad = b;
  bad[8] = 0;
  EXPECT_TRUE(parse_fails(bad, StatusCode::kInvalidArgument, "version 0"));
  bad = b;
  bad[12] = 128;
  EXPECT_TRUE(parse_fails(bad, StatusCode::kInvalidArgument, "header_bytes 128"));
}

TEST(TokenFile, Truncated) {
  TokenFileHeader h = f32_header(16);
  Bytes b = file_bytes(h, 32 * 32 * 16 * 4);
  for (size_t n : {size_t{0}, size_t{8}, size_t{63}}) {
    Bytes t(b.begin(), b.begin() + static_cast<long>(n));
    EXPECT_TRUE(parse_fails(t, StatusCode::kInvalidArgument, "truncated header")) << n;
  }
  Bytes t(b.begin(), b.end() - 1);
  EXPECT_TRUE(parse_fails(t, StatusCode::kInvalidArgument, "truncated"));
  Bytes longer = b;
  longer.push_back(0);
  EXPECT_TRUE(parse_fails(longer, StatusCode::kInvalidArgument, "extra bytes"));

  // The same through files.
  const std::string path = ::testing::TempDir() + "dt_tokens_trunc.dtt";
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fwrite(t.data(), 1, t.size(), f);
  std::fclose(f);
  TokenFileHeader r;
  std::vector<uint8_t> data;
  Status st = read_token_file(path, &r, &data);
  EXPECT_EQ(st.code, StatusCode::kInvalidArgument);
  EXPECT_NE(std::string(st.message).find("truncated"), std::string::npos) << st.message;
  f = std::fopen(path.c_str(), "wb");
  std::fwrite(longer.data(), 1, longer.size(), f);
  std::fclose(f);
  st = read_token_file(path, &r, &data);
  EXPECT_NE(std::string(st.message).find("extra bytes"), std::string::npos) << st.message;
  f = std::fopen(path.c_str(), "wb");
  std::fwrite(b.data(), 1, 20, f);
  std::fclose(f);
  st = read_token_file(path, &r, &data);
  EXPECT_NE(std::string(st.message).find("truncated header: 20 bytes"), std::string::npos) << st.message;
  std::remove(path.c_str());
  EXPECT_EQ(read_token_file("/nonexistent/x.dtt", &r, &data).code, StatusCode::kIoError);
}

TEST(TokenFile, WrongChannelsAndFields) {
  TokenFileHeader h = f32_header(0);
  EXPECT_TRUE(parse_fails(file_bytes(h, 0), StatusCode::kInvalidArgument, "channels 0 out of range"));
  h = f32_header(128);  // header claims 128 channels, data holds 64
  EXPECT_TRUE(parse_fails(file_bytes(h, 32 * 32 * 64 * 4), StatusCode::kInvalidArgument, "truncated"));
  h = f32_header(64);
  EXPECT_TRUE(parse_fails(file_bytes(h, 32 * 32 * 64 * 4), StatusCode::kShapeMismatch, "expected 128", 128));
  h = f32_header(1u << 20);
  EXPECT_TRUE(parse_fails(file_bytes(h, 0), StatusCode::kInvalidArgument, "out of range"));
  h = f32_header(8);
  h.grid_h = 16;
  EXPECT_TRUE(parse_fails(file_bytes(h, 16 * 32 * 8 * 4), StatusCode::kInvalidArgument, "grid 16x32"));
  h = f32_header(8);
  h.dtype = 99;
  EXPECT_TRUE(parse_fails(file_bytes(h, 0), StatusCode::kInvalidArgument, "unknown dtype 99"));
  h.dtype = static_cast<uint32_t>(DType::kI64);
  EXPECT_TRUE(parse_fails(file_bytes(h, 0), StatusCode::kUnsupported, "I64"));
  h = f32_header(8);
  h.scale = 0.5f;
  EXPECT_TRUE(parse_fails(file_bytes(h, 32 * 32 * 8 * 4), StatusCode::kInvalidArgument, "scale"));
  h.dtype = static_cast<uint32_t>(DType::kI8);
  h.scale = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(parse_fails(file_bytes(h, 32 * 32 * 8), StatusCode::kInvalidArgument, "scale"));
  h.scale = -1.0f;
  EXPECT_TRUE(parse_fails(file_bytes(h, 32 * 32 * 8), StatusCode::kInvalidArgument, "scale"));
  h = f32_header(8);
  h.camera_valid = 1u << 8;
  EXPECT_TRUE(parse_fails(file_bytes(h, 32 * 32 * 8 * 4), StatusCode::kInvalidArgument, "camera_valid"));
  h = f32_header(8);
  h.reserved = 1;
  EXPECT_TRUE(parse_fails(file_bytes(h, 32 * 32 * 8 * 4), StatusCode::kInvalidArgument, "reserved"));
  EXPECT_EQ(token_payload_bytes(h), 0u);
}

TEST(TokenFile, WriteRejectsBadHeaders) {
  std::vector<float> tok(32 * 32 * 8);
  TokenFileHeader h = f32_header(8);
  h.magic[0] = 'x';
  const std::string path = ::testing::TempDir() + "dt_never.dtt";
  EXPECT_FALSE(write_token_file(path, h, tok.data()).ok());
  h = f32_header(8);
  EXPECT_FALSE(write_token_file(path, h, nullptr).ok());
  EXPECT_EQ(write_token_file("/nonexistent/dir/x.dtt", h, tok.data()).code, StatusCode::kIoError);
  FILE* f = std::fopen(path.c_str(), "rb");
  EXPECT_EQ(f, nullptr);
  if (f) std::fclose(f);
}

}  // namespace
}  // namespace dtrt

namespace dtrt {
namespace {

// Version 2's frame_ok (issue 15): written and read back; a version-1 file (the word at
// offset 56 reserved, zero) still reads, as frame_ok = 1; other values are malformed.
TEST(TokenFile, FrameOkFlagAndVersionOneStillReads) {
  TokenFileHeader h = f32_header(8);
  h.frame_ok = 0;
  Bytes b = file_bytes(h, 32 * 32 * 8 * 4);
  EXPECT_EQ(b[56], 0);
  TokenFileHeader got;
  ASSERT_TRUE(parse_token_file(b.data(), b.size(), &got, nullptr).ok());
  EXPECT_EQ(got.version, 2u);
  EXPECT_EQ(got.frame_ok, 0u);
  b[56] = 2;
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "frame_ok 2"));
  Bytes v1 = file_bytes(f32_header(8), 32 * 32 * 8 * 4);
  v1[8] = 1, v1[56] = 0;  // exactly what a version-1 writer wrote
  ASSERT_TRUE(parse_token_file(v1.data(), v1.size(), &got, nullptr).ok());
  EXPECT_EQ(got.version, 1u);
  EXPECT_EQ(got.frame_ok, 1u);
  v1[56] = 1;  // reserved in version 1
  EXPECT_TRUE(parse_fails(v1, StatusCode::kInvalidArgument, "reserved"));
}

}  // namespace
}  // namespace dtrt

namespace dtrt {
namespace {

TokenProvenance six_camera_provenance() {
  TokenProvenance p;
  p.source = static_cast<uint32_t>(TokenSource::kDataset);
  p.n_cams = 6;
  p.precision = static_cast<uint32_t>(ModelPrecision::kI8);
  p.clock = static_cast<uint32_t>(TokenClock::kUnixEpoch);
  std::snprintf(p.sample_id, sizeof p.sample_id, "%s", "ca9a282c9e77460f8360f564131a8af5");
  for (int i = 0; i < 32; ++i) p.model_sha256[i] = static_cast<uint8_t>(i), p.rig_sha256[i] = static_cast<uint8_t>(255 - i);
  const char* names[6] = {"CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT"};
  for (int c = 0; c < 6; ++c) {
    std::snprintf(p.cams[c].name, sizeof p.cams[c].name, "%s", names[c]);
    p.cams[c].timestamp_ns = 1533151603512404000ull + static_cast<uint64_t>(c) * 8333000ull;
  }
  return p;
}

// Version 3: the 64-byte header, the 512-byte provenance block, then the payload; every
// field comes back as written.
TEST(TokenFile, ProvenanceRoundTrip) {
  const TokenFileHeader h = f32_header(8);
  const TokenProvenance p = six_camera_provenance();
  std::vector<float> tokens(32 * 32 * 8);
  for (size_t i = 0; i < tokens.size(); ++i) tokens[i] = static_cast<float>(i) * 0.25f;
  Bytes b;
  ASSERT_TRUE(encode_token_file(h, tokens.data(), &p, &b).ok());
  ASSERT_EQ(b.size(), 576u + tokens.size() * 4);
  EXPECT_EQ(b[8], 3);
  EXPECT_EQ(b[12] | b[13] << 8, 576);
  TokenFileHeader got;
  TokenProvenance gp;
  std::vector<uint8_t> data;
  ASSERT_TRUE(parse_token_file(b.data(), b.size(), &got, &data, 8, &gp).ok());
  EXPECT_EQ(got.version, 3u);
  EXPECT_EQ(got.frame_id, h.frame_id);
  EXPECT_EQ(std::memcmp(data.data(), tokens.data(), data.size()), 0);
  EXPECT_EQ(std::memcmp(&gp, &p, sizeof p), 0);
  // Old versions read with an empty provenance.
  Bytes v2 = file_bytes(h, 32 * 32 * 8 * 4);
  gp = p;
  ASSERT_TRUE(parse_token_file(v2.data(), v2.size(), &got, nullptr, 0, &gp).ok());
  EXPECT_EQ(got.version, 2u);
  EXPECT_EQ(gp.n_cams, 0u);
}

TEST(TokenFile, ProvenanceHostileFields) {
  const TokenFileHeader h = f32_header(8);
  const std::vector<float> tokens(32 * 32 * 8, 0.0f);
  Bytes good;
  const TokenProvenance p = six_camera_provenance();
  ASSERT_TRUE(encode_token_file(h, tokens.data(), &p, &good).ok());
  Bytes b = good;
  b.resize(64 + 100);
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "truncated"));
  b = good, b[64 + 4] = 9;  // n_cams
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "n_cams 9"));
  b = good, b[64 + 4] = 5;  // camera_valid 0x3f names camera 5, and camera 5 is not zero
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "n_cams 5"));
  b = good, b[64 + 16] = 0;  // empty sample id
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "sample_id"));
  b = good, b[64 + 16 + 3] = 0x07;  // a control character
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "sample_id"));
  b = good, b[64 + 144 + 40 * 2 + 31] = 'x';  // camera 2's name without its NUL
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "camera 2 name"));
  b = good, b[64 + 144 + 40 * 7 + 35] = 1;  // camera 7 (unused) has a timestamp
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "camera 7"));
  b = good, b[64 + 511] = 1;
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "reserved"));
  b = good, b[64] = 7;
  EXPECT_TRUE(parse_fails(b, StatusCode::kInvalidArgument, "source 7"));
  TokenProvenance bad = six_camera_provenance();
  bad.clock = 2;
  EXPECT_FALSE(encode_token_file(h, tokens.data(), &bad, &b).ok());
}

}  // namespace
}  // namespace dtrt
