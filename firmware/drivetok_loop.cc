#include "firmware/drivetok_loop.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "firmware/stop_signals.h"

namespace dtrt {

namespace {

double ms(uint64_t ns) { return static_cast<double>(ns) * 1e-6; }

// "012-45": the cameras of a set, '-' for a missing one.
void mask_str(uint32_t valid, uint32_t n, char* out) {
  for (uint32_t c = 0; c < n; ++c) out[c] = (valid >> c) & 1u ? static_cast<char>('0' + c % 10) : '-';
  out[n] = '\0';
}

void report_failed_camera(const Drivetok& d, const FrameSet& set, long f) {
  for (uint32_t c = 0; c < d.n_cams(); ++c)
    if (set.failed & (1u << c)) {
      std::fprintf(stderr, "drivetok: set %ld: camera %u %s: %s\n", f, c, d.label(c), set.first_error.message);
      return;
    }
}

// Each delivered frame into its camera's slice of the input (zeros for a missing camera);
// returns the cameras that made it.
uint32_t preprocess_set(Drivetok* d, const FrameSet& set) {
  const ModelConfig& cfg = d->cfg();
  const size_t cam_floats = 3u * cfg.img_h * cfg.img_w;
  float* input = d->pipe.pipe->input().f32();
  uint32_t valid = set.valid;
  for (uint32_t c = 0; c < d->n_cams(); ++c) {
    float* dst = input + c * cam_floats;
    Status record_error;
    if ((valid & (1u << c)) && !d->cams[c].take(set.frames[c], dst, &record_error)) valid &= ~(1u << c);
    if (!record_error.ok()) std::fprintf(stderr, "drivetok: %s\n", record_error.message);
    if (!(valid & (1u << c))) std::memset(dst, 0, cam_floats * sizeof(float));
  }
  return valid;
}

// The set's frame id, capture time and provenance. A replayed camera's frame carries its
// recorded capture time and sequence: the tokens keep those (the first replayed camera's
// sequence is the frame id, so a replay continues the recording's numbering), never the
// replay clock's "now".
void describe_set(const Drivetok& d, const FrameSet& set, uint32_t valid, long f, TokenFileHeader* h,
                  TokenProvenance* p) {
  uint64_t id = static_cast<uint64_t>(f), oldest = UINT64_MAX;
  bool have_id = false;
  for (uint32_t c = 0; c < d.n_cams(); ++c) {
    const CameraFrame& fr = set.frames[c];
    const bool in = (valid >> c) & 1u;
    p->cams[c].timestamp_ns = !in ? 0 : fr.recorded ? fr.recorded_ns : fr.timestamp_ns;
    if (in && fr.recorded && !have_id) id = fr.recorded_sequence, have_id = true;
    if (in) oldest = std::min(oldest, p->cams[c].timestamp_ns);
  }
  h->frame_id = id;
  h->capture_timestamp_ns = oldest == UINT64_MAX ? set.t_first : oldest;
  h->camera_valid = valid;
  std::snprintf(p->sample_id, sizeof p->sample_id, "%llu", static_cast<unsigned long long>(id));
}

// Every sink gets the set on its own: a failing one is counted, logged and backed off
// (firmware/sink_retry.h); the others go on. Never stops the loop.
void publish(Drivetok* d, const FrameSet& set, uint32_t valid, long f, bool frame_ok) {
  TokenFileHeader h = d->proto;
  TokenProvenance prov = d->prov;
  h.frame_ok = frame_ok ? 1 : 0;
  describe_set(*d, set, valid, f, &h, &prov);
  const void* tokens = d->pipe.pipe->scene_tokens().data;
  for (size_t i = 0; i < d->sinks.size(); ++i) {
    SinkRetry& r = d->sink_retry[i];
    if (!r.due(f)) {
      r.skipped_one();
      continue;
    }
    const Status s = d->sinks[i]->publish(h, tokens, &prov);
    char desc[160];
    if (s.ok() && r.consecutive) {
      d->sinks[i]->describe(desc, sizeof desc);
      std::fprintf(stderr, "drivetok: set %ld: sink %s recovered after %u failure(s)\n", f, desc, r.consecutive);
    }
    if (s.ok()) {
      r.succeeded();
      continue;
    }
    r.failed(f, s);
    d->sinks[i]->describe(desc, sizeof desc);
    if (r.consecutive == 1 || r.consecutive % 16 == 0)
      std::fprintf(stderr, "drivetok: set %ld: sink %s failed (%llu so far): %s; the other sinks go on, retrying it "
                   "with back-off\n", f, desc, static_cast<unsigned long long>(r.failures), s.message);
  }
}

// Non-finite scene tokens (a broken model or input) are a per-frame fault: counted, logged,
// and published with frame_ok = 0 so that no consumer takes them for a scene.
long count_nonfinite(const TensorView& t) {
  const float* v = t.f32();
  long bad = 0;
  for (int64_t i = 0; i < t.numel(); ++i) bad += !std::isfinite(v[i]);
  return bad;
}

void log_nonfinite(long f, long bad, long so_far) {
  std::fprintf(stderr, "drivetok: set %ld: %ld non-finite scene token value(s): a frame fault, published with "
               "frame_ok = 0 (%ld such set(s) so far)\n", f, bad, so_far);
}

struct SetTimes {
  uint64_t pre, run, pub, done;  // when preprocessing, the pipeline, publishing and the set ended
};

void log_set(const Drivetok& d, const FrameSet& set, const SetTimes& t, uint32_t valid, uint32_t last_valid, long f) {
  const uint32_t n = d.n_cams();
  char m[kMaxCams + 1];
  mask_str(valid, n, m);
  std::printf("drivetok: set %ld cams %d/%u [%s] latency %.1f ms (wait %.1f, preprocess %.1f, %s %.1f, publish %.1f ms)\n",
              f, __builtin_popcount(valid), n, m, ms(t.done - set.t_first), ms(set.closed_ns - set.started_ns),
              ms(t.run - t.pre), d.pipe.pipe->mode() == RunMode::kFull ? "tokenize+decode" : "tokenize",
              ms(t.pub - t.run), ms(t.done - t.pub));
  for (uint32_t c = 0; c < n && valid != last_valid; ++c) {
    const uint32_t b = 1u << c;
    if ((last_valid & b) && !(valid & b))
      std::printf("drivetok: set %ld: camera %u %s missed the deadline: invalid for this set\n", f, c, d.label(c));
    else if (!(last_valid & b) && (valid & b))
      std::printf("drivetok: set %ld: camera %u %s is back\n", f, c, d.label(c));
  }
  std::fflush(stdout);
}

void log_empty_set(const DrivetokArgs& a, long f, bool ended) {
  std::printf("drivetok: set %ld: no camera delivered a frame within %.1f ms%s; not tokenised\n", f, a.deadline_ms,
              ended ? " (every stream has ended)" : " (all stalled)");
  std::fflush(stdout);
}

}  // namespace

void run_frame_loop(const DrivetokArgs& a, const DrivetokHooks* hooks, Drivetok* d, LoopCounts* c) {
  const uint32_t all = (1u << d->n_cams()) - 1;
  uint32_t last_valid = all;
  bool reported_empty = false;
  FrameSet set;
  const volatile sig_atomic_t* stop = StopSignals::flag();
  if (hooks && hooks->started) hooks->started(hooks->ctx);
  while ((a.frames == 0 || c->sets < a.frames) && !*stop) {
    const long f = c->sets++;
    if (hooks && hooks->set_starting) hooks->set_starting(hooks->ctx, f);
    d->sync.collect(&set, stop);
    if (set.stopped) {
      d->sync.release(&set);
      break;
    }
    if (set.failed) report_failed_camera(*d, set, f);
    SetTimes t;
    t.pre = monotonic_ns();
    const uint32_t valid = preprocess_set(d, set);
    d->sync.release(&set);
    t.run = monotonic_ns();
    const bool ended = set.ended == all;
    if (valid == 0) {
      ++c->empty;
      if (!reported_empty || (a.log_every && f % a.log_every == 0)) log_empty_set(a, f, ended);
      reported_empty = true, last_valid = 0;
      if (ended) break;
      continue;
    }
    reported_empty = false;
    if (valid != all) ++c->partial;
    Status s = d->pipe.pipe->run(valid);
    t.pub = monotonic_ns();
    if (s.ok()) {
      const long bad = count_nonfinite(d->pipe.pipe->scene_tokens());
      if (bad && (++c->nonfinite == 1 || (a.log_every && f % a.log_every == 0))) log_nonfinite(f, bad, c->nonfinite);
      publish(d, set, valid, f, bad == 0);
    }
    if (!s.ok()) {
      std::fprintf(stderr, "drivetok: %s\n", s.message);
      c->rc = 1;
      break;
    }
    t.done = monotonic_ns();
    ++c->tokenised;
    c->run_s[static_cast<size_t>(c->n_runs++ % 4096)] = ms(t.pub - t.run) * 1e-3;
    if ((a.log_every && f % a.log_every == 0) || valid != last_valid) log_set(*d, set, t, valid, last_valid, f);
    last_valid = valid;
    if (ended) break;
  }
  if (hooks && hooks->finished) hooks->finished(hooks->ctx, c->sets);
  c->signal = StopSignals::signal_seen();
}

}  // namespace dtrt
