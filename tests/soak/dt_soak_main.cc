// Soak test: runs the tokenizer for many frames and checks that nothing drifts:
//  - resident memory (RSS, /proc/self/statm) does not grow after warm-up;
//  - no heap call happens in any frame (tests/lib/heap_hooks.h);
//  - outputs stay bit-identical for identical inputs (two input sets, alternating);
//  - the arena guard canaries hold (run() checks them every frame).
//   dt-soak MODEL.dtm RIG.json FRAMES
// With --drivetok, the same through the whole drivetok program with faults injected on a
// schedule and every set checked against a fault-free rerun (tests/soak/drivetok_soak.h):
//   dt-soak --drivetok MODEL.dtm RIG.json FRAMES
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "host/parse_number.h"
#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "host/host_runtime.h"

#include "tests/lib/heap_hooks.h"
#include "tests/soak/drivetok_soak.h"

using namespace dtrt;

namespace {


uint64_t hash_tokens(const TensorView& t) {
  return fnv1a64(static_cast<const uint8_t*>(t.data), t.nbytes());
}

void wrap_source(void* ctx, uint32_t cam, std::unique_ptr<CameraSource>* src) {
  *src = std::make_unique<soak::FaultySource>(std::move(*src), cam, &static_cast<soak::Soak*>(ctx)->set);
}

void wrap_sink(void* ctx, std::unique_ptr<TokenSink>* sink) {
  soak::Soak* s = static_cast<soak::Soak*>(ctx);
  char desc[160];
  (*sink)->describe(desc, sizeof desc);
  if (std::strncmp(desc, "file", 4) == 0) {
    *sink = std::make_unique<soak::FlakySink>(std::move(*sink), &s->counts);
    s->wrapped_file = true;
  } else {
    *sink = std::make_unique<soak::CheckingSink>(std::move(*sink), &s->ref, s->frames, &s->counts);
    s->wrapped_ring = true;
  }
}

// Frame sets f < n with f mod 20 == offset.
long scheduled(long n, long offset) { return n > offset ? (n - offset + soak::kBlock - 1) / soak::kBlock : 0; }

int report_drivetok_soak(const soak::Soak& s, int rc, double secs) {
  const long n = s.frames, empty = scheduled(n, 15), sink_failures = scheduled(n, 18);
  const soak::SinkCounts& r = s.counts;
  const soak::SinkCounts& f = s.counts;
  std::printf("soak: drivetok, %ld frame sets in %.1f s (%.1f ms/set), exit %d\n", s.sets, secs, 1e3 * secs / n, rc);
  std::printf("soak: faults injected: %ld camera stalls, %ld short, %ld corrupt, %ld stale, %ld all-stalled sets, %ld sink "
              "failures\n", scheduled(n, 3), scheduled(n, 6), scheduled(n, 9), scheduled(n, 12), empty, sink_failures);
  std::printf("soak: published %ld sets (want %ld), masks not as scheduled %ld, token sets differing from the fault-free "
              "rerun %ld\n", r.published, n - empty, r.mask_mismatches, r.token_mismatches);
  std::printf("soak: file sink: %ld attempts, %ld failed (want %ld), %ld retries later than the next set\n", f.calls,
              f.injected, sink_failures, f.late_retries);
  std::printf("soak: RSS after warm-up %ld KiB, at the end %ld KiB (growth %ld KiB); heap calls after start-up %ld\n",
              r.rss_start, r.rss_end, r.rss_end - r.rss_start, s.heap_calls);
  const bool ok = rc == 0 && s.sets == n && r.published == n - empty && r.mask_mismatches == 0 && r.token_mismatches == 0 &&
                  f.injected == sink_failures && f.calls == n - empty && f.late_retries == 0 && s.heap_calls == 0 &&
                  r.rss_start > 0 && r.rss_end - r.rss_start <= 64;
  std::printf("soak: %s\n", ok ? "PASS" : "FAIL");
  return ok ? 0 : 1;
}

void on_started(void*) { heap_counting(true); }
void on_set(void* ctx, long set) { static_cast<soak::Soak*>(ctx)->set = set; }
void on_finished(void* ctx, long sets) {
  static_cast<soak::Soak*>(ctx)->heap_calls = heap_counting(false);
  static_cast<soak::Soak*>(ctx)->sets = sets;
}

int run_drivetok_soak(const char* model, const char* rig, const char* frames_text) {
  static soak::Soak s;  // outlives drivetok's sinks and sources, which point into it
  s.model_path = model, s.rig_path = rig;
  Status st = parse_number("FRAMES", frames_text, 20L, 1L << 40, &s.frames);
  for (int c = 0; c < 6; ++c) s.specs.push_back("synthetic,seed=7");
  if (st.ok()) st = soak::set_up_reference(&s);
  if (!st.ok()) {
    std::fprintf(stderr, "soak: %s\n", st.message);
    return 1;
  }
  const std::string shm = "/dt-soak-" + std::to_string(getpid()), out = "/tmp/dt-soak-" + std::to_string(getpid()) + ".dtt";
  std::vector<std::string> args = {"drivetok", "--model", model, "--rig", rig, "--frames", frames_text, "--log-every", "0",
                                   "--deadline-ms", "50", "--out", out, "--shm", shm};
  for (const std::string& spec : s.specs) args.insert(args.end(), {"--cam", spec});
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(&a[0]);
  DrivetokHooks hooks;
  hooks.ctx = &s;
  hooks.started = on_started, hooks.finished = on_finished;
  hooks.wrap_source = wrap_source, hooks.wrap_sink = wrap_sink, hooks.set_starting = on_set;
  const double t0 = now_seconds();
  const int rc = drivetok_main(static_cast<int>(argv.size()), argv.data(), &hooks);
  const double secs = now_seconds() - t0;
  unlink(out.c_str());
  if (!s.wrapped_ring || !s.wrapped_file) {
    std::fprintf(stderr, "soak: drivetok exited %d before its sinks were open\n", rc);
    return 1;
  }
  return report_drivetok_soak(s, rc, secs);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 5 && std::strcmp(argv[1], "--drivetok") == 0) return run_drivetok_soak(argv[2], argv[3], argv[4]);
  if (argc != 4) {
    std::fprintf(stderr, "usage: dt-soak [--drivetok] MODEL.dtm RIG.json FRAMES\n");
    return 2;
  }
  long frames = 0;
  Status s = parse_number("FRAMES", argv[3], 2L, 1L << 40, &frames);
  HostModel model;
  Rig rig;
  if (s.ok()) s = load_model(argv[1], &model);
  if (s.ok()) s = load_rig_file(argv[2], &rig);
  HostPipeline ht;
  if (s.ok()) s = make_pipeline(model.file, rig, PipelineOptions(), &ht);
  if (!s.ok()) {
    std::fprintf(stderr, "soak: %s\n", s.message);
    return 1;
  }
  const ModelConfig& c = model.file.config;
  const TensorView in = ht.pipe->input();
  std::vector<float> inputs[2];
  for (int k = 0; k < 2; ++k) {
    inputs[k].resize(static_cast<size_t>(in.numel()));
    if (!(s = render_synthetic_frames(rig, c.img_h, c.img_w, 100 + static_cast<uint64_t>(k), inputs[k].data())).ok()) {
      std::fprintf(stderr, "soak: %s\n", s.message);
      return 1;
    }
  }
  uint64_t first_hash[2] = {0, 0};
  long mismatches = 0, rss_start = 0;
  const long warmup = frames < 20 ? 1 : frames / 4;  // first-touch and lazy kernel mappings settle first
  // The first RSS read itself touches libc pages (sscanf's tables): take it once before
  // measuring, or those pages show up as growth.
  (void)soak::rss_kib_now();
  const double t0 = now_seconds();
  heap_counting(true);
  for (long f = 0; f < frames; ++f) {
    if (f == warmup) rss_start = soak::rss_kib_now();
    const int k = static_cast<int>(f & 1);
    std::memcpy(in.data, inputs[k].data(), in.nbytes());
    if (!(s = ht.pipe->run()).ok()) break;
    const uint64_t h = hash_tokens(ht.pipe->scene_tokens());
    if (f < 2) first_hash[k] = h;
    else if (h != first_hash[k]) ++mismatches;
  }
  const long heap_calls = heap_counting(false);
  const long rss_end = soak::rss_kib_now();
  const double secs = now_seconds() - t0;
  if (!s.ok()) {
    std::fprintf(stderr, "soak: %s\n", s.message);
    return 1;
  }
  const bool inputs_differ = first_hash[0] != first_hash[1];
  std::printf("soak: %s preset, %ld frames in %.1f s (%.1f ms/frame)\n", c.preset, frames, secs, 1e3 * secs / frames);
  std::printf("soak: RSS after %ld warm-up frames %ld KiB, at the end %ld KiB (growth %ld KiB)\n", warmup, rss_start,
              rss_end, rss_end - rss_start);
  std::printf("soak: heap calls during the frames %ld; output mismatches for identical inputs %ld; the two inputs "
              "give %s outputs\n", heap_calls, mismatches, inputs_differ ? "different" : "THE SAME");
  const bool ok = heap_calls == 0 && mismatches == 0 && inputs_differ && rss_end - rss_start <= 64 && rss_start > 0;
  std::printf("soak: %s\n", ok ? "PASS" : "FAIL");
  return ok ? 0 : 1;
}
