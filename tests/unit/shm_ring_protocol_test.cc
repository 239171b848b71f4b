// The shm ring as a protocol (issue 15): the creator's exclusive lock (a second writer on
// a live name is refused, the live ring stays), and a reader that copies the ring's sizes
// once and checks every slot against them — a segment whose header changes after open
// (another process writing it) is no crash, and a slot that disagrees is an error.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstring>
#include <string>
#include <vector>

#include "firmware/token_sink.h"

namespace dtrt {
namespace {

constexpr uint32_t kC = 4;

std::string ring_name(const char* what) { return "/dt-ring-" + std::string(what) + "-" + std::to_string(getpid()); }

Status publish_one(ShmRingSink* sink, uint64_t id) {
  TokenFileHeader h;
  h.frame_id = id;
  h.channels = kC;
  std::vector<float> p(32 * 32 * kC, 0.25f);
  return sink->publish(h, p.data());
}

// A read-write view of the segment, as a hostile or buggy third process would have.
uint8_t* map_rw(const std::string& name, size_t* bytes) {
  const int fd = shm_open(name.c_str(), O_RDWR, 0);
  if (fd < 0) return nullptr;
  *bytes = static_cast<size_t>(lseek(fd, 0, SEEK_END));
  void* m = mmap(nullptr, *bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  close(fd);
  return m == MAP_FAILED ? nullptr : static_cast<uint8_t*>(m);
}

TEST(ShmRingProtocol, ASecondWriterOnALiveNameIsRefused) {
  const std::string name = ring_name("live");
  ShmRingSink first, second;
  ASSERT_TRUE(first.open(name.c_str(), 4, 32 * 32 * kC * 4).ok());
  const Status s = second.open(name.c_str(), 4, 32 * 32 * kC * 4);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::strstr(s.message, "live ring"), nullptr) << s.message;
  ASSERT_TRUE(publish_one(&first, 0).ok());  // the first ring is untouched and still readable
  ShmRingReader r;
  ASSERT_TRUE(r.open(name.c_str()).ok());
  std::vector<uint8_t> out(64 + r.payload_bytes());
  uint64_t last = UINT64_MAX;
  bool got = false;
  ASSERT_TRUE(r.read_latest(&last, out.data(), out.size(), &got, nullptr).ok());
  EXPECT_TRUE(got);
  first.close();
  ShmRingSink third;  // after the first has gone, the name is free again
  EXPECT_TRUE(third.open(name.c_str(), 4, 32 * 32 * kC * 4).ok());
}

TEST(ShmRingProtocol, ReaderUsesTheSizesItValidatedOnce) {
  const std::string name = ring_name("sizes");
  ShmRingSink sink;
  ASSERT_TRUE(sink.open(name.c_str(), 2, 32 * 32 * kC * 4).ok());
  ASSERT_TRUE(publish_one(&sink, 0).ok());
  ShmRingReader r;
  ASSERT_TRUE(r.open(name.c_str()).ok());
  size_t bytes = 0;
  uint8_t* seg = map_rw(name, &bytes);
  ASSERT_NE(seg, nullptr);
  ShmRingHeader* h = reinterpret_cast<ShmRingHeader*>(seg);
  // Sizes that would send the old reader far past the mapping.
  h->payload_bytes = 0xFFFFFF00u, h->slot_bytes = 0x7FFFFFC0u, h->slot_count = 1;
  std::vector<uint8_t> out(64 + r.payload_bytes());
  uint64_t last = UINT64_MAX;
  bool got = false;
  ASSERT_TRUE(r.read_latest(&last, out.data(), out.size(), &got, nullptr).ok());
  EXPECT_TRUE(got);
  EXPECT_EQ(r.payload_bytes(), 32u * 32 * kC * 4);
  // A slot whose token header disagrees with the ring (checksum fixed up, so only the
  // slot check can catch it) is an error naming the frame set, not a wrong-sized copy.
  ASSERT_TRUE(publish_one(&sink, 1).ok());
  uint8_t* slot = seg + sizeof(ShmRingHeader) + 1 * static_cast<size_t>(r.payload_bytes() + 128 + 63) / 64 * 64;
  uint8_t* tok = slot + sizeof(ShmSlotHeader);
  const uint32_t c2 = kC / 2;
  std::memcpy(tok + 52, &c2, 4);  // channels
  reinterpret_cast<ShmSlotHeader*>(slot)->checksum = ring_checksum(tok, 64 + r.payload_bytes());
  const Status s = r.read_latest(&last, out.data(), out.size(), &got, nullptr);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::strstr(s.message, "frame set 1"), nullptr) << s.message;
  munmap(seg, bytes);
}

TEST(ShmRingProtocol, AttachRefusesAGeometryThatDoesNotFit) {
  ShmRingSink sink;
  const std::string name = ring_name("fit");
  ASSERT_TRUE(sink.open(name.c_str(), 2, 32 * 32 * kC * 4).ok());
  size_t bytes = 0;
  uint8_t* seg = map_rw(name, &bytes);
  ASSERT_NE(seg, nullptr);
  std::vector<uint8_t> copy(seg, seg + bytes);
  munmap(seg, bytes);
  ShmRingReader r;
  EXPECT_TRUE(r.attach(copy.data(), copy.size()).ok());
  EXPECT_FALSE(r.attach(copy.data(), copy.size() - 64).ok());  // the last slot is cut off
  ShmRingHeader* h = reinterpret_cast<ShmRingHeader*>(copy.data());
  h->slot_count = 0x10000000u;  // count · slot size overflows 32 bits
  EXPECT_FALSE(r.attach(copy.data(), copy.size()).ok());
}

}  // namespace
}  // namespace dtrt
