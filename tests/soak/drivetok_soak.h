// The soak through drivetok itself (dt-soak --drivetok; make soak): the real program
// (drivetok_main) on six synthetic cameras, with faults injected on a schedule through
// DrivetokHooks' wrappers, checked every frame set:
//
//   set f mod 20 == 3   camera 1 stalls (no frame before the deadline)   -> invalid for the set
//                   6   camera 2 delivers a short frame                 -> preprocessing refuses it: invalid
//                   9   camera 3 delivers a corrupt frame (an error)      -> counted, invalid for the set
//                  12   camera 4 delivers a stale timestamp (10 s old)    -> dropped as stale: invalid
//                  15   every camera stalls                               -> not tokenised, nothing published
//                  18   the file sink fails                               -> counted, retried next set; the ring goes on
//
// Every faulted camera skips exactly the frame of that set, so frame set f is always made
// of frame f of the cameras that delivered; a second, fault-free chain (its own synthetic
// sources, preprocessing and Pipeline, single-threaded) reruns that frame with the same
// camera mask and must give bit-identical tokens. Also checked: the mask of every set is
// the one the schedule implies, the empty sets are not published, the file sink failed
// exactly as often as injected and recovered each time, no heap call after start-up, RSS
// flat (±64 KiB) after a warm-up of a quarter of the run. Test code: one wrapper source
// per camera (FaultySource), two wrapper sinks (FlakySink on the file, CheckingSink on
// the ring).
#pragma once
#include <fcntl.h>
#include <unistd.h>

#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "firmware/camera_chain.h"
#include "firmware/camera_spec.h"
#include "firmware/drivetok_app.h"
#include "firmware/token_sink.h"
#include "host/host_runtime.h"
#include "host/rig_file.h"

