// dt-bench: how fast the tokenizer (or, with --mode full, the tokenizer, decoder and heads)
// and its hot kernels run here, against the machine's measured instruction peak and against
// the PyTorch reference (tools/bench_peer.py, run by tools/bench.sh in the same run). JSON
// with --json.
//   dt-bench --model M.dtm [--rig RIG.json] [--mode tokenize|full] [--threads N] [--warmup N]
//            [--frames N | --seconds S] [--kernels auto|NAME] [--bf16-tile auto|vdpbf16ps|widen]
//            [--gemm-rows N] [--peer-json PEER.json] [--json OUT.json]
// Prints: the kernel set; the peak probe (tools/bench/peak_probe.h: asm loops of each
// multiply-add instruction the CPU has, on 1 and on N threads, as instructions per cycle at
// the clock measured by a dependent add chain, and as GOP/s); per stage and per frame the
// min / median / p90 / p99 / max time over the timed frames, the median's GOP/s (2 ×
// multiply-adds of the Linears/attention), share of the frame and roofline fraction (GOP/s ÷
// the probe's peak for the stage's precision at N threads); arena and weight bytes; the
// largest int8 GEMM (ViT fc1 shape) against the 1- and N-thread int8 peak; the tiled
// deformable-attention pass at the model's spatial cross-attention shape; and, with
// --peer-json, the PyTorch times and the speed-up ratios. Any figure above the probe's peak
// means the probe under-read (a kernel cannot beat the instruction): dt-bench then prints a
// warning and sets `probe_suspect` in the JSON to the number of such figures.
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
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
#include "runtime/graph/decoder_weights.h"
#include "tools/bench/peak_probe.h"
#include "tools/bench/spread.h"

using namespace dtrt;

