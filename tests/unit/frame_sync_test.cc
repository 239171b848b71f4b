// Frame sync (firmware/frame_sync.h) on scripted cameras with exact capture times:
// aligned sets, a stalled camera left out at the deadline, all cameras stalled (returns
// at the deadline, no set), stale frames dropped for newer ones, the largest group within
// one window when phases drift apart, end of stream, stop requests.
#include "firmware/frame_sync.h"

#include <gtest/gtest.h>

#include <csignal>
#include <vector>

namespace dtrt {
namespace {

// A free-running camera: frame k is captured (and ready) at t0 + phase + k·period; it
// stops after `stall_after` frames. No descriptor: the sync sleeps to next_ready_ns().
class ScriptedCamera final : public CameraSource {
 public:
  ScriptedCamera(uint64_t t0, uint64_t phase_ns, uint64_t period_ns, uint64_t stall_after = UINT64_MAX)
      : t0_(t0 + phase_ns), period_(period_ns), stall_after_(stall_after) {
    layout_.width = 8, layout_.height = 2, layout_.stride[0] = 16;
  }
  Status open() override { return Status::Ok(); }
  const ImageLayout& layout() const override { return layout_; }
  Status start() override { return Status::Ok(); }
  FrameWait next_frame(uint64_t, CameraFrame* f, Status*) override {
    if (ended_) return FrameWait::kEnd;
    const uint64_t now = monotonic_ns();
    if (next_ >= stall_after_ || now < t0_ + next_ * period_) return FrameWait::kTimeout;
    f->timestamp_ns = t0_ + next_ * period_;
    f->sequence = next_++;
    f->buffer = 0;
    ++held_;
    ++stats.frames;
    return FrameWait::kFrame;
  }
  void release(const CameraFrame&) override { --held_; }
  void stop() override {}
  uint64_t next_ready_ns() const override { return next_ >= stall_after_ ? UINT64_MAX : t0_ + next_ * period_; }
  void describe(char* b, size_t n) const override { std::snprintf(b, n, "scripted"); }
  int held_ = 0;
  bool ended_ = false;