namespace soak {

using namespace dtrt;

constexpr long kBlock = 20;
enum Fault { kNone, kStall, kShort, kCorrupt, kStale, kAllStall, kSinkFail };

inline Fault fault_of(long f, uint32_t cam) {
  switch (f % kBlock) {
    case 3: return cam == 1 ? kStall : kNone;
    case 6: return cam == 2 ? kShort : kNone;
    case 9: return cam == 3 ? kCorrupt : kNone;
    case 12: return cam == 4 ? kStale : kNone;
    case 15: return kAllStall;
    default: return kNone;
  }
}
inline bool sink_fails(long f) { return f % kBlock == 18; }
inline uint32_t expected_mask(long f) {
  switch (f % kBlock) {
    case 3: return 0x3f & ~(1u << 1);
    case 6: return 0x3f & ~(1u << 2);
    case 9: return 0x3f & ~(1u << 3);
    case 12: return 0x3f & ~(1u << 4);
    case 15: return 0;
    default: return 0x3f;
  }
}

// Resident pages in KiB, read with plain syscalls into a stack buffer (no heap).
inline long rss_kib_now() {
  char buf[128];
  const int fd = open("/proc/self/statm", O_RDONLY);
  if (fd < 0) return -1;
  const ssize_t n = read(fd, buf, sizeof buf - 1);
  close(fd);
  if (n <= 0) return -1;
  buf[n] = 0;
  long size = 0, resident = 0;
  if (std::sscanf(buf, "%ld %ld", &size, &resident) != 2) return -1;
  return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

// Wraps one camera's source. Frame set f (told by DrivetokHooks::set_starting) gets the
// inner source's frame f, used or skipped: before delivering, the wrapper drops the inner
// frames of sets it missed, so a fault never shifts the frames of later sets.
class FaultySource final : public CameraSource {
 public:
  FaultySource(std::unique_ptr<CameraSource> inner, uint32_t cam, const long* set)
      : inner_(std::move(inner)), cam_(cam), set_(set) {}
  Status open() override { return inner_->open(); }
  const ImageLayout& layout() const override { return inner_->layout(); }
  Status start() override { return inner_->start(); }
  void stop() override { inner_->stop(); }
  void describe(char* buf, size_t n) const override { inner_->describe(buf, n); }
  int wait_fd() const override { return -1; }
  uint64_t next_ready_ns() const override { return stalled() ? UINT64_MAX : inner_->next_ready_ns(); }
  // Live only while a stale frame is out: frame sync ignores on-demand timestamps.
  bool on_demand() const override { return stale_set_ != *set_; }
  void release(const CameraFrame& f) override {
    CameraFrame back = f;
    back.image.bytes[0] = full_bytes_;  // a short frame goes back whole
    inner_->release(back);
  }

  FrameWait next_frame(uint64_t deadline, CameraFrame* frame, Status* error) override {
    if (stalled()) return FrameWait::kTimeout;
    const uint64_t f = static_cast<uint64_t>(*set_);
    for (; n_ <= f; ++n_) {  // the inner frames up to this set's; only this set's is kept
      const FrameWait r = inner_->next_frame(deadline, frame, error);
      if (r != FrameWait::kFrame) return r;
      if (n_ < f) inner_->release(*frame);
    }
    full_bytes_ = frame->image.bytes[0];
    const Fault fault = fault_of(static_cast<long>(f), cam_);
    if (fault == kStall || fault == kAllStall || fault == kCorrupt) {
      inner_->release(*frame);
      stalled_set_ = *set_;
      if (fault != kCorrupt) return FrameWait::kTimeout;
      ++stats.errors;
      if (error) *error = make_status(StatusCode::kIoError, "injected corrupt frame");
      return FrameWait::kError;
    }
    ++stats.frames;
    if (fault == kShort) frame->image.bytes[0] /= 2;
    if (fault == kStale) {
      frame->timestamp_ns -= 10000000000ull;
      stale_set_ = stalled_set_ = *set_;  // and no fresh frame before the deadline
    }
    return FrameWait::kFrame;
  }

 private:
  bool stalled() const { return stalled_set_ == *set_; }
  std::unique_ptr<CameraSource> inner_;
  uint32_t cam_;
  const long* set_;
  long stalled_set_ = -1, stale_set_ = -1;
  uint64_t n_ = 0;
  size_t full_bytes_ = 0;
};

// What the wrapper sinks saw; kept in the soak, which outlives drivetok's sinks.
struct SinkCounts {
  long calls = 0, injected = 0, late_retries = 0;                       // the file sink
  long published = 0, mask_mismatches = 0, token_mismatches = 0;        // the ring
  long rss_start = -1, rss_end = -1;
};

// The file sink, failing on the schedule; counts what reached it.
class FlakySink final : public TokenSink {
 public:
  FlakySink(std::unique_ptr<TokenSink> inner, SinkCounts* n) : inner_(std::move(inner)), n_(n) {}
  Status publish(const TokenFileHeader& h, const void* payload, const TokenProvenance* prov = nullptr) override {
    ++n_->calls;
    if (sink_fails(static_cast<long>(h.frame_id))) {
      ++n_->injected;
      last_failed_ = static_cast<long>(h.frame_id);
      return make_status(StatusCode::kIoError, "injected sink failure");
    }
    if (last_failed_ >= 0 && static_cast<long>(h.frame_id) != last_failed_ + 1) ++n_->late_retries;
    last_failed_ = -1;
    return inner_->publish(h, payload, prov);
  }
  void close() override { inner_->close(); }
  void describe(char* buf, size_t n) const override { inner_->describe(buf, n); }

 private:
  std::unique_ptr<TokenSink> inner_;
  SinkCounts* n_;
  long last_failed_ = -1;
};

// The fault-free rerun: its own cameras (same specs), preprocessing and Pipeline.
struct Reference {
  HostModel model;
  Rig model_rig;
  std::vector<CameraChain> cams;
  std::vector<uint64_t> next;  // the next frame each reference camera would render
  HostPipeline pipe;
};

// The ring sink, checking every published set against the rerun and the schedule. The
// rerun runs on a thread of its own, overlapping drivetok's next set (about half the soak's
// work): publish() copies the tokens into one of kSlots buffers made at start-up (waiting
// while all are full, so the rerun never falls more than kSlots sets behind) and the
// checker thread takes them in order. Nothing is allocated per set; close() (or the
// destructor) lets the checker finish every queued set before the counts are read.
class CheckingSink final : public TokenSink {
 public:
  static constexpr int kSlots = 4;
  CheckingSink(std::unique_ptr<TokenSink> inner, Reference* ref, long frames, SinkCounts* n)
      : inner_(std::move(inner)), ref_(ref), warmup_(frames / 4), n_(n) {
    const size_t bytes = ref_->pipe.pipe->scene_tokens().nbytes();
    for (Slot& s : slots_) s.tokens.assign(bytes, 0);
    checker_ = std::thread([this] { check_loop(); });
  }
  ~CheckingSink() override { finish(); }
  Status publish(const TokenFileHeader& h, const void* payload, const TokenProvenance* prov = nullptr) override {
    const long f = static_cast<long>(h.frame_id);
    ++n_->published;
    if (h.camera_valid != expected_mask(f) && n_->mask_mismatches++ < 5)
      std::fprintf(stderr, "soak: set %ld mask 0x%x, expected 0x%x\n", f, h.camera_valid, expected_mask(f));
    queue_rerun(f, h.camera_valid, payload);
    if (f >= warmup_ && n_->rss_start < 0) n_->rss_start = rss_kib_now();
    n_->rss_end = rss_kib_now();
    return inner_->publish(h, payload, prov);
  }
  void close() override {
    finish();
    inner_->close();
  }
  void describe(char* buf, size_t n) const override { inner_->describe(buf, n); }

 private:
  struct Slot {
    long f = 0;
    uint32_t valid = 0;
    std::vector<uint8_t> tokens;
  };

  void queue_rerun(long f, uint32_t valid, const void* payload) {
    std::unique_lock<std::mutex> lock(mu_);
    space_.wait(lock, [this] { return queued_ < kSlots; });
    Slot& s = slots_[(head_ + queued_) % kSlots];
    s.f = f, s.valid = valid;
    std::memcpy(s.tokens.data(), payload, s.tokens.size());
    ++queued_;
    work_.notify_one();
  }
  void check_loop() {
    for (;;) {
      std::unique_lock<std::mutex> lock(mu_);
      work_.wait(lock, [this] { return queued_ > 0 || done_; });
      if (queued_ == 0) return;  // done and drained
      Slot& s = slots_[head_];
      lock.unlock();  // the slot is the checker's until it is released below
      const bool same = rerun(s.f, s.valid, s.tokens.data());
      lock.lock();
      if (!same && n_->token_mismatches++ < 5)
        std::fprintf(stderr, "soak: set %ld: tokens differ from the fault-free rerun\n", s.f);
      head_ = (head_ + 1) % kSlots, --queued_;
      space_.notify_one();
    }
  }
  void finish() {
    if (!checker_.joinable()) return;
    {
      std::lock_guard<std::mutex> lock(mu_);
      done_ = true;
    }
    work_.notify_one();
    checker_.join();
  }

  bool rerun(long f, uint32_t valid, const void* payload) {
    float* input = ref_->pipe.pipe->input().f32();
    const ModelConfig& cfg = ref_->model.file.config;
    const size_t cam_floats = 3u * cfg.img_h * cfg.img_w;
    for (uint32_t c = 0; c < ref_->cams.size(); ++c) {
      float* dst = input + c * cam_floats;
      std::memset(dst, 0, cam_floats * sizeof(float));
      CameraSource* src = ref_->cams[c].source();
      for (; ref_->next[c] <= static_cast<uint64_t>(f); ++ref_->next[c]) {
        CameraFrame fr;
        if (src->next_frame(0, &fr, nullptr) != FrameWait::kFrame) return false;
        Status unused;
        if (ref_->next[c] == static_cast<uint64_t>(f) && (valid >> c & 1u)) ref_->cams[c].take(fr, dst, &unused);
        src->release(fr);
      }
    }
    if (!ref_->pipe.pipe->run(valid).ok()) return false;
    const TensorView t = ref_->pipe.pipe->scene_tokens();
    return std::memcmp(t.data, payload, t.nbytes()) == 0;
  }
  std::unique_ptr<TokenSink> inner_;
  Reference* ref_;
  long warmup_;
  SinkCounts* n_;
  Slot slots_[kSlots];
  int head_ = 0, queued_ = 0;  // the oldest queued slot and how many are queued (under mu_)
  bool done_ = false;
  std::mutex mu_;
  std::condition_variable work_, space_;
  std::thread checker_;
};

struct Soak {
  std::string model_path, rig_path;
  long frames = 0;
  long set = 0;  // the frame set drivetok is collecting (DrivetokHooks::set_starting)
  std::vector<std::string> specs;
  Reference ref;
  SinkCounts counts;
  bool wrapped_file = false, wrapped_ring = false;
  long heap_calls = -1, sets = 0;
};

inline Status set_up_reference(Soak* s) {
  DTRT_RETURN_IF_ERROR(load_model(s->model_path, &s->ref.model));
  Rig rig;
  DTRT_RETURN_IF_ERROR(load_rig_file(s->rig_path, &rig));
  s->ref.model_rig = rig;
  s->ref.cams.resize(rig.n_cams);
  s->ref.next.assign(rig.n_cams, 0);
  for (uint32_t c = 0; c < rig.n_cams; ++c) {
    CameraSpec spec;
    DTRT_RETURN_IF_ERROR(parse_camera_spec(s->specs[c].c_str(), &spec));
    CameraContext ctx;
    ctx.cam = rig.cams[c];
    ctx.model_w = s->ref.model.file.config.img_w, ctx.model_h = s->ref.model.file.config.img_h;
    DTRT_RETURN_IF_ERROR(s->ref.cams[c].set_up(spec, ctx, "auto", &s->ref.model_rig.cams[c]));
    DTRT_RETURN_IF_ERROR(s->ref.cams[c].source()->start());
  }
  return make_pipeline(s->ref.model.file, s->ref.model_rig, PipelineOptions(), &s->ref.pipe);
}

}  // namespace soak
