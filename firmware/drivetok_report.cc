#include "firmware/drivetok_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace dtrt {

namespace {

void mean_std(const TensorView& t, double* mean, double* sd) {
  double sum = 0, sq = 0;
  const float* v = t.f32();
  for (int64_t i = 0; i < t.numel(); ++i) sum += static_cast<double>(v[i]), sq += static_cast<double>(v[i]) * v[i];
  const double n = static_cast<double>(t.numel());
  *mean = sum / n;
  *sd = std::sqrt(std::max(0.0, sq / n - *mean * *mean));
}

// Full mode: what the decoder's heads made of the last frame set.
void print_decoder(const Pipeline& pipe) {
  const TensorView occ = pipe.decoder().output(Decoder::kOutOccupancy);
  const int64_t classes = occ.shape[occ.ndim - 1], voxels = occ.numel() / classes;
  int64_t filled = 0;
  for (int64_t v = 0; v < voxels; ++v) {
    const float* l = occ.f32() + v * classes;
    filled += std::max_element(l, l + classes) - l != classes - 1;  // the last class is "empty"
  }
  const TensorView rgb = pipe.decoder().output(Decoder::kOutRgb), depth = pipe.decoder().output(Decoder::kOutDepth);
  double m = 0, s = 0;
  mean_std(depth, &m, &s);
  std::printf("drivetok: decoder     occupancy [%lld x %lld x %lld x %lld]: %.1f%% of voxels non-empty; rgb %s, depth mean "
              "%.3f std %.3f (last frame set, in the arena; the sinks carry the scene tokens)\n",
              static_cast<long long>(occ.shape[0]), static_cast<long long>(occ.shape[1]),
              static_cast<long long>(occ.shape[2]), static_cast<long long>(classes),
              100.0 * static_cast<double>(filled) / static_cast<double>(voxels), rgb.ndim ? "per view" : "-", m, s);
}

void print_cameras(const Drivetok& d) {
  for (uint32_t c = 0; c < d.n_cams(); ++c) {
    const CameraChain& cam = d.cams[c];
    const CameraStats& st = cam.source()->stats;
    std::printf("drivetok: camera %u %-16s frames %llu used %llu dropped %llu short %llu errors %llu interrupted %llu "
                "gaps %llu%s\n",
                c, d.label(c), static_cast<unsigned long long>(st.frames),
                static_cast<unsigned long long>(st.used), static_cast<unsigned long long>(st.dropped),
                static_cast<unsigned long long>(st.short_frames),
                static_cast<unsigned long long>(st.errors + cam.preprocess_errors()),
                static_cast<unsigned long long>(st.interrupted), static_cast<unsigned long long>(st.seq_gaps),
                cam.recording() ? " (recorded)" : "");
  }
}

// Per sink: sets published, failed attempts, sets skipped while backing off, the last error.
void print_sinks(const Drivetok& d) {
  for (size_t i = 0; i < d.sinks.size(); ++i) {
    const SinkRetry& r = d.sink_retry[i];
    char desc[160];
    d.sinks[i]->describe(desc, sizeof desc);
    std::printf("drivetok: sink %s: published %llu, failed %llu, skipped %llu (backing off)%s%s\n", desc,
                static_cast<unsigned long long>(r.published), static_cast<unsigned long long>(r.failures),
                static_cast<unsigned long long>(r.skipped), r.failures ? "; last error: " : "",
                r.failures ? r.last_error.message : "");
  }
}

}  // namespace

void print_drivetok_report(const DrivetokArgs& a, const Drivetok& d, const LoopCounts& c) {
  const Pipeline& pipe = *d.pipe.pipe;
  const PipelineSummary& p = pipe.summary();
  std::printf("drivetok: preset %s, rig %s (%u cameras), %ld frame(s), %s mode\n", d.cfg().preset, d.rig.name,
              d.n_cams(), c.tokenised, run_mode_name(pipe.mode()));
  double mean = 0, sd = 0;
  mean_std(pipe.scene_tokens(), &mean, &sd);
  const char* where = d.file_sink ? d.file_sink->last_path() : a.shm.c_str();
  std::printf("drivetok: tokens      %s  [32 x 32 x %u] f32, mean %.4f std %.4f\n", where[0] ? where : "(none)",
              d.cfg().c_tok, mean, sd);
  if (pipe.mode() == RunMode::kFull && c.tokenised > 0) print_decoder(pipe);
  // The lower bound counts the decoder's persistent data in full mode (runtime/graph/pipeline.h): so does the ratio.
  std::printf("drivetok: arena       %zu bytes (%.1f MiB; planned %zu, lower bound %zu, ratio %.3f)\n",
              d.pipe.arena.size(), static_cast<double>(d.pipe.arena.size()) / 1048576.0, p.planned, p.lower_bound,
              static_cast<double>(p.planned + p.decoder_persistent) / static_cast<double>(p.lower_bound));
  std::printf("drivetok: weights     %zu bytes (model file)\n", d.model.file.size);
  std::printf("drivetok: init        %.3f s\n", d.init_s);
  if (c.n_runs > 0) {
    const long k = std::min<long>(c.n_runs, 4096);
    std::vector<double> sorted(c.run_s.begin(), c.run_s.begin() + k);
    std::sort(sorted.begin(), sorted.end());
    std::printf("drivetok: per frame   %.3f s median over %ld frame(s) (%s only)\n", sorted[static_cast<size_t>(k / 2)], k,
                pipe.mode() == RunMode::kFull ? "tokenize + decode" : "tokenize");
  }
  std::printf("drivetok: frame sets  %ld: tokenised %ld (%ld with cameras missing), not tokenised %ld (no camera)%s\n",
              c.sets, c.tokenised, c.partial, c.empty,
              c.signal ? (c.signal == SIGINT ? "; stopped by SIGINT" : "; stopped by SIGTERM") : "");
  if (c.nonfinite)
    std::printf("drivetok: frame faults %ld set(s) with non-finite scene tokens, published with frame_ok = 0\n",
                c.nonfinite);
  print_cameras(d);
  print_sinks(d);
  std::printf("drivetok: stopped every camera and closed the sinks\n");
}

}  // namespace dtrt
