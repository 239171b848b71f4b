// The .dtraw input path (firmware/dtraw_reader.h, issue 15): sizes from the file, not
// the header alone; a crafted header with a huge stride is refused (its plane sizes used
// to be truncated to 32 bits and the replay read past the mapping); a partial last frame
// is left out and the whole frames replay; a file that shrinks while it plays is an
// error for that frame and then a shorter stream (pread: no SIGBUS).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "firmware/dtraw_reader.h"
#include "firmware/frame_recorder.h"
#include "firmware/replay_source.h"

namespace dtrt {
namespace {

ImageLayout rgb_layout(uint32_t w, uint32_t h) {
  ImageLayout l;
  l.format = PixelFormat::kRGB24;
  l.width = w, l.height = h, l.stride[0] = 3 * w;
  return l;
}

std::string temp_dir() {
  char t[] = "/tmp/dt-dtraw-XXXXXX";
  return mkdtemp(t);
}

// A recording of n frames of a 16x8 RGB24 stream; frame k's bytes are all k + 1.
std::string record(const std::string& dir, int n) {
  const ImageLayout l = rgb_layout(16, 8);
  const std::string path = dir + "/cam.dtraw";
  FrameRecorder rec;
  EXPECT_TRUE(rec.open(path.c_str(), l).ok());
  std::vector<uint8_t> px(image_plane_bytes(l, 0));
  for (int k = 0; k < n; ++k) {
    std::memset(px.data(), k + 1, px.size());
    CameraFrame f;
    f.image.plane[0] = px.data(), f.image.bytes[0] = px.size();
    f.timestamp_ns = 1000u * k, f.sequence = static_cast<uint64_t>(k);
    EXPECT_TRUE(rec.write(f).ok());
  }
  return path;
}

void write_bytes(const std::string& path, const std::vector<uint8_t>& b) {
  FILE* f = std::fopen(path.c_str(), "wb");
  std::fwrite(b.data(), 1, b.size(), f);
  std::fclose(f);
}

TEST(Dtraw, HugeStrideHeaderIsRefusedNotTruncated) {
  // The 448-byte file: RGB24 64x2 with a stride of 2^32 - 64, whose plane 0 is
  // 2^32 + 128 bytes; truncated to 32 bits the header check saw 128-byte frames.
  ImageLayout l = rgb_layout(64, 2);
  l.stride[0] = 0xFFFFFFC0u;
  DtrawHeader h;
  const Status made = make_dtraw_header(l, &h);
  ASSERT_FALSE(made.ok());
  EXPECT_NE(std::strstr(made.message, "bytes per frame"), nullptr) << made.message;
  std::vector<uint8_t> file(448, 0);
  const uint32_t fields[] = {1, 64, 3, 64, 2, 0xFFFFFFC0u, 0, 0, 0, 192, 128};
  std::memcpy(file.data(), "DTRAW\0\0\0", 8);
  std::memcpy(file.data() + 8, fields, sizeof fields);
  const std::string dir = temp_dir();
  write_bytes(dir + "/crafted.dtraw", file);
  DtrawReader r;
  const Status s = r.open((dir + "/crafted.dtraw").c_str());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(std::strstr(s.message, "crafted.dtraw"), nullptr) << s.message;
  EXPECT_NE(std::strstr(s.message, "bytes per frame"), nullptr) << s.message;
  std::system(("rm -rf " + dir).c_str());
}

TEST(Dtraw, PartialTailReplaysTheWholeFrames) {
  const std::string dir = temp_dir();
  const std::string path = record(dir, 3);
  FILE* f = std::fopen(path.c_str(), "ab");
  std::fwrite("half a frame", 1, 12, f);  // what a killed recorder leaves
  std::fclose(f);
  DtrawReader r;
  ASSERT_TRUE(r.open(path.c_str()).ok());
  EXPECT_EQ(r.plan().frames, 3u);
  EXPECT_EQ(r.plan().tail_bytes, 12u);
  ReplayOptions o;
  std::snprintf(o.path, sizeof o.path, "%s", path.c_str());
  ReplaySource rp(o);
  ASSERT_TRUE(rp.open().ok());
  ASSERT_TRUE(rp.start().ok());
  for (int k = 0; k < 3; ++k) {
    CameraFrame fr;
    ASSERT_EQ(rp.next_frame(0, &fr, nullptr), FrameWait::kFrame);
    EXPECT_EQ(fr.image.plane[0][0], k + 1);
    rp.release(fr);
  }
  CameraFrame fr;
  EXPECT_EQ(rp.next_frame(0, &fr, nullptr), FrameWait::kEnd);
  std::system(("rm -rf " + dir).c_str());
}

TEST(Dtraw, ShrinkingFileIsAnErrorThenAShorterStream) {
  const std::string dir = temp_dir();
  const std::string path = record(dir, 4);
  ReplayOptions o;
  std::snprintf(o.path, sizeof o.path, "%s", path.c_str());
  ReplaySource rp(o);
  ASSERT_TRUE(rp.open().ok());
  ASSERT_TRUE(rp.start().ok());
  CameraFrame fr;
  ASSERT_EQ(rp.next_frame(0, &fr, nullptr), FrameWait::kFrame);
  rp.release(fr);
  // Another process cuts the file to its header plus one and a half records.
  DtrawReader probe;
  ASSERT_TRUE(probe.open(path.c_str()).ok());
  const uint64_t rec = probe.plan().header.record_bytes;
  ASSERT_EQ(truncate(path.c_str(), static_cast<off_t>(64 + rec + rec / 2)), 0);
  Status err;
  EXPECT_EQ(rp.next_frame(0, &fr, &err), FrameWait::kError);
  EXPECT_NE(std::strstr(err.message, "shrank"), nullptr) << err.message;
  EXPECT_EQ(rp.stats.errors, 1u);
  EXPECT_EQ(rp.frame_count(), 1u);
  EXPECT_EQ(rp.next_frame(0, &fr, &err), FrameWait::kEnd);
  // Cut to nothing: a looping replay ends too, rather than dividing by zero frames.
  o.loop = true;
  ReplaySource lp(o);
  ASSERT_TRUE(lp.open().ok());
  ASSERT_TRUE(lp.start().ok());
  ASSERT_EQ(truncate(path.c_str(), 10), 0);
  EXPECT_EQ(lp.next_frame(0, &fr, &err), FrameWait::kEnd);
  EXPECT_EQ(lp.next_frame(0, &fr, &err), FrameWait::kEnd);
  std::system(("rm -rf " + dir).c_str());
}

TEST(Dtraw, PlanTakesTheBoundsFromTheFileLength) {
  DtrawHeader h;
  ASSERT_TRUE(make_dtraw_header(rgb_layout(16, 8), &h).ok());
  uint8_t b[64];
  std::memcpy(b, &h, 64);
  DtrawPlan p;
  EXPECT_FALSE(plan_dtraw(b, 64, 64, &p).ok());                       // no whole frame
  EXPECT_FALSE(plan_dtraw(b, 64, 63, &p).ok());                       // shorter than the header
  ASSERT_TRUE(plan_dtraw(b, 64, 64 + 5ull * h.record_bytes + 1, &p).ok());
  EXPECT_EQ(p.frames, 5u);
  EXPECT_EQ(p.tail_bytes, 1u);
  ASSERT_TRUE(plan_dtraw(b, 64, UINT64_MAX, &p).ok());                // no overflow on any length
  EXPECT_EQ(p.frames, (UINT64_MAX - 64) / h.record_bytes);
}

}  // namespace
}  // namespace dtrt
