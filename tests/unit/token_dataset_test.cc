// The token dataset's manifest (host/token_dataset.h) reads back what it writes and refuses
// what is not one; the int8 token storage (host/token_shard.h) maps max|v| to ±127; a runner's
// records (record_token_shard) land in index order, once each, whatever order they come in.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "host/regular_file.h"
#include "host/token_dataset.h"
#include "host/token_shard.h"

namespace dtrt {
namespace {

TokenManifest example() {
  TokenManifest m;
  m.dataset = "/data/nuscenes", m.version_dir = "/data/nuscenes/v1.0-mini";
  m.model_sha256 = std::string(64, 'a'), m.precision = "int8", m.dtype = "bf16", m.plan_sha256 = std::string(64, 'b');
  m.shard_size = 2, m.n_shards = 2, m.n_samples = 3;
  m.cameras = {"CAM_FRONT", "CAM_BACK"};
  m.bad = {{"t0", "sample.json: scene_token missing"}};
  ShardRecord r;
  r.index = 1, r.file = "shard_000001.safetensors", r.sha256 = std::string(64, 'c'), r.bytes = 12345;
  r.samples = {"t3"};
  r.bad = {{"t2", "a \"quoted\" path\n"}};
  m.shards.push_back(r);
  return m;
}

TEST(TokenManifest, RoundTrip) {
  const TokenManifest m = example();
  TokenManifest got;
  ASSERT_TRUE(parse_manifest(manifest_to_json(m), &got).ok());
  EXPECT_EQ(manifest_to_json(got), manifest_to_json(m));
  ASSERT_EQ(got.shards.size(), 1u);
  EXPECT_EQ(got.shards[0].bad[0].error, "a \"quoted\" path\n");
  EXPECT_EQ(got.shards[0].bytes, 12345u);
}

TEST(TokenManifest, RefusesWhatIsNotOne) {
  TokenManifest got;
  std::string text = manifest_to_json(example());
  EXPECT_FALSE(parse_manifest("[]", &got).ok());
  EXPECT_FALSE(parse_manifest(text.substr(0, text.size() / 2), &got).ok());
  std::string other = text;
  other.replace(other.find("drivetok-token-dataset 1"), 24, "drivetok-token-dataset 9");
  Status s = parse_manifest(other, &got);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(std::string(s.message).find("format"), std::string::npos) << s.message;
  other = text;
  other.replace(other.find("\"bytes\": 12345"), 14, "\"bytes\": -5");
  s = parse_manifest(other, &got);
  EXPECT_NE(std::string(s.message).find("bytes"), std::string::npos) << s.message;
}

TEST(TokenShard, Int8ScaleIsAbsmaxOver127) {
  const std::vector<float> v = {0.0f, 1.0f, -2.54f, 0.01f};
  std::vector<int8_t> q(v.size());
  float scale = 0;
  quantize_tokens_s8(v.data(), v.size(), q.data(), &scale);
  EXPECT_FLOAT_EQ(scale, 2.54f / 127.0f);
  EXPECT_EQ(q[2], -127);
  EXPECT_EQ(q[1], 50);
  for (size_t i = 0; i < v.size(); ++i) EXPECT_LE(std::fabs(q[i] * scale - v[i]), scale / 2 + 1e-7f);
  const std::vector<float> zeros(5, 0.0f);
  q.assign(zeros.size(), 1);
  quantize_tokens_s8(zeros.data(), zeros.size(), q.data(), &scale);
  EXPECT_EQ(q, std::vector<int8_t>(zeros.size(), 0));
  EXPECT_EQ(scale, 1.0f);
}

TEST(TokenShard, RefusesMixedOrEmptyInput) {
  std::vector<uint8_t> out;
  EXPECT_FALSE(encode_token_shard({}, {}, DType::kF32, 0, &out).ok());
  SampleTokens a;
  a.header.channels = 4;
  a.provenance.n_cams = 6;
  a.tokens.assign(32 * 32 * 4, 0.5f);
  SampleTokens b = a;
  b.header.channels = 8;
  b.tokens.assign(32 * 32 * 8, 0.5f);
  EXPECT_FALSE(encode_token_shard({a, b}, {"s", "s"}, DType::kF32, 0, &out).ok());
  EXPECT_FALSE(encode_token_shard({a}, {"s"}, DType::kI32, 0, &out).ok());
}

// Workers finish out of order (and a re-run task reports a shard twice): the manifest the
// one writer keeps is in index order with each shard once, as a single-process run writes it.
TEST(TokenManifest, RecordsInIndexOrderOnce) {
  char dir[] = "/tmp/dt-record-XXXXXX";
  ASSERT_NE(::mkdtemp(dir), nullptr);
  TokenManifest m = example();
  m.shards.clear();
  m.n_shards = 3;
  ShardRecord r;
  r.file = "x", r.sha256 = std::string(64, 'd'), r.bytes = 1, r.samples = {"s"};
  for (uint32_t k : {2u, 0u, 2u, 1u}) {
    r.index = k;
    ASSERT_TRUE(record_token_shard(dir, r, &m).ok());
  }
  ASSERT_EQ(m.shards.size(), 3u);
  for (uint32_t k = 0; k < 3; ++k) EXPECT_EQ(m.shards[k].index, k);
  EXPECT_NE(find_token_shard(m, 1), nullptr);
  EXPECT_EQ(find_token_shard(m, 3), nullptr);
  std::string text;
  ASSERT_TRUE(read_regular_file(std::string(dir) + "/manifest.json", &text, 1u << 20, "manifest").ok());
  EXPECT_EQ(text, manifest_to_json(m));
  ::unlink((std::string(dir) + "/manifest.json").c_str());
  ::rmdir(dir);
}

}  // namespace
}  // namespace dtrt
