// dt-bench: how fast the tokenizer and its hot kernels run here, against the machine's
// measured peak and against the PyTorch reference (tools/bench_peer.py, run by
// tools/bench.sh in the same run). JSON with --json.
//   dt-bench --model M.dtm [--rig RIG.json] [--threads N] [--frames N] [--kernels auto|NAME]
//            [--peer-json PEER.json] [--json OUT.json] [--kernels-only]
// Prints: the kernel set; the measured peaks (a tight FMA loop and a tight VNNI loop on
// every thread); per-stage time, GOP/s (2 × multiply-adds of the Linears/attention) and
// share of the frame; arena and weight bytes; the largest int8 GEMM (ViT fc1 shape) as a
// fraction of the VNNI peak; the tiled deformable-attention pass at the model's spatial
// cross-attention shape; and, with --peer-json, the PyTorch times and the speed-up ratios.
// Timings are medians over --frames runs after one warm-up.
#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "host/cli.h"
#include "host/json.h"
#include "host/output_file.h"
#include "host/regular_file.h"
#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "host/seeded_init.h"
#include "runtime/geometry/geometry.h"
#include "runtime/kernels/dispatch.h"
#include "host/host_runtime.h"
#include "host/thread_pool.h"

using namespace dtrt;

namespace {

constexpr int64_t kTile = 64;  // BEV cells per MSDA task, as the tokenizer

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

// --- Peak loops: 24 independent accumulators, one dependent chain each ------------------
#if defined(__x86_64__)
__attribute__((target("avx512f,fma"))) double fma_loop(int64_t iters) {
  __m512 acc[24];
#pragma GCC unroll 24
  for (int i = 0; i < 24; ++i) acc[i] = _mm512_set1_ps(static_cast<float>(i) * 1e-3f);
  const __m512 a = _mm512_set1_ps(0.999f), b = _mm512_set1_ps(1e-4f);
  for (int64_t it = 0; it < iters; ++it) {
#pragma GCC unroll 24
    for (int i = 0; i < 24; ++i) acc[i] = _mm512_fmadd_ps(acc[i], a, b);
  }
  __m512 s = acc[0];
#pragma GCC unroll 24
  for (int i = 1; i < 24; ++i) s = _mm512_add_ps(s, acc[i]);
  alignas(64) float o[16];
  _mm512_store_ps(o, s);
  return static_cast<double>(o[0] + o[15]);
}
__attribute__((target("avx512f,avx512bw,avx512vnni"))) double vnni_loop(int64_t iters) {
  __m512i acc[24];
#pragma GCC unroll 24
  for (int i = 0; i < 24; ++i) acc[i] = _mm512_set1_epi32(i);
  const __m512i a = _mm512_set1_epi8(3), b = _mm512_set1_epi8(-2);
  for (int64_t it = 0; it < iters; ++it) {
#pragma GCC unroll 24
    for (int i = 0; i < 24; ++i) acc[i] = _mm512_dpbusd_epi32(acc[i], a, b);
  }
  __m512i s = acc[0];
#pragma GCC unroll 24
  for (int i = 1; i < 24; ++i) s = _mm512_add_epi32(s, acc[i]);
  alignas(64) int32_t o[16];
  _mm512_store_si512(o, s);
  // A sink for the result (the int32 lanes wrap by design); summed in double, since an int
  // sum of two lanes can overflow.
  return static_cast<double>(o[0]) + static_cast<double>(o[15]);
}
__attribute__((target("avx512f,avx512bf16"))) double bf16_loop(int64_t iters) {
  __m512 acc[24];
#pragma GCC unroll 24
  for (int i = 0; i < 24; ++i) acc[i] = _mm512_set1_ps(static_cast<float>(i));
  const __m512bh a = (__m512bh)_mm512_set1_epi32(0x3f803f80), b = (__m512bh)_mm512_set1_epi32(0x3c003c00);
  for (int64_t it = 0; it < iters; ++it) {
#pragma GCC unroll 24
    for (int i = 0; i < 24; ++i) acc[i] = _mm512_dpbf16_ps(acc[i], a, b);
  }
  __m512 s = acc[0];
#pragma GCC unroll 24
  for (int i = 1; i < 24; ++i) s = _mm512_add_ps(s, acc[i]);
  alignas(64) float o[16];
  _mm512_store_ps(o, s);
  return static_cast<double>(o[0] + o[15]);
}
bool have_avx512() { return std::strstr(kern::cpu_features(), "avx512vnni") != nullptr; }
#endif

// ops per second of `loop` on `threads` threads at once (ops = flop or int8 op: mul + add = 2).
template <class F>
double peak(F loop, double ops_per_iter, int threads) {
  const int64_t iters = 4000000;
  std::vector<double> best(threads, 0);
  for (int rep = 0; rep < 3; ++rep) {
    std::vector<std::thread> ts;
    std::vector<double> secs(threads);
    volatile double sink = 0;
    for (int t = 0; t < threads; ++t)
      ts.emplace_back([&, t] {
        const double t0 = now_seconds();
        sink = sink + loop(iters);
        secs[t] = now_seconds() - t0;
      });
    for (auto& th : ts) th.join();
    for (int t = 0; t < threads; ++t) best[t] = std::max(best[t], ops_per_iter * iters / secs[t]);
  }
  double total = 0;
  for (double b : best) total += b;
  return total;
}

// Multiply-adds of a node (what GOP/s counts: 2 per multiply-add).
double node_macs(const Tokenizer& tok, int i, double visible_pairs) {
  const ModelConfig& c = tok.config();
  const double cams = c.n_cams, np = cfg_np(c), d = c.vit_dim, T = cams * np, C = c.c_bev, N = cfg_bev_cells(c);
  const std::string k = tok.node_kind(i);
  const int idx = tok.node_index(i);
  uint32_t lh[4], lw[4];
  double keys = 0;
  for (uint32_t l = 0; l < 4; ++l) fpn_level_shape(c, l, &lh[l], &lw[l]), keys += double(lh[l]) * lw[l];
  if (k == "patch_embed") return T * 768 * d;
  const double tokens = cfg_vit_tokens(c);  // CLS, registers, patches
  if (k == "vit_block") return cams * tokens * d * (4 * d + 2 * c.vit_mlp) + cams * tokens * tokens * d * 2;
  if (k == "conv") {
    if (idx < 3) return cams * lh[idx] * lw[idx] * d * C;
    const int l = idx - 3;
    return cams * lh[l] * lw[l] * 9 * C * C;
  }
  if (k == "value_proj") return cams * keys * C * C;
  const double sa = c.sa_heads * c.sa_points, hlp = c.ca_heads * c.ca_levels * c.ca_points;
  if (k == "self_attn") return N * C * (2 * C + 3 * sa) + N * sa * 4 * (C / c.sa_heads);
  if (k == "cross_attn") return N * C * (C + 3 * hlp) + visible_pairs * hlp * 4 * (C / c.ca_heads);
  if (k == "ffn") return 2 * N * C * c.ffn_dim;
  if (k == "patchify") return 1024.0 * C * c.tok_patch * c.tok_patch * c.c_tok;
  return 0;
}

struct Timer {
  std::vector<double> start, total;
};
void node_hook(void* ctx, int node, bool end) {
  Timer* t = static_cast<Timer*>(ctx);
  if (!end) t->start[node] = now_seconds();
  else t->total[node] += now_seconds() - t->start[node];
}

// The PyTorch peer's figures (tools/bench_peer.py's JSON); empty when it cannot be read.
std::map<std::string, double> read_peer(const std::string& path) {
  std::map<std::string, double> m;
  std::string text;
  const Status st = read_regular_file(path, &text);
  JsonValue v;
  std::string err = st.ok() ? "" : st.message;
  if (!st.ok() || !parse_json(text, &v, &err) || !v.is_object()) {
    std::fprintf(stderr, "dt-bench: --peer-json %s: %s\n", path.c_str(), err.empty() ? "not a JSON object" : err.c_str());
    return m;
  }
  for (const char* key : {"forward_s", "vit_s", "msda_ca_s", "threads"})
    if (const JsonValue* x = v.get(key))
      if (x->is_number()) m[key] = x->number;
  return m;
}

struct Aligned {
  std::vector<uint8_t> store;
  uint8_t* p;
  explicit Aligned(size_t n) : store(n + 64) { p = store.data() + (64 - reinterpret_cast<uintptr_t>(store.data()) % 64) % 64; }
};

}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-bench", "How fast the tokenizer and its hot kernels run here (medians after one warm-up).");
  std::string model_path, rig_path = default_rig_path(), json_path, peer_path, kernels = "auto";
  int threads = 2, frames = 3;
  cli.model(&model_path).required();
  cli.rig(&rig_path);
  cli.threads(&threads);
  cli.number("--frames", &frames, 1, 100000, "timed frames (after one warm-up)");
  cli.kernels(&kernels);
  cli.input_file("--peer-json", &peer_path, "PEER.json", "the PyTorch reference's times (tools/bench_peer.py)");
  cli.json(&json_path);
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  if (!kern::select_kernels(kernels.c_str())) {
    std::fprintf(stderr, "dt-bench: kernel set '%s' not available here\n", kernels.c_str());
    return 2;
  }
  HostModel model;
  Status s = load_model(model_path, &model);
  Rig rig;
  if (s.ok()) s = load_rig_file(rig_path, &rig);
  if (s.ok()) s = check_rig_for_model(rig, model.file.config);
  if (!s.ok()) {
    std::fprintf(stderr, "dt-bench: %s\n", s.message);
    return 1;
  }
  const ModelConfig& cfg = model.file.config;
  ThreadPool pool(threads);
  const kern::KernelSet& ks = kern::kernels();
  std::printf("dt-bench: %s (%s preset), %d thread(s), kernels %s, cpu: %s\n", model_path.c_str(), cfg.preset, threads,
              ks.name, kern::cpu_features());

  double fma_peak = 0, vnni_peak = 0, fma_peak1 = 0, vnni_peak1 = 0, bf16_peak1 = 0;