 private:
  ImageLayout layout_;
  uint64_t t0_, period_, stall_after_, next_ = 0;
};

constexpr uint64_t kMs = 1000000;

struct Rig3 {
  std::vector<std::unique_ptr<ScriptedCamera>> cams;
  CameraSource* ptrs[kMaxCams];
  FrameSync sync;
  Rig3(std::initializer_list<uint64_t> phases_ms, uint64_t period_ms, SyncOptions o,
       std::vector<uint64_t> stall = {}) {
    const uint64_t t0 = monotonic_ns();
    size_t i = 0;
    for (uint64_t p : phases_ms) {
      cams.emplace_back(new ScriptedCamera(t0, p * kMs, period_ms * kMs, i < stall.size() ? stall[i] : UINT64_MAX));
      ptrs[i] = cams.back().get();
      ++i;
    }
    EXPECT_TRUE(sync.init(ptrs, static_cast<uint32_t>(cams.size()), o).ok());
  }
};

SyncOptions opts(uint64_t window_ms, uint64_t deadline_ms) {
  SyncOptions o;
  o.window_ns = window_ms * kMs;
  o.deadline_ns = deadline_ms * kMs;
  return o;
}

TEST(FrameSync, AlignedCamerasGiveCompleteSetsWithinTheWindow) {
  Rig3 r({0, 5, 10}, 20, opts(15, 100));
  FrameSet s;
  for (int i = 0; i < 5; ++i) {
    r.sync.collect(&s);
    EXPECT_EQ(s.valid, 7u) << "set " << i;
    EXPECT_LE(s.t_last - s.t_first, 15 * kMs);
    EXPECT_LT(s.closed_ns - s.started_ns, 100 * kMs);  // complete before the deadline
    r.sync.release(&s);
  }
  for (auto& c : r.cams) EXPECT_EQ(c->held_, 0);
}

TEST(FrameSync, StalledCameraIsInvalidAtTheDeadline) {
  Rig3 r({0, 2, 4}, 10, opts(15, 60), {UINT64_MAX, 1, UINT64_MAX});  // camera 1 stalls after one frame
  FrameSet s;
  r.sync.collect(&s);
  r.sync.release(&s);
  for (int i = 0; i < 3; ++i) {
    r.sync.collect(&s);
    EXPECT_EQ(s.valid, 5u) << "camera 1 must be left out, the others kept";
    const double took_ms = static_cast<double>(s.closed_ns - s.started_ns) * 1e-6;
    EXPECT_GE(took_ms, 59.0);   // waited for camera 1 up to the deadline…
    EXPECT_LT(took_ms, 120.0);  // …and not (much) past it
    r.sync.release(&s);
  }
}

TEST(FrameSync, AllCamerasStalledReturnsAtTheDeadlineWithNoSet) {
  Rig3 r({0, 0, 0}, 10, opts(15, 50), {0, 0, 0});
  FrameSet s;
  const uint64_t t0 = monotonic_ns();
  r.sync.collect(&s);
  const double took_ms = static_cast<double>(monotonic_ns() - t0) * 1e-6;
  EXPECT_EQ(s.valid, 0u);
  EXPECT_GE(took_ms, 49.0);
  EXPECT_LT(took_ms, 110.0);
}

TEST(FrameSync, StaleFramesAreDroppedForTheNewest) {
  // Cameras have been running for 100 ms before the first set: 10 frames wait in each.
  const uint64_t t0 = monotonic_ns() - 100 * kMs;
  ScriptedCamera a(t0, 0, 10 * kMs), b(t0, 3 * kMs, 10 * kMs);
  CameraSource* ptrs[2] = {&a, &b};
  FrameSync sync;
  ASSERT_TRUE(sync.init(ptrs, 2, opts(12, 100)).ok());
  FrameSet s;
  sync.collect(&s);
  EXPECT_EQ(s.valid, 3u);
  EXPECT_GE(s.frames[0].sequence, 9u);  // the newest, not the first queued
  EXPECT_GE(s.frames[1].sequence, 9u);
  EXPECT_GE(a.stats.dropped, 8u);
  EXPECT_GE(s.t_first + 12 * kMs, s.started_ns);  // nothing older than one window before the set
  sync.release(&s);
  EXPECT_EQ(a.held_, 0);
  EXPECT_EQ(b.held_, 0);
}

TEST(FrameSync, DriftedPhasesKeepTheLargestGroupInOneWindow) {
  // Period 40 ms; cameras 0 and 1 are 1 ms apart, camera 2 is 20 ms away: no window of 5 ms
  // holds all three, so the set closes at the deadline with cameras 0 and 1.
  Rig3 r({0, 1, 21}, 40, opts(5, 60));
  FrameSet s;
  for (int i = 0; i < 3; ++i) {
    r.sync.collect(&s);
    EXPECT_EQ(s.valid, 3u) << "set " << i;
    EXPECT_LE(s.t_last - s.t_first, 5 * kMs);
    r.sync.release(&s);
  }
}

TEST(FrameSync, EndedStreamsAndStopRequests) {
  Rig3 r({0, 0}, 10, opts(15, 50));
  r.cams[1]->ended_ = true;
  FrameSet s;
  r.sync.collect(&s);
  EXPECT_EQ(s.ended, 2u);
  EXPECT_EQ(s.valid, 1u);
  EXPECT_LT(s.closed_ns - s.started_ns, 50 * kMs);  // an ended camera is not waited for
  r.sync.release(&s);

  Rig3 q({0}, 10, opts(15, 500), {0});
  volatile sig_atomic_t stop = 1;
  const uint64_t t0 = monotonic_ns();
  q.sync.collect(&s, &stop);
  EXPECT_TRUE(s.stopped);
  EXPECT_LT(monotonic_ns() - t0, 400 * kMs);
}

TEST(FrameSync, RejectsBadOptions) {
  ScriptedCamera a(monotonic_ns(), 0, kMs);
  CameraSource* p[1] = {&a};
  FrameSync sync;
  EXPECT_FALSE(sync.init(p, 0, SyncOptions()).ok());
  EXPECT_FALSE(sync.init(p, 1, opts(0, 10)).ok());
  EXPECT_TRUE(sync.init(p, 1, opts(1, 10)).ok());
}

}  // namespace
}  // namespace dtrt
