// Frame sync (firmware/frame_sync.h) on scripted cameras with exact capture times, on a
// simulated clock (waiting advances it to the wake-up time), so every timing below is
// exact and no check depends on how loaded the machine is:
// aligned sets, a stalled camera left out at the deadline, all cameras stalled (returns
// at the deadline, no set), stale frames dropped for newer ones, the largest group within
// one window when phases drift apart, end of stream, stop requests.
#include "firmware/frame_sync.h"

#include <gtest/gtest.h>

#include <csignal>
#include <vector>

namespace dtrt {
namespace {

constexpr uint64_t kMs = 1000000;

// Time passes only while the sync waits; the scripted cameras have no descriptors.
class SimClock final : public SyncClock {
 public:
  uint64_t now_ns() override { return now_; }
  void wait(pollfd*, nfds_t n, int timeout_ms) override {
    EXPECT_EQ(n, 0u) << "scripted cameras have no descriptor to poll";
    now_ += static_cast<uint64_t>(timeout_ms) * kMs;
    ++waits;
  }
  uint64_t now_ = 1000 * kMs;
  int waits = 0;
};

// A free-running camera: frame k is captured (and ready) at t0 + phase + k·period; it
// stops after `stall_after` frames. No descriptor: the sync sleeps to next_ready_ns().
class ScriptedCamera final : public CameraSource {
 public:
  ScriptedCamera(SimClock* clock, uint64_t t0, uint64_t phase_ns, uint64_t period_ns,
                 uint64_t stall_after = UINT64_MAX)
      : clock_(clock), t0_(t0 + phase_ns), period_(period_ns), stall_after_(stall_after) {
    layout_.width = 8, layout_.height = 2, layout_.stride[0] = 16;
  }
  Status open() override { return Status::Ok(); }
  const ImageLayout& layout() const override { return layout_; }
  Status start() override { return Status::Ok(); }
  FrameWait next_frame(uint64_t, CameraFrame* f, Status* err) override {
    if (ended_) return FrameWait::kEnd;
    if (next_ >= error_after) {
      if (err) *err = make_status(StatusCode::kIoError, "scripted camera error");
      return FrameWait::kError;
    }
    const uint64_t now = clock_->now_ns();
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
  uint64_t error_after = UINT64_MAX;  // frames delivered before every call is an error

 private:
  ImageLayout layout_;
  SimClock* clock_;
  uint64_t t0_, period_, stall_after_, next_ = 0;
};

struct Rig3 {
  SimClock clock;
  std::vector<std::unique_ptr<ScriptedCamera>> cams;
  CameraSource* ptrs[kMaxCams];
  FrameSync sync;
  Rig3(std::initializer_list<uint64_t> phases_ms, uint64_t period_ms, SyncOptions o,
       std::vector<uint64_t> stall = {}) {
    const uint64_t t0 = clock.now_ns();
    size_t i = 0;
    for (uint64_t p : phases_ms) {
      cams.emplace_back(new ScriptedCamera(&clock, t0, p * kMs, period_ms * kMs, i < stall.size() ? stall[i] : UINT64_MAX));
      ptrs[i] = cams.back().get();
      ++i;
    }
    EXPECT_TRUE(sync.init(ptrs, static_cast<uint32_t>(cams.size()), o, &clock).ok());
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
    // Waited for camera 1 up to the deadline (poll's 1 ms granularity), not past it.
    EXPECT_GE(s.closed_ns - s.started_ns, 60 * kMs);
    EXPECT_LE(s.closed_ns - s.started_ns, 61 * kMs);
    r.sync.release(&s);
  }
}

// A camera that fails (kError) is left out at once: the set closes with the others, long
// before the deadline, and says which camera failed.
TEST(FrameSync, FailedCameraDoesNotHoldTheSetToTheDeadline) {
  Rig3 r({0, 2, 4}, 10, opts(15, 200));
  r.cams[1]->error_after = 1;
  FrameSet s;
  r.sync.collect(&s);
  r.sync.release(&s);
  r.sync.collect(&s);
  EXPECT_EQ(s.failed, 2u);
  EXPECT_EQ(s.valid, 5u);
  EXPECT_LT(s.closed_ns - s.started_ns, 50 * kMs) << "waited for the failed camera";
  r.sync.release(&s);
}

TEST(FrameSync, AllCamerasStalledReturnsAtTheDeadlineWithNoSet) {
  Rig3 r({0, 0, 0}, 10, opts(15, 50), {0, 0, 0});
  FrameSet s;
  const uint64_t t0 = r.clock.now_ns();
  r.sync.collect(&s);
  EXPECT_EQ(s.valid, 0u);
  EXPECT_GE(r.clock.now_ns() - t0, 50 * kMs);
  EXPECT_LE(r.clock.now_ns() - t0, 51 * kMs);
}

TEST(FrameSync, StaleFramesAreDroppedForTheNewest) {
  // Cameras have been running for 100 ms before the first set: 10 frames wait in each.
  SimClock clock;
  const uint64_t t0 = clock.now_ns() - 100 * kMs;
  ScriptedCamera a(&clock, t0, 0, 10 * kMs), b(&clock, t0, 3 * kMs, 10 * kMs);
  CameraSource* ptrs[2] = {&a, &b};
  FrameSync sync;
  ASSERT_TRUE(sync.init(ptrs, 2, opts(12, 100), &clock).ok());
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
    EXPECT_GE(s.closed_ns - s.started_ns, 60 * kMs);  // camera 2 was waited for, to the deadline
    r.sync.release(&s);
  }
}

TEST(FrameSync, CamerasBehindTheNewestCatchUpToIt) {
  // Camera 2 runs 7 ms behind the others, window 5 ms: the first frames of cameras 0 and 1
  // are too old for camera 2's, so both take their next frames and all three fit.
  Rig3 r({0, 1, 7}, 10, opts(5, 60));
  FrameSet s;
  for (int i = 0; i < 3; ++i) {
    r.sync.collect(&s);
    EXPECT_EQ(s.valid, 7u) << "set " << i;
    EXPECT_LE(s.t_last - s.t_first, 5 * kMs);
    EXPECT_LT(s.closed_ns - s.started_ns, 60 * kMs);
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
  q.sync.collect(&s, &stop);
  EXPECT_TRUE(s.stopped);
  EXPECT_EQ(s.valid, 0u);
  EXPECT_EQ(q.clock.waits, 0);  // the stop request is honoured before any wait
}

TEST(FrameSync, RejectsBadOptions) {
  SimClock clock;
  ScriptedCamera a(&clock, clock.now_ns(), 0, kMs);
  CameraSource* p[1] = {&a};
  FrameSync sync;
  EXPECT_FALSE(sync.init(p, 0, SyncOptions(), &clock).ok());
  EXPECT_FALSE(sync.init(p, 1, opts(0, 10), &clock).ok());
  EXPECT_FALSE(sync.init(p, 1, opts(1, 10), nullptr).ok());
  EXPECT_TRUE(sync.init(p, 1, opts(1, 10), &clock).ok());
  EXPECT_TRUE(sync.init(p, 1, opts(1, 10)).ok());  // the real clock by default
}

}  // namespace
}  // namespace dtrt