#if defined(__x86_64__)
  if (have_avx512()) {
    fma_peak = peak(fma_loop, 24 * 16 * 2, threads);
    vnni_peak = peak(vnni_loop, 24 * 64 * 2, threads);
    fma_peak1 = peak(fma_loop, 24 * 16 * 2, 1);
    vnni_peak1 = peak(vnni_loop, 24 * 64 * 2, 1);
    bf16_peak1 = peak(bf16_loop, 24 * 32 * 2, 1);
  }
#endif
  std::printf("measured peak: fp32 FMA %.1f GFLOP/s (1 thread %.1f), int8 VNNI %.1f GOP/s (1 thread %.1f), "
              "bf16 dot 1 thread %.1f GFLOP/s\n",
              fma_peak / 1e9, fma_peak1 / 1e9, vnni_peak / 1e9, vnni_peak1 / 1e9, bf16_peak1 / 1e9);

  // --- The tokenizer, per stage ----------------------------------------------------------
  Timer timer;
  PipelineOptions opts;
  opts.parallel = pool.parallel();
  opts.kernels = kernels.c_str();
  opts.tokenizer.node_hook = &node_hook;
  opts.tokenizer.node_hook_ctx = &timer;
  HostPipeline ht;
  if (!(s = make_pipeline(model.file, rig, opts, &ht)).ok()) {
    std::fprintf(stderr, "dt-bench: %s\n", s.message);
    return 1;
  }
  Pipeline& pipe = *ht.pipe;
  const Tokenizer& tok = pipe.tokenizer();
  timer.start.assign(tok.node_count(), 0);
  std::vector<float> img(pipe.input().numel());
  render_synthetic_frames(rig, cfg.img_h, cfg.img_w, 1, img.data());
  std::vector<double> frame_s;
  std::vector<std::vector<double>> node_s;
  for (int f = 0; f <= frames; ++f) {
    timer.total.assign(tok.node_count(), 0);
    std::memcpy(pipe.input().data, img.data(), img.size() * 4);
    const double t0 = now_seconds();
    if (!(s = pipe.run()).ok()) {
      std::fprintf(stderr, "dt-bench: %s\n", s.message);
      return 1;
    }
    if (f == 0) continue;  // warm-up
    frame_s.push_back(now_seconds() - t0);
    node_s.push_back(timer.total);
  }
  // Visible (camera, cell) pairs for the MAC count of the cross-attention.
  std::vector<float> ref_cam(static_cast<size_t>(cfg.n_cams) * cfg_bev_cells(cfg) * cfg.z_anchors * 2);
  std::vector<uint8_t> vis(static_cast<size_t>(cfg.n_cams) * cfg_bev_cells(cfg)), count(cfg_bev_cells(cfg));
  compute_reference_points(cfg, rig, ref_cam.data(), vis.data(), count.data());
  double pairs = 0;
  for (uint8_t v : vis) pairs += v;

  std::map<std::string, double> kind_s, kind_macs;
  std::vector<std::string> kinds;
  for (int i = 0; i < tok.node_count(); ++i) {
    std::vector<double> per;
    for (auto& fr : node_s) per.push_back(fr[i]);
    const std::string k = tok.node_kind(i);
    if (!kind_s.count(k)) kinds.push_back(k);
    kind_s[k] += median(per);
    kind_macs[k] += node_macs(tok, i, pairs);
  }
  const double frame = median(frame_s);
  double total_macs = 0;
  for (auto& kv : kind_macs) total_macs += kv.second;
  size_t weight_bytes = 0;
  for (uint32_t i = 0; i < model.file.n_tensors; ++i) weight_bytes += model.file.table[i].nbytes;
  std::printf("\nper stage (median of %d frame(s)):\n  %-14s %10s %8s %10s\n", frames, "stage", "ms", "share", "GOP/s");
  for (const std::string& k : kinds)
    std::printf("  %-14s %10.1f %7.1f%% %10.1f\n", k.c_str(), kind_s[k] * 1e3, 100 * kind_s[k] / frame,
                kind_s[k] > 0 ? 2 * kind_macs[k] / kind_s[k] / 1e9 : 0.0);
  std::printf("  %-14s %10.1f %7.1f%% %10.1f\n", "frame", frame * 1e3, 100.0, 2 * total_macs / frame / 1e9);
  std::printf("arena %zu bytes (planned %zu, persistent %zu), weights %zu bytes (file %zu)\n", ht.arena.size(),
              tok.summary().planned_bytes, tok.summary().persistent_bytes, weight_bytes, model.file.size);

  // --- The largest int8 GEMM: ViT fc1, M = n_cams·Np, K = d, N = mlp ---------------------
  const int64_t M = static_cast<int64_t>(cfg.n_cams) * cfg_np(cfg), K = cfg.vit_dim, N = cfg.vit_mlp;
  SplitMix64 rng{5};
  std::vector<float> x(M * K), y(M * N), bias(N), deq(N, 1e-3f);
  for (float& v : x) v = rng.uniform(-1, 1);
  std::vector<int8_t> w(N * K);
  for (int8_t& v : w) v = static_cast<int8_t>(static_cast<int>(rng.next() % 255) - 127);
  std::vector<int32_t> wsum(N);
  ref::weight_row_sums_s8(w.data(), N, K, wsum.data());
  const int64_t step = 2 * kern::kLinearChunkM;
  std::vector<Aligned> packs;
  for (int t = 0; t < threads; ++t) packs.emplace_back(kern::linear_pack_bytes(K));
  auto gemm = [&](int nthreads) {
    struct Ctx {
      const kern::KernelSet* k;
      float *x, *y, *bias, *deq;
      int8_t* w;
      int32_t* wsum;
      int64_t M, K, N, step;
      std::vector<Aligned>* packs;
    } c{&ks, x.data(), y.data(), bias.data(), deq.data(), w.data(), wsum.data(), M, K, N, step, &packs};
    auto fn = [](void* arg, int t, int wk) {
      Ctx* g = static_cast<Ctx*>(arg);
      const int64_t r = t * g->step, m = std::min(g->step, g->M - r);
      g->k->linear_s8(g->x + r * g->K, m, g->K, g->K, 0.02f, g->w, g->deq, g->wsum, g->bias, g->N, g->y + r * g->N,
                      g->N, kern::Act::kNone, nullptr, 0, (*g->packs)[wk].p);
    };
    const int tasks = static_cast<int>((M + step - 1) / step);
    std::vector<double> ts;
    for (int rep = 0; rep < 6; ++rep) {
      const double t0 = now_seconds();
      if (nthreads == 1)
        for (int t = 0; t < tasks; ++t) fn(&c, t, 0);
      else
        pool.run(tasks, fn, &c);
      if (rep) ts.push_back(now_seconds() - t0);
    }
    return 2.0 * M * K * N / median(ts);
  };
  const double g1 = gemm(1), gT = threads > 1 ? gemm(threads) : g1;
  std::printf("\nint8 GEMM %lldx%lldx%lld (ViT fc1, quantise+pack+epilogue included): %.1f GOP/s on 1 thread "
              "(%.0f%% of VNNI peak), %.1f GOP/s on %d (%.0f%%)\n",
              static_cast<long long>(M), static_cast<long long>(K), static_cast<long long>(N), g1 / 1e9,
              vnni_peak1 > 0 ? 100 * g1 / vnni_peak1 : 0.0, gT / 1e9, threads, vnni_peak > 0 ? 100 * gT / vnni_peak : 0.0);

  // --- Tiled deformable attention: one spatial cross-attention sampling pass --------------
  const int64_t Nc = cfg_bev_cells(cfg), C = cfg.c_bev, H = cfg.ca_heads, L = cfg.ca_levels, P = cfg.ca_points,
                Z = cfg.z_anchors, hd = C / H, HLP = H * L * P;
  int32_t lhw[8];
  int64_t lstart[4], keys = 0;
  for (uint32_t l = 0; l < 4; ++l) {
    uint32_t h, ww;
    fpn_level_shape(cfg, l, &h, &ww);
    lhw[2 * l] = static_cast<int32_t>(h), lhw[2 * l + 1] = static_cast<int32_t>(ww);
    lstart[l] = keys;
    keys += int64_t(h) * ww;
  }
  std::vector<float> value(static_cast<size_t>(cfg.n_cams) * keys * C), off(Nc * HLP * 2), aw(Nc * HLP),
      slots(Nc * C);
  for (float& v : value) v = rng.uniform(-1, 1);
  for (float& v : off) v = rng.uniform(-3, 3);
  for (float& v : aw) v = rng.uniform(0, 1.0f / 32);
  const ref::MsdaLevels lv{4, lhw, lstart};
  std::vector<std::vector<float>> wloc(threads, std::vector<float>(kTile * HLP * 2)),
      wsamp(threads, std::vector<float>(kTile * C)), wawc(threads, std::vector<float>(kTile * HLP));
  struct MCtx {
    const kern::KernelSet* ks;
    int64_t Nc, C, H, L, P, Z, hd, HLP, keys, cams;
    const float *value, *off, *aw, *ref_cam;
    const uint8_t* vis;
    const int32_t* lhw;
    const ref::MsdaLevels* lv;
    float* slots;
    std::vector<std::vector<float>>*loc, *samp, *awc;
  } mc{&ks, Nc, C, H, L, P, Z, hd, HLP, keys, cfg.n_cams, value.data(), off.data(), aw.data(), ref_cam.data(),
       vis.data(), lhw, &lv, slots.data(), &wloc, &wsamp, &wawc};
  auto msda_task = [](void* arg, int t, int wk) {
    MCtx* m = static_cast<MCtx*>(arg);
    const int64_t r = t * kTile, n = std::min(kTile, m->Nc - r);
    float* loc = (*m->loc)[wk].data();
    float* samp = (*m->samp)[wk].data();
    float* awc = (*m->awc)[wk].data();
    int32_t idx[kTile];
    std::fill(m->slots + r * m->C, m->slots + (r + n) * m->C, 0.0f);
    float inv_wh[2 * kFpnLevels];
    ref::level_reciprocals(m->lhw, m->L, inv_wh);
    for (int64_t cam = 0; cam < m->cams; ++cam) {
      int64_t nv = 0;
      for (int64_t i = 0; i < n; ++i) {
        const int64_t cell = r + i;
        if (!m->vis[cam * m->Nc + cell]) continue;
        ref::ca_locations(m->ref_cam + (cam * m->Nc + cell) * m->Z * 2, m->Z, m->off + cell * m->HLP * 2, m->H, m->L,
                          m->P, inv_wh, loc + nv * m->HLP * 2);  // as the tokenizer
        std::memcpy(awc + nv * m->HLP, m->aw + cell * m->HLP, m->HLP * 4);
        idx[nv++] = static_cast<int32_t>(i);
      }
      if (!nv) continue;
      m->ks->msda_hm_f32(m->value + cam * m->keys * m->C, m->keys, *m->lv, m->H, m->hd, loc, awc, nv, m->P, samp, false);
      for (int64_t v = 0; v < nv; ++v) m->ks->add_f32(m->slots + (r + idx[v]) * m->C, samp + v * m->C,
                                                      m->slots + (r + idx[v]) * m->C, m->C);
    }
  };
  std::vector<double> ms;
  const int mtasks = static_cast<int>((Nc + kTile - 1) / kTile);
  for (int rep = 0; rep < 4; ++rep) {
    const double t0 = now_seconds();
    pool.run(mtasks, msda_task, &mc);
    if (rep) ms.push_back(now_seconds() - t0);
  }
  const double msda_s = median(ms);
  std::printf("tiled MSDA, one cross-attention sampling pass (%.0f camera-cell pairs, %lld taps each): %.1f ms\n",
              pairs, static_cast<long long>(HLP), msda_s * 1e3);

  // --- PyTorch peer ----------------------------------------------------------------------
  std::map<std::string, double> peer;
  if (!peer_path.empty()) {
    peer = read_peer(peer_path);
    if (peer.count("forward_s")) {
      double vit_ours = kind_s["patch_embed"] + kind_s["vit_block"] + kind_s["vit_tap"];
      std::printf("\nPyTorch reference (fp32, OpenBLAS, %g threads): tokenize %.3f s, ViT %.3f s, MSDA pass %.3f s\n",
                  peer["threads"], peer["forward_s"], peer["vit_s"], peer["msda_ca_s"]);
      std::printf("speed-up vs PyTorch: tokenize %.2fx, ViT %.2fx, MSDA pass %.1fx\n", peer["forward_s"] / frame,
                  peer["vit_s"] / vit_ours, peer["msda_ca_s"] / msda_s);
    }
  }

  if (!json_path.empty()) {
    JsonWriter j;
    j.begin_object().field("model", model_path).field("preset", cfg.preset).field("threads", threads);
    j.field("kernels", ks.name).field("cpu", kern::cpu_features());
    j.key("peak").begin_object().field("fma_gflops", fma_peak / 1e9).field("fma_gflops_1t", fma_peak1 / 1e9);
    j.field("vnni_gops", vnni_peak / 1e9).field("vnni_gops_1t", vnni_peak1 / 1e9).field("bf16_gflops_1t", bf16_peak1 / 1e9);
    j.end_object().field("frame_s", frame).field("frame_gops", 2 * total_macs / frame / 1e9).key("stages").begin_object();
    for (const std::string& k : kinds)
      j.key(k).begin_object().field("s", kind_s[k]).field("gops", kind_s[k] > 0 ? 2 * kind_macs[k] / kind_s[k] / 1e9 : 0.0).end_object();
    j.end_object().field("arena_bytes", ht.arena.size()).field("weight_bytes", weight_bytes);
    j.field("model_file_bytes", model.file.size).key("int8_gemm").begin_object().field("m", M).field("k", K).field("n", N);
    j.field("gops_1t", g1 / 1e9).field("gops", gT / 1e9).field("frac_of_vnni_peak_1t", vnni_peak1 > 0 ? g1 / vnni_peak1 : 0.0);
    j.field("frac_of_vnni_peak", vnni_peak > 0 ? gT / vnni_peak : 0.0).end_object().field("msda_ca_pass_s", msda_s);
    if (peer.count("forward_s")) {
      j.key("pytorch").begin_object().field("forward_s", peer["forward_s"]).field("vit_s", peer["vit_s"]);
      j.field("msda_ca_s", peer["msda_ca_s"]).end_object().key("speedup").begin_object();
      j.field("tokenize", peer["forward_s"] / frame).field("msda_ca", peer["msda_ca_s"] / msda_s).end_object();
    }
    j.end_object();
    if (!(s = write_whole_file(json_path, j.text() + "\n")).ok()) {
      std::fprintf(stderr, "dt-bench: %s\n", s.message);
      return kExitError;
    }
  }
  return 0;
}