namespace {

constexpr int64_t kTile = 64;  // BEV cells per MSDA task, as the tokenizer

// The calling thread's CPU time (it excludes the time the thread waited for a core).
double thread_cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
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
    if (idx < 3) {  // lateral 0 runs at f_0's size, before the ×2 upsampling (Tokenizer::build_fpn)
      const int l = idx == 0 ? 1 : idx;
      return cams * lh[l] * lw[l] * d * C;
    }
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

// Full mode: the decoder's nodes are timed by the same hook, and its multiply-adds counted
// from what it really runs: every Linear/conv call reports its rows through the decoder's
// observer (rows × in × out, `out` looked up by weight name), counted in the first frame
// only; the masked attention's are 2 × D per allowed (query, key) pair of the tile schedule.
struct DecoderCount {
  std::map<const char*, int64_t> out_of;  // weight name (the pointer the observer passes) → rows of W
  std::vector<double> node_macs;
  int node = -1;
  bool counting = true;
  Timer* timer = nullptr;
  std::mutex mu;  // the decoder's workers report at the same time
};
void decoder_node_hook(void* ctx, int node, bool end) {
  DecoderCount* c = static_cast<DecoderCount*>(ctx);
  c->node = end ? -1 : node;
  node_hook(c->timer, node, end);
}
void decoder_observer(void* ctx, const char* weight, const float*, int64_t rows, int64_t cols, int64_t) {
  DecoderCount* c = static_cast<DecoderCount*>(ctx);
  if (!c->counting || c->node < 0) return;
  const auto it = c->out_of.find(weight);
  std::lock_guard<std::mutex> lock(c->mu);
  if (it != c->out_of.end()) c->node_macs[c->node] += static_cast<double>(rows) * cols * it->second;
}
// Multiply-adds of one masked attention over all heads: hd per allowed pair, twice (Q·Kᵀ, P·V).
double masked_attention_macs(const Decoder& dec, int64_t D) {
  const ref::MaskTiles t = dec.tiles().mask_tiles();
  double pairs = 0;
  for (int32_t qt = 0; qt < t.n_qt; ++qt)
    for (int32_t kt = 0; kt < t.n_kt; ++kt)
      if (t.summary[static_cast<int64_t>(qt) * t.n_kt + kt] != ref::kTileNone)
        pairs += double(t.q_start[qt + 1] - t.q_start[qt]) * (t.k_start[kt + 1] - t.k_start[kt]);
  return 2.0 * pairs * D;
}
// The decoder's stage names: its node kinds, the graph's own ones prefixed ("decoder_block").
std::string decoder_stage(const Decoder& dec, int i) {
  const std::string k = dec.node_kind(i);
  return k.find("_head") != std::string::npos ? k : "decoder_" + k;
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


// The precision of the model's Linears, which a stage's roofline divides by: int8 when any
// weight is int8, else bf16 when any is bf16, else fp32. (The deformable attentions' fp32
// sampling counts in its stage's GOP too; the int8 ceiling is above the fp32 one.)
const char* model_precision(const ModelFile& f) {
  bool bf16 = false;
  for (uint32_t i = 0; i < f.n_tensors; ++i) {
    if (f.table[i].dtype == static_cast<uint32_t>(DType::kI8)) return "int8";
    bf16 = bf16 || f.table[i].dtype == static_cast<uint32_t>(DType::kBF16);
  }
  return bf16 ? "bf16" : "fp32";
}

// Figures against the probe's ceiling (PeakProbe::ceiling_gops). A figure above it means
// the probe under-read: it is kept in `suspect`, printed and counted in the JSON.
struct Roofline {
  const bench::PeakProbe* probe;
  std::vector<std::string> suspect;
  double fraction(const std::string& what, double gops, const std::string& precision, bool all_threads) {
    const double ceiling = probe->ceiling_gops(precision, all_threads);
    if (ceiling <= 0 || gops <= 0) return 0;
    if (gops > ceiling) {
      char line[256];
      std::snprintf(line, sizeof line, "%s: %.1f GOP/s > the %s peak %.1f GOP/s (%d thread(s))", what.c_str(), gops,
                    precision.c_str(), ceiling, all_threads ? probe->threads : 1);
      suspect.push_back(line);
    }
    return gops / ceiling;
  }
};

void print_probe(const bench::PeakProbe& p) {
  std::printf("peak probe (asm loops, independent accumulators, best of repeated runs): clock %.2f GHz "
              "(dependent adds, 1 per cycle; %.2f GHz per thread with %d running)\n",
              p.clock_ghz, p.clock_ghz_all, p.threads);
  std::printf("  %-18s %-9s %9s %10s %10s %14s %10s\n", "instruction", "precision", "ops/instr", "IPC 1 thr",
              "GOP/s", "IPC/thr at N", "GOP/s at N");
  for (const bench::InstructionPeak& i : p.peaks)
    std::printf("  %-18s %-9s %9.0f %10.2f %10.1f %14.2f %10.1f\n", i.instruction.c_str(), i.precision.c_str(),
                i.ops_per_instruction, i.ipc_1t, i.gops_1t, i.ipc, i.gops);
  if (!p.plausible) std::printf("  NOTE: %s\n", p.note.c_str());
}

// A precision's best instruction peak in GOP/s (0: none on this CPU).
double best_gops(const bench::PeakProbe& p, const char* precision, bool all_threads) {
  const bench::InstructionPeak* i = p.best(precision, all_threads);
  return i ? (all_threads ? i->gops : i->gops_1t) : 0.0;
}

// peak.*: the old keys (scripts and dt-cost read fma_gflops and vnni_gops; vnni_gops is the
// best int8 instruction, SDOT/SMMLA on aarch64) and the probe's own figures beside them.
void write_peak_json(const bench::PeakProbe& p, JsonWriter* j) {
  j->key("peak").begin_object().field("fma_gflops", best_gops(p, "fp32", true));
  j->field("fma_gflops_1t", best_gops(p, "fp32", false)).field("vnni_gops", best_gops(p, "int8", true));
  j->field("vnni_gops_1t", best_gops(p, "int8", false)).field("bf16_gflops_1t", best_gops(p, "bf16", false));
  j->field("bf16_gflops", best_gops(p, "bf16", true)).field("threads", p.threads).field("clock_ghz", p.clock_ghz);
  j->field("clock_ghz_all_threads", p.clock_ghz_all).field("plausible", p.plausible).field("note", p.note);
  j->key("instructions").begin_array();
  for (const bench::InstructionPeak& i : p.peaks) {
    j->begin_object().field("instruction", i.instruction).field("precision", i.precision);
    j->field("ops_per_instruction", i.ops_per_instruction).field("ipc_1t", i.ipc_1t).field("gops_1t", i.gops_1t);
    j->field("ipc", i.ipc).field("gops", i.gops).end_object();
  }
  j->end_array().end_object();
}

void write_spread_json(const bench::Spread& sp, JsonWriter* j) {
  j->field("min_s", sp.min).field("median_s", sp.median).field("p90_s", sp.p90).field("p99_s", sp.p99);
  j->field("max_s", sp.max);
}

// One stage (or the frame) over the timed frames: its spread, GOP/s at the median and roofline.
struct StageFigures {
  bench::Spread time;
  double gops = 0, roofline = 0;
};
}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-bench", "How fast the tokenizer (--mode full: and the decoder and heads) and its hot kernels run here, "
                      "against the measured instruction peak.");
  std::string model_path, rig_path = default_rig_path(), json_path, peer_path, kernels = "auto", bf16_tile = "auto";
  std::string mode_name = "tokenize";
  int threads = 2, frames = 3, warmup = 1, gemm_rows = static_cast<int>(kern::kLinearChunkM);
  double seconds = 0;
  cli.model(&model_path).required();
  cli.rig(&rig_path);
  cli.choice("--mode", &mode_name, {"tokenize", "full"},
             "full: time the decoder and heads too (per-stage rows; the model needs the decoder's tensors)");
  cli.threads(&threads);
  cli.number("--warmup", &warmup, 0, 100000, "untimed frames first (caches, page faults, the pool's threads)");
  const CliOpt o_frames = cli.number("--frames", &frames, 1, 100000, "timed frames");
  const CliOpt o_seconds =
      cli.number("--seconds", &seconds, 0.001, 86400.0, "time frames until S seconds have passed (at least one)");
  o_seconds.excludes(o_frames);
  cli.number("--gemm-rows", &gemm_rows, 1, 1 << 20,
             "rows per call in the int8 GEMM benchmark (default 64, the ViT block's row chunk)");
  cli.kernels(&kernels);
  cli.choice("--bf16-tile", &bf16_tile, {"auto", "vdpbf16ps", "widen"},
             "x86-avx512's bf16 Linear tile (auto: chosen by a measured rate; to A/B the two)");
  cli.input_file("--peer-json", &peer_path, "PEER.json", "the PyTorch reference's times (tools/bench_peer.py)");
  cli.json(&json_path);
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  RunMode mode = RunMode::kTokenize;
  parse_run_mode(mode_name.c_str(), &mode);  // the choice above admits only the two names
  if (!kern::select_kernels(kernels.c_str())) {
    std::fprintf(stderr, "dt-bench: kernel set '%s' not available here\n", kernels.c_str());
    return 2;
  }
  if (bf16_tile != "auto" && !kern::select_bf16_linear_tile(bf16_tile.c_str())) {
    std::fprintf(stderr, "dt-bench: --bf16-tile %s needs the x86-avx512 kernel set\n", bf16_tile.c_str());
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
  const std::string precision = model_precision(model.file);
  const char* tile = &ks == kern::avx512_kernels() ? kern::bf16_linear_tile() : "";  // only that set has two
  std::printf("dt-bench: %s (%s preset, %s), %s mode, %d thread(s), kernels %s%s%s, cpu: %s\n", model_path.c_str(),
              cfg.preset, precision.c_str(), mode_name.c_str(), threads, ks.name, *tile ? ", bf16 tile " : "", tile,
              kern::cpu_features());

  const bench::PeakProbe probe = bench::measure_peaks(threads);
  print_probe(probe);
  Roofline roof{&probe, {}};

  // --- The tokenizer (and in full mode the decoder and heads), per stage ------------------
  Timer timer, dec_timer;
  DecoderCount dec_count;
  dec_count.timer = &dec_timer;
  PipelineOptions opts;
  opts.mode = mode;
  opts.parallel = pool.parallel();
  opts.kernels = kernels.c_str();
  opts.tokenizer.node_hook = &node_hook;
  opts.tokenizer.node_hook_ctx = &timer;
  if (mode == RunMode::kFull) {
    opts.decoder.node_hook = &decoder_node_hook;
    opts.decoder.node_hook_ctx = &dec_count;
    opts.decoder.observer = &decoder_observer;
    opts.decoder.observer_ctx = &dec_count;
  }
  HostPipeline ht;
  if (!(s = make_pipeline(model.file, rig, opts, &ht)).ok()) {
    std::fprintf(stderr, "dt-bench: %s\n", s.message);
    return 1;
  }
  Pipeline& pipe = *ht.pipe;
  const Tokenizer& tok = pipe.tokenizer();
  const Decoder& dec = pipe.decoder();
  const bool full = mode == RunMode::kFull;
  const int dec_nodes = full ? dec.node_count() : 0;
  timer.start.assign(tok.node_count(), 0);
  dec_timer.start.assign(dec_nodes, 0);
  dec_count.node_macs.assign(dec_nodes, 0.0);
  if (full) {
    DecoderWeights w = dec.weights();  // a copy: collect_decoder_linears hands out pointers into it
    LinearW* lins[kMaxDecBlocks * 4 + 160];
    const int n = collect_decoder_linears(&w, cfg, lins, static_cast<int>(sizeof lins / sizeof lins[0]));
    for (int i = 0; i < n; ++i) dec_count.out_of[lins[i]->name] = lins[i]->out;
  }
  std::vector<float> img(pipe.input().numel());
  render_synthetic_frames(rig, cfg.img_h, cfg.img_w, 1, img.data());
  std::vector<double> frame_s;
  std::vector<std::vector<double>> node_s, dec_node_s;
  double timed_start = 0;
  for (int f = 0;; ++f) {
    timer.total.assign(tok.node_count(), 0);
    dec_timer.total.assign(dec_nodes, 0);
    dec_count.counting = f == 0;
    std::memcpy(pipe.input().data, img.data(), img.size() * 4);
    const double t0 = now_seconds();
    if (f == warmup) timed_start = t0;
    if (!(s = pipe.run()).ok()) {
      std::fprintf(stderr, "dt-bench: %s\n", s.message);
      return 1;
    }
    if (f < warmup) continue;
    frame_s.push_back(now_seconds() - t0);
    node_s.push_back(timer.total);
    dec_node_s.push_back(dec_timer.total);
    const bool done = o_seconds.given() ? now_seconds() - timed_start >= seconds || frame_s.size() >= 100000
                                        : static_cast<int>(frame_s.size()) >= frames;
    if (done) break;
  }
  // Visible (camera, cell) pairs for the MAC count of the cross-attention.
  std::vector<float> ref_cam(static_cast<size_t>(cfg.n_cams) * cfg_bev_cells(cfg) * cfg.z_anchors * 2);
  std::vector<uint8_t> vis(static_cast<size_t>(cfg.n_cams) * cfg_bev_cells(cfg)), count(cfg_bev_cells(cfg));
  compute_reference_points(cfg, rig, ref_cam.data(), vis.data(), count.data());
  double pairs = 0;
  for (uint8_t v : vis) pairs += v;

  // A stage is every node of one kind: its time in a frame is the sum over those nodes.
  std::map<std::string, double> kind_macs;
  std::map<std::string, std::vector<double>> kind_frame_s;
  std::vector<std::string> kinds;
  for (int i = 0; i < tok.node_count(); ++i) {
    const std::string k = tok.node_kind(i);
    if (!kind_frame_s.count(k)) kinds.push_back(k), kind_frame_s[k].assign(node_s.size(), 0.0);
    for (size_t f = 0; f < node_s.size(); ++f) kind_frame_s[k][f] += node_s[f][i];
    kind_macs[k] += node_macs(tok, i, pairs);
  }
  // The frame in three parts (full mode): tokenize, the decoder blocks, the heads.
  const char* const kParts[3] = {"tokenize", "decoder", "heads"};
  std::vector<std::vector<double>> part_s(3, std::vector<double>(node_s.size(), 0.0));
  double part_macs[3] = {0, 0, 0};
  for (size_t f = 0; f < node_s.size(); ++f)
    for (double t : node_s[f]) part_s[0][f] += t;
  for (auto& kv : kind_macs) part_macs[0] += kv.second;
  const double attn_macs = full ? masked_attention_macs(dec, cfg.dec_dim) : 0.0;
  for (int i = 0; i < dec_nodes; ++i) {
    const std::string k = decoder_stage(dec, i);
    const int part = k.find("_head") != std::string::npos ? 2 : 1;
    if (!kind_frame_s.count(k)) kinds.push_back(k), kind_frame_s[k].assign(dec_node_s.size(), 0.0);
    for (size_t f = 0; f < dec_node_s.size(); ++f) kind_frame_s[k][f] += dec_node_s[f][i], part_s[part][f] += dec_node_s[f][i];
    const double macs = dec_count.node_macs[i] + (k == "decoder_block" ? attn_macs : 0.0);
    kind_macs[k] += macs;
    part_macs[part] += macs;
  }
  double total_macs = 0;
  for (auto& kv : kind_macs) total_macs += kv.second;
  auto figures = [&](const std::string& what, const std::vector<double>& times, double macs) {
    StageFigures fig;
    fig.time = bench::spread_of(times);
    fig.gops = fig.time.median > 0 ? 2 * macs / fig.time.median / 1e9 : 0.0;
    fig.roofline = roof.fraction(what, fig.gops, precision, true);
    return fig;
  };
  std::map<std::string, StageFigures> stage;
  for (const std::string& k : kinds) stage[k] = figures("stage " + k, kind_frame_s[k], kind_macs[k]);
  StageFigures part[3];
  for (int p = 0; p < 3; ++p) part[p] = figures(std::string("part ") + kParts[p], part_s[p], part_macs[p]);
  const StageFigures frame_fig = figures("frame", frame_s, total_macs);
  const double frame = frame_fig.time.median;
  size_t weight_bytes = 0;
  for (uint32_t i = 0; i < model.file.n_tensors; ++i) weight_bytes += model.file.table[i].nbytes;
  std::printf("\nper stage, %zu timed frame(s) after %d warm-up, %d thread(s); ms; roofline = GOP/s at the median "
              "÷ the %s peak at %d thread(s), %.1f GOP/s:\n",
              frame_s.size(), warmup, threads, precision.c_str(), threads, probe.ceiling_gops(precision, true));
  std::printf("  %-18s %9s %9s %9s %9s %9s %7s %9s %9s\n", "stage", "min", "median", "p90", "p99", "max", "share",
              "GOP/s", "roofline");
  auto print_row = [&](const std::string& name, const StageFigures& f) {
    std::printf("  %-18s %9.1f %9.1f %9.1f %9.1f %9.1f %6.1f%% %9.1f %8.1f%%\n", name.c_str(), f.time.min * 1e3,
                f.time.median * 1e3, f.time.p90 * 1e3, f.time.p99 * 1e3, f.time.max * 1e3,
                frame > 0 ? 100 * f.time.median / frame : 0.0, f.gops, 100 * f.roofline);
  };
  for (const std::string& k : kinds) print_row(k, stage[k]);
  if (full)
    for (int p = 0; p < 3; ++p) print_row(std::string("= ") + kParts[p], part[p]);
  print_row("frame", frame_fig);
  const PipelineSummary& ps = pipe.summary();
  std::printf("arena %zu bytes (%s mode; planned %zu, persistent %zu + %zu), weights %zu bytes (file %zu)\n",
              ht.arena.size(), mode_name.c_str(), ps.planned, ps.tokenizer_persistent, ps.decoder_persistent,
              weight_bytes, model.file.size);

  // --- The largest int8 GEMM: ViT fc1, M = n_cams·Np, K = d, N = mlp ---------------------
  const int64_t M = static_cast<int64_t>(cfg.n_cams) * cfg_np(cfg), K = cfg.vit_dim, N = cfg.vit_mlp;
  SplitMix64 rng{5};
  std::vector<float> x(M * K), y(M * N), bias(N), deq(N, 1e-3f);
  for (float& v : x) v = rng.uniform(-1, 1);
  std::vector<int8_t> w(N * K);
  for (int8_t& v : w) v = static_cast<int8_t>(static_cast<int>(rng.next() % 255) - 127);
  std::vector<int32_t> wsum(N);
  ref::weight_row_sums_s8(w.data(), N, K, wsum.data());
  const int64_t step = gemm_rows;  // rows per call (docs/performance.md)
  std::vector<Aligned> packs;
  for (int t = 0; t < threads; ++t) packs.emplace_back(kern::linear_pack_bytes(K));
  // Two ways to run it: linear_s8 repacking the weights on every call, and as the ViT block
  // runs it, the weights packed once (pack_weights_s8, timed with the calls) for
  // linear_s8_packed; a set that reads the file's layout runs linear_s8 both times.
  Aligned packed_w(kern::packed_weights_s8_bytes(K, N));
  const int64_t pack_cols = 4 * kern::kS8PackColumns;
  // On a loaded machine the wall time also counts the time the thread waited for a core;
  // the probe's best-of-repeats peak does not. The 1-thread GEMM's thread CPU time is
  // printed next to it (the kernel's own rate).
  double g1_cpu = 0;
  auto gemm = [&](int nthreads, bool prepacked) {
    struct Ctx {
      const kern::KernelSet* k;
      float *x, *y, *bias, *deq;
      int8_t *w, *packed;
      int32_t* wsum;
      int64_t M, K, N, step, pack_cols;
      std::vector<Aligned>* packs;
    } c{&ks,        x.data(), y.data(), bias.data(), deq.data(), w.data(),
        prepacked && ks.packs_s8_weights ? reinterpret_cast<int8_t*>(packed_w.p) : nullptr,
        wsum.data(), M,        K,        N,           step,       pack_cols, &packs};
    auto pack = [](void* arg, int t, int) {
      Ctx* g = static_cast<Ctx*>(arg);
      g->k->pack_weights_s8(g->w, g->K, g->N, t * g->pack_cols, std::min(g->N, (t + 1) * g->pack_cols), g->packed);
    };
    auto fn = [](void* arg, int t, int wk) {
      Ctx* g = static_cast<Ctx*>(arg);
      const int64_t r = t * g->step, m = std::min(g->step, g->M - r);
      if (g->packed)
        g->k->linear_s8_packed(g->x + r * g->K, m, g->K, g->K, 0.02f, g->packed, g->deq, g->wsum, g->bias, g->N,
                               g->y + r * g->N, g->N, kern::Act::kNone, nullptr, 0, (*g->packs)[wk].p);
      else
        g->k->linear_s8(g->x + r * g->K, m, g->K, g->K, 0.02f, g->w, g->deq, g->wsum, g->bias, g->N, g->y + r * g->N,
                        g->N, kern::Act::kNone, nullptr, 0, (*g->packs)[wk].p);
    };
    const int tasks = static_cast<int>((M + step - 1) / step);
    const int pack_tasks = c.packed ? static_cast<int>((N + pack_cols - 1) / pack_cols) : 0;
    auto run = [&](int n, void (*f)(void*, int, int)) {
      if (nthreads == 1)
        for (int t = 0; t < n; ++t) f(&c, t, 0);
      else if (n > 0)
        pool.run(n, f, &c);
    };
    std::vector<double> ts, cpu;
    for (int rep = 0; rep < 6; ++rep) {
      const double t0 = now_seconds(), c0 = thread_cpu_seconds();
      run(pack_tasks, pack);
      run(tasks, fn);
      if (rep) ts.push_back(now_seconds() - t0), cpu.push_back(thread_cpu_seconds() - c0);
    }
    if (nthreads == 1 && !prepacked) g1_cpu = 2.0 * M * K * N / median(cpu);
    return 2.0 * M * K * N / median(ts);
  };
  const double g1 = gemm(1, false), gT = threads > 1 ? gemm(threads, false) : g1;
  const double p1 = gemm(1, true), pT = threads > 1 ? gemm(threads, true) : p1;
  const double gemm_frac1 = roof.fraction("int8 GEMM, 1 thread", g1 / 1e9, "int8", false);
  const double gemm_fracT = roof.fraction("int8 GEMM, all threads", gT / 1e9, "int8", true);
  std::printf("\nint8 GEMM %lldx%lldx%lld (ViT fc1, quantise+pack+epilogue included, %lld rows per call): %.1f GOP/s "
              "on 1 thread (%.1f%% of the int8 peak), %.1f GOP/s on %d (%.1f%%)\n",
              static_cast<long long>(M), static_cast<long long>(K), static_cast<long long>(N),
              static_cast<long long>(step), g1 / 1e9,
              100 * gemm_frac1, gT / 1e9, threads, 100 * gemm_fracT);
  std::printf("  1 thread by its thread CPU time (not counting waits for a core): %.1f GOP/s (%.1f%% of the peak)\n",
              g1_cpu / 1e9, 100 * g1_cpu / 1e9 / roof.probe->ceiling_gops("int8", false));
  const double packed_frac1 = roof.fraction("int8 GEMM packed once, 1 thread", p1 / 1e9, "int8", false);
  const double packed_fracT = roof.fraction("int8 GEMM packed once, all threads", pT / 1e9, "int8", true);
  std::printf("  as the ViT block runs it, the weights packed once (%s, the pack timed too): %.1f GOP/s on 1 thread "
              "(%.1f%%), %.1f GOP/s on %d (%.1f%%)\n",
              ks.packs_s8_weights ? "pack_weights_s8 + linear_s8_packed" : "this set reads the file's layout",
              p1 / 1e9, 100 * packed_frac1, pT / 1e9, threads, 100 * packed_fracT);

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
        kern::ca_locations(*m->ks, m->ref_cam + (cam * m->Nc + cell) * m->Z * 2, m->Z, m->off + cell * m->HLP * 2,
                           m->H, m->L, m->P, inv_wh, loc + nv * m->HLP * 2);  // as the tokenizer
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
      double vit_ours = 0;
      for (const char* k : {"patch_embed", "vit_block", "vit_tap"})
        if (stage.count(k)) vit_ours += stage[k].time.median;
      std::printf("\nPyTorch, the fastest of its four CPU paths (tools/bench_peer.py, %g threads): tokenize %.3f s, "
                  "ViT %.3f s, MSDA pass %.3f s\n",
                  peer["threads"], peer["forward_s"], peer["vit_s"], peer["msda_ca_s"]);
      std::printf("speed-up vs PyTorch: tokenize %.2fx, ViT %.2fx, MSDA pass %.1fx\n", peer["forward_s"] / frame,
                  peer["vit_s"] / vit_ours, peer["msda_ca_s"] / msda_s);
    }
  }

  for (const std::string& why : roof.suspect)
    std::printf("WARNING: probe_suspect: %s (a kernel cannot beat the instruction peak: the probe under-read)\n",
                why.c_str());

  if (!json_path.empty()) {
    JsonWriter j;
    j.begin_object().field("model", model_path).field("preset", cfg.preset).field("threads", threads);
    j.field("kernels", ks.name).field("bf16_tile", tile).field("cpu", kern::cpu_features());
    j.field("precision", precision).field("mode", mode_name);
    j.field("warmup", warmup).field("frames", frame_s.size());
    write_peak_json(probe, &j);
    j.field("probe_suspect", roof.suspect.size()).key("probe_suspect_figures").begin_array();
    for (const std::string& why : roof.suspect) j.value(why);
    j.end_array().field("frame_s", frame).field("frame_gops", frame_fig.gops).key("frame").begin_object();
    write_spread_json(frame_fig.time, &j);
    j.field("gops", frame_fig.gops).field("roofline", frame_fig.roofline).end_object().key("stages").begin_object();
    for (const std::string& k : kinds) {
      j.key(k).begin_object().field("s", stage[k].time.median).field("gops", stage[k].gops);
      write_spread_json(stage[k].time, &j);
      j.field("roofline", stage[k].roofline).end_object();
    }
    j.end_object();
    if (full) {  // the frame in parts: tokenize, the decoder blocks (embed and final norm included), the heads
      j.key("parts").begin_object();
      for (int p = 0; p < 3; ++p) {
        j.key(kParts[p]).begin_object().field("s", part[p].time.median).field("gops", part[p].gops);
        write_spread_json(part[p].time, &j);
        j.field("roofline", part[p].roofline).end_object();
      }
      j.end_object();
    }
    j.field("roofline_peak_gops", probe.ceiling_gops(precision, true));
    j.field("arena_bytes", ht.arena.size()).field("weight_bytes", weight_bytes);
    j.field("model_file_bytes", model.file.size).key("int8_gemm").begin_object().field("m", M).field("k", K).field("n", N);
    j.field("rows_per_call", step);
    j.field("gops_1t", g1 / 1e9).field("gops_1t_thread_cpu", g1_cpu / 1e9).field("gops", gT / 1e9);
    j.field("frac_of_vnni_peak_1t", gemm_frac1);
    j.field("frac_of_vnni_peak", gemm_fracT).key("packed").begin_object();
    j.field("gops_1t", p1 / 1e9).field("gops", pT / 1e9).field("frac_of_vnni_peak_1t", packed_frac1);
    j.field("frac_of_vnni_peak", packed_fracT).end_object().end_object().field("msda_ca_pass_s", msda_s);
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
