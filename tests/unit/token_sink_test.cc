// Token sinks (firmware/token_sink.h): file and directory sequences read back as .dtt,
// and the shared-memory ring: header layout, seqlock reads, a writer lapping a reader in
// another thread without a torn copy ever passing the checksum. (The two-process run is
// tests/camera/test_drivetok.py: drivetok --shm with dt-token-reader.)
#include "firmware/token_sink.h"

#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

namespace dtrt {
namespace {

TokenFileHeader header(uint64_t id, uint32_t c) {
  TokenFileHeader h;
  h.frame_id = id;
  h.capture_timestamp_ns = 1000 + id;
  h.camera_valid = 0x3f;
  h.channels = c;
  return h;
}

std::vector<float> payload(uint64_t id, uint32_t c) {
  std::vector<float> p(32 * 32 * c);
  for (size_t i = 0; i < p.size(); ++i) p[i] = static_cast<float>(id) + static_cast<float>(i) * 1e-3f;
  return p;
}

// Per process: two test runs on one machine (the host suite beside the aarch64 one under
// qemu) must not open each other's rings.
std::string unique_ring_name(const char* what) {
  return "/dt-unit-ring-" + std::string(what) + "-" + std::to_string(getpid());
}

std::string temp_dir() {
  char t[] = "/tmp/dt-sink-XXXXXX";
  return mkdtemp(t);
}

TEST(FileSink, SingleFileAndDirectorySequence) {
  const std::string dir = temp_dir();
  FileSink one;
  ASSERT_TRUE(one.open((dir + "/t.dtt").c_str(), "").ok());
  for (uint64_t id = 0; id < 3; ++id) ASSERT_TRUE(one.publish(header(id, 8), payload(id, 8).data()).ok());
  TokenFileHeader h;
  std::vector<uint8_t> data;
  ASSERT_TRUE(read_token_file(dir + "/t.dtt", &h, &data, 8).ok());
  EXPECT_EQ(h.frame_id, 2u);  // replaced every frame set: the last one remains
  EXPECT_EQ(std::memcmp(data.data(), payload(2, 8).data(), data.size()), 0);
  EXPECT_NE(access((dir + "/t.dtt.tmp").c_str(), F_OK), 0);

  FileSink seq;
  ASSERT_TRUE(seq.open("", dir.c_str()).ok());
  for (uint64_t id = 5; id < 7; ++id) ASSERT_TRUE(seq.publish(header(id, 8), payload(id, 8).data()).ok());
  ASSERT_TRUE(read_token_file(dir + "/tokens_000005.dtt", &h, &data, 8).ok());
  EXPECT_EQ(h.frame_id, 5u);
  EXPECT_EQ(h.camera_valid, 0x3fu);
  ASSERT_TRUE(read_token_file(dir + "/tokens_000006.dtt", &h, &data, 8).ok());
  EXPECT_EQ(std::string(seq.last_path()), dir + "/tokens_000006.dtt");

  FileSink bad;
  EXPECT_FALSE(bad.open("", (dir + "/missing").c_str()).ok());
  EXPECT_FALSE(bad.open("a", "b").ok());
  TokenFileHeader wrong = header(1, 8);
  wrong.magic[0] = 'X';
  EXPECT_FALSE(one.publish(wrong, payload(1, 8).data()).ok());
  std::system(("rm -rf " + dir).c_str());
}

TEST(ShmRing, LayoutPublishAndRead) {
  const std::string name_s = unique_ring_name("a");
  const char* name = name_s.c_str();
  const uint32_t C = 16;
  const size_t bytes = 32 * 32 * C * 4;
  ShmRingSink ring;
  ASSERT_TRUE(ring.open(name, 3, bytes).ok());
  ShmRingReader rd;
  ASSERT_TRUE(rd.open(name).ok());
  EXPECT_EQ(rd.payload_bytes(), bytes);
  std::vector<uint8_t> out(64 + bytes);
  uint64_t last = UINT64_MAX, torn = 0;
  bool got = true;
  ASSERT_TRUE(rd.read_latest(&last, out.data(), out.size(), &got, &torn).ok());
  EXPECT_FALSE(got);  // nothing published yet
  for (uint64_t id = 0; id < 5; ++id) ASSERT_TRUE(ring.publish(header(id, C), payload(id, C).data()).ok());
  EXPECT_EQ(rd.published(), 5u);
  ASSERT_TRUE(rd.read_latest(&last, out.data(), out.size(), &got, &torn).ok());
  ASSERT_TRUE(got);
  EXPECT_EQ(last, 4u);
  TokenFileHeader h;
  ASSERT_TRUE(decode_token_header(out.data(), out.size(), &h).ok());
  EXPECT_EQ(h.frame_id, 4u);
  EXPECT_EQ(std::memcmp(out.data() + 64, payload(4, C).data(), bytes), 0);
  ASSERT_TRUE(rd.read_latest(&last, out.data(), out.size(), &got, &torn).ok());
  EXPECT_FALSE(got);  // nothing newer
  EXPECT_FALSE(rd.writer_stopped());
  EXPECT_FALSE(ring.publish(header(9, C + 1), payload(9, C + 1).data()).ok());  // wrong payload size
  ring.close();
  EXPECT_TRUE(rd.writer_stopped());  // the reader's mapping outlives the name
  ShmRingReader gone;
  EXPECT_FALSE(gone.open(name).ok());  // unlinked
  ShmRingSink bad;
  EXPECT_FALSE(bad.open("no-slash", 4, bytes).ok());
  EXPECT_FALSE(bad.open("/x", 1, bytes).ok());
}

// A writer publishing as fast as it can into 2 slots and a reader copying concurrently:
// the reader sees only increasing frame sets whose checksums hold, and the seqlock
// rejects copies the writer overwrote.
TEST(ShmRing, ConcurrentWriterNeverYieldsATornFrame) {
  const std::string name_s = unique_ring_name("b");
  const char* name = name_s.c_str();
  const uint32_t C = 64;
  const size_t bytes = 32 * 32 * C * 4;
  ShmRingSink ring;
  ASSERT_TRUE(ring.open(name, 2, bytes).ok());
  ShmRingReader rd;
  ASSERT_TRUE(rd.open(name).ok());
  std::atomic<bool> done{false};
  std::thread writer([&] {
    std::vector<float> p(32 * 32 * C);
    for (uint64_t id = 0; id < 3000; ++id) {
      for (size_t i = 0; i < p.size(); i += 97) p[i] = static_cast<float>(id);
      ring.publish(header(id, C), p.data());
    }
    done = true;
  });
  std::vector<uint8_t> out(64 + bytes);
  uint64_t last = UINT64_MAX, torn = 0, reads = 0, prev = 0;
  bool ok = true;
  while (!done.load()) {
    bool got = false;
    Status st = rd.read_latest(&last, out.data(), out.size(), &got, &torn);
    if (!st.ok()) {
      ok = false;
      ADD_FAILURE() << st.message;
      break;
    }
    if (got) {
      TokenFileHeader h;
      ASSERT_TRUE(decode_token_header(out.data(), out.size(), &h).ok());
      EXPECT_EQ(h.frame_id, last);
      if (reads) {
        EXPECT_GT(last, prev);
      }
      prev = last;
      ++reads;
    }
  }
  writer.join();
  EXPECT_TRUE(ok);
  EXPECT_GT(reads, 0u);
  std::printf("ring: %llu consistent reads, %llu copies discarded by the seqlock\n",
              static_cast<unsigned long long>(reads), static_cast<unsigned long long>(torn));
}

}  // namespace
}  // namespace dtrt
