// dt-cost: the cost model of a frame on an ECU core that is not here (docs/deployment.md,
// "Cost model"). For a model file it counts, per stage (graph node kind), the multiply-adds
// by arithmetic — int8 dot products (int8 Linears and int8 attention), fp32 FMAs (fp32 /
// bf16 Linears, fp32 attention) and the deformable attention's bilinear sampling (fp32) —
// and the bytes a stage must move (weights once, each Linear's fp32 input and output, the
// sampled value taps). The Linears are counted as they run (TokenizerOptions::observer on
// one frame of the synthetic world, through the Pipeline), attention and sampling from the
// config and the rig.
//
// With --bench (dt-bench --json of the SAME model on this machine) it derives each stage's
// fraction of the host's measured peak, and estimates the stage on the ECU as its MACs at
// the ECU's peak divided by that same fraction, but never faster than its bytes at the
// ECU's DRAM bandwidth. The ECU is a core profile (--ecu orin: 12 × Cortex-A78AE at 2.2 GHz;
// every figure overridable). An estimate, not a measurement: it assumes the NEON kernels
// reach the fraction of peak the x86 kernels reach, and that the work spreads over all cores.
//   dt-cost --model M.dtm [--rig RIG.json] [--bench BENCH.json] [--ecu orin|rcar-v4h]
//           [--cores N] [--ghz F] [--int8-macs-per-cycle N] [--fp32-macs-per-cycle N] [--dram-gbs B]
//           [--json OUT.json]
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include "host/cli.h"
#include "host/host_runtime.h"
#include "host/json.h"
#include "host/output_file.h"
#include "host/regular_file.h"
#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "runtime/geometry/geometry.h"

using namespace dtrt;

namespace {

// A core the estimate is for. Per-cycle figures are per core, 128-bit NEON, from Arm's
// software optimisation guides (docs/deployment.md cites them).
struct EcuProfile {
  const char* name;
  const char* about;
  int cores;
  double ghz;
  double int8_macs_per_cycle;  // SDOT: 2 per cycle × 16 multiply-adds
  double fp32_macs_per_cycle;  // FMLA (vector): 2 per cycle × 4
  double dram_gbs;             // 0: not modelled
};
const EcuProfile kProfiles[] = {
    {"orin", "NVIDIA Orin: 12 x Cortex-A78AE at 2.2 GHz (arm-dotprod), LPDDR5 204.8 GB/s", 12, 2.2, 32, 8, 204.8},
    {"rcar-v4h", "Renesas R-Car V4H: 4 x Cortex-A76 at 1.8 GHz (arm-dotprod); DRAM not modelled", 4, 1.8, 32, 8, 0},
};

struct StageCost {
  double int8_macs = 0, fp32_macs = 0, sample_macs = 0;  // multiply-adds
  double weight_bytes = 0, act_bytes = 0;
  double host_s = -1;  // from the dt-bench JSON
};

struct Counter {
  const ModelFile* model = nullptr;
  const Tokenizer* tok = nullptr;
  bool on = false;
  int node = -1;
  std::mutex mu;
  std::map<std::string, StageCost> stage;            // by node kind
  std::map<std::string, std::string> weight_stage;   // each weight counted once, where it is used
  std::vector<std::string> order;                    // stage kinds in graph order
  std::map<int, bool> node_has_int8_qkv;
};

void on_node(void* ctx, int node, bool end) {
  Counter* c = static_cast<Counter*>(ctx);
  if (!c->on) return;
  std::lock_guard<std::mutex> lock(c->mu);
  c->node = end ? -1 : node;
  const std::string kind = c->tok->node_kind(node);
  if (!end && !c->stage.count(kind)) c->order.push_back(kind), c->stage[kind];
}

void on_linear(void* ctx, const char* weight, const float*, int64_t rows, int64_t cols, int64_t) {
  Counter* c = static_cast<Counter*>(ctx);
  if (!c->on || c->node < 0) return;
  const DtmTensor* t = c->model->find(weight);
  if (t == nullptr) return;
  const double n = t->shape[0], macs = static_cast<double>(rows) * static_cast<double>(cols) * n;
  const bool int8 = t->dtype == static_cast<uint32_t>(DType::kI8);
  std::lock_guard<std::mutex> lock(c->mu);
  StageCost& s = c->stage[c->tok->node_kind(c->node)];
  (int8 ? s.int8_macs : s.fp32_macs) += macs;
  s.act_bytes += 4.0 * static_cast<double>(rows) * (static_cast<double>(cols) + n);
  if (c->weight_stage.emplace(weight, c->tok->node_kind(c->node)).second) s.weight_bytes += static_cast<double>(t->nbytes);
  if (int8 && std::strstr(weight, "attn.qkv.weight")) c->node_has_int8_qkv[c->node] = true;
}

// What the observer does not see: attention's two products and the bilinear sampling.
void add_attention_and_sampling(const Tokenizer& tok, const Rig& rig, Counter* c) {
  const ModelConfig& cfg = tok.config();
  const double cams = cfg.n_cams, np = cfg_np(cfg), d = cfg.vit_dim, N = cfg_bev_cells(cfg), C = cfg.c_bev;
  std::vector<float> ref(static_cast<size_t>(cfg.n_cams) * cfg_bev_cells(cfg) * cfg.z_anchors * 2);
  std::vector<uint8_t> vis(static_cast<size_t>(cfg.n_cams) * cfg_bev_cells(cfg)), count(cfg_bev_cells(cfg));
  compute_reference_points(cfg, rig, ref.data(), vis.data(), count.data());
  double pairs = 0;
  for (uint8_t v : vis) pairs += v;
  for (int i = 0; i < tok.node_count(); ++i) {
    const std::string k = tok.node_kind(i);
    StageCost& s = c->stage[k];
    if (k == "vit_block") {  // S = Q·Kᵀ and O = P·V per camera: 2 · np² · d
      (c->node_has_int8_qkv.count(i) ? s.int8_macs : s.fp32_macs) += cams * 2 * np * np * d;
    } else if (k == "self_attn" || k == "cross_attn") {  // 4 corners × head size per tap
      const bool sa = k == "self_attn";
      const double taps = sa ? N * cfg.sa_heads * cfg.sa_points : pairs * cfg.ca_heads * cfg.ca_levels * cfg.ca_points;
      const double hd = C / (sa ? cfg.sa_heads : cfg.ca_heads);
      s.sample_macs += taps * 4 * hd;
      s.act_bytes += taps * 4 * hd * 4;  // each corner reads hd fp32 values
    }
  }
}

bool read_bench(const std::string& path, std::map<std::string, StageCost>* stages, double* int8_gops,
                double* fp32_gflops, std::string* why) {
  std::string text;
  const Status read = read_regular_file(path, &text);
  if (!read.ok()) return *why = read.message, false;
  JsonValue j;
  if (!parse_json(text, &j, why)) return *why = path + ": " + *why, false;
  const JsonValue* peak = j.get("peak");
  const JsonValue* st = j.get("stages");
  const JsonValue* vnni = peak ? peak->get("vnni_gops") : nullptr;
  const JsonValue* fma = peak ? peak->get("fma_gflops") : nullptr;
  if (!st || !st->is_object() || !vnni || !fma || !vnni->is_number() || !fma->is_number())
    return *why = path + ": not a dt-bench --json file (peak.vnni_gops, peak.fma_gflops, stages)", false;
  *int8_gops = vnni->number, *fp32_gflops = fma->number;
  for (size_t i = 0; i < st->keys.size(); ++i) {
    const JsonValue* s = st->items[i].get("s");
    if (s && s->is_number() && stages->count(st->keys[i])) (*stages)[st->keys[i]].host_s = s->number;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-cost", "The cost model of a frame on an ECU core that is not here (docs/deployment.md).");
  std::string model_path, rig_path = default_rig_path(), bench_path, json_path, ecu = "orin";
  // The overrides start at the first profile's figures (what --help shows); a given one
  // replaces the chosen profile's.
  int cores = kProfiles[0].cores;
  double ghz = kProfiles[0].ghz, int8_mpc = kProfiles[0].int8_macs_per_cycle;
  double fp32_mpc = kProfiles[0].fp32_macs_per_cycle, dram_gbs = kProfiles[0].dram_gbs;
  cli.model(&model_path).required();
  cli.rig(&rig_path);
  cli.input_file("--bench", &bench_path, "BENCH.json", "dt-bench --json of the same model here: per-stage ECU estimates");
  cli.choice("--ecu", &ecu, {"orin", "rcar-v4h"}, "the ECU's core profile");
  const CliOpt o_cores = cli.number("--cores", &cores, 1, 4096, "cores (default: the --ecu profile's; orin's shown)");
  const CliOpt o_ghz = cli.number("--ghz", &ghz, 0.01, 100.0, "clock in GHz (default: the profile's)");
  const CliOpt o_int8 = cli.number("--int8-macs-per-cycle", &int8_mpc, 0.001, 1e6,
                                   "int8 multiply-adds per cycle and core (default: the profile's)");
  const CliOpt o_fp32 = cli.number("--fp32-macs-per-cycle", &fp32_mpc, 0.001, 1e6,
                                   "fp32 multiply-adds per cycle and core (default: the profile's)");
  const CliOpt o_dram = cli.number("--dram-gbs", &dram_gbs, 0.0, 1e6, "DRAM bandwidth in GB/s, 0: not modelled "
                                   "(default: the profile's)");
  cli.json(&json_path);
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  EcuProfile p{};
  for (const EcuProfile& e : kProfiles)
    if (ecu == e.name) p = e;
  if (o_cores.given()) p.cores = cores;
  if (o_ghz.given()) p.ghz = ghz;
  if (o_int8.given()) p.int8_macs_per_cycle = int8_mpc;
  if (o_fp32.given()) p.fp32_macs_per_cycle = fp32_mpc;
  if (o_dram.given()) p.dram_gbs = dram_gbs;

  HostModel model;
  Rig rig;
  Status s = load_model(model_path, &model);
  if (s.ok()) s = load_rig_file(rig_path, &rig);
  if (s.ok()) s = check_rig_for_model(rig, model.file.config);
  Counter counter;
  PipelineOptions opts;
  opts.tokenizer.observer = on_linear, opts.tokenizer.observer_ctx = &counter;
  opts.tokenizer.node_hook = on_node, opts.tokenizer.node_hook_ctx = &counter;
  HostPipeline hp;
  if (s.ok()) s = make_pipeline(model.file, rig, opts, &hp);
  if (!s.ok()) return std::fprintf(stderr, "dt-cost: %s\n", s.message), kExitError;
  const Tokenizer& tok = hp.pipe->tokenizer();
  const ModelConfig& cfg = tok.config();
  counter.model = &model.file, counter.tok = &tok;
  std::vector<float> img(static_cast<size_t>(hp.pipe->input().numel()));
  if (!(s = render_synthetic_frames(rig, cfg.img_h, cfg.img_w, 1, img.data())).ok())
    return std::fprintf(stderr, "dt-cost: %s\n", s.message), kExitError;
  std::memcpy(hp.pipe->input().data, img.data(), img.size() * sizeof(float));
  counter.on = true;
  if (!(s = hp.pipe->run()).ok()) return std::fprintf(stderr, "dt-cost: %s\n", s.message), kExitError;
  counter.on = false;
  add_attention_and_sampling(tok, rig, &counter);

  double host_int8 = 0, host_fp32 = 0;
  std::string why;
  const bool bench = !bench_path.empty();
  if (bench && !read_bench(bench_path, &counter.stage, &host_int8, &host_fp32, &why))
    return std::fprintf(stderr, "dt-cost: %s\n", why.c_str()), kExitError;

  const double ecu_int8 = p.cores * p.ghz * 1e9 * p.int8_macs_per_cycle, ecu_fp32 = p.cores * p.ghz * 1e9 * p.fp32_macs_per_cycle;
  std::printf("dt-cost: %s (%s preset, kernels here %s)\n", model_path.c_str(), cfg.preset, tok.kernel_name());
  char dram[32] = "not modelled";
  if (p.dram_gbs > 0) std::snprintf(dram, sizeof dram, "%.1f GB/s", p.dram_gbs);
  std::printf("ECU: %s\n  peak int8 %.0f GMAC/s (%d x %.2f GHz x %.0f), fp32 %.0f GMAC/s (x %.0f), DRAM %s\n", p.about,
              ecu_int8 / 1e9, p.cores, p.ghz, p.int8_macs_per_cycle, ecu_fp32 / 1e9, p.fp32_macs_per_cycle, dram);
  if (bench)
    std::printf("host peaks (dt-bench, all threads): int8 %.0f GMAC/s, fp32 %.0f GMAC/s\n", host_int8 / 2, host_fp32 / 2);
  std::printf("\n  %-13s %9s %9s %9s %9s %9s", "stage", "int8 GMAC", "fp32 GMAC", "sample GM", "weight MB", "act MB");
  if (bench) std::printf(" %9s %8s %10s %6s", "host ms", "of peak", "ECU est ms", "bound");
  std::printf("\n");
  StageCost total;
  double total_est = 0;
  JsonWriter js;
  js.begin_object().field("model", model_path).field("ecu", p.name).key("stages").begin_object();
  for (size_t i = 0; i < counter.order.size(); ++i) {
    const std::string& k = counter.order[i];
    const StageCost& c = counter.stage[k];
    total.int8_macs += c.int8_macs, total.fp32_macs += c.fp32_macs, total.sample_macs += c.sample_macs;
    total.weight_bytes += c.weight_bytes, total.act_bytes += c.act_bytes;
    std::printf("  %-13s %9.2f %9.2f %9.2f %9.1f %9.1f", k.c_str(), c.int8_macs / 1e9, c.fp32_macs / 1e9,
                c.sample_macs / 1e9, c.weight_bytes / 1e6, c.act_bytes / 1e6);
    double frac = 0, est = 0;
    const char* bound = "";
    if (bench && c.host_s > 0) {
      const double at_peak = 2 * c.int8_macs / (host_int8 * 1e9) + 2 * (c.fp32_macs + c.sample_macs) / (host_fp32 * 1e9);
      frac = at_peak / c.host_s;
      const double compute = frac > 0 ? (c.int8_macs / ecu_int8 + (c.fp32_macs + c.sample_macs) / ecu_fp32) / frac
                                       : c.host_s * (host_fp32 / 2 * 1e9) / ecu_fp32;  // no MACs: float work at the host's pace per FMA
      const double memory = p.dram_gbs > 0 ? (c.weight_bytes + c.act_bytes) / (p.dram_gbs * 1e9) : 0;
      est = memory > compute ? memory : compute;
      bound = frac <= 0 ? "elem" : memory > compute ? "DRAM" : "MACs";
      total_est += est;
      std::printf(" %9.1f %7.1f%% %10.1f %6s", c.host_s * 1e3, 100 * frac, est * 1e3, bound);
    }
    std::printf("\n");
    js.key(k).begin_object().field("int8_macs", c.int8_macs).field("fp32_macs", c.fp32_macs);
    js.field("sample_macs", c.sample_macs).field("weight_bytes", c.weight_bytes).field("act_bytes", c.act_bytes);
    js.field("host_s", c.host_s).field("fraction_of_peak", frac).field("ecu_est_s", est).end_object();
  }
  std::printf("  %-13s %9.2f %9.2f %9.2f %9.1f %9.1f", "frame", total.int8_macs / 1e9, total.fp32_macs / 1e9,
              total.sample_macs / 1e9, total.weight_bytes / 1e6, total.act_bytes / 1e6);
  if (bench) std::printf(" %9s %8s %10.1f   (estimate)", "", "", total_est * 1e3);
  std::printf("\n");
  js.end_object().field("frame_ecu_est_s", total_est).field("int8_macs", total.int8_macs);
  js.field("fp32_macs", total.fp32_macs).field("sample_macs", total.sample_macs).end_object();
  if (!json_path.empty() && !(s = write_whole_file(json_path, js.text() + "\n")).ok())
    return std::fprintf(stderr, "dt-cost: %s\n", s.message), kExitError;
  return kExitOk;
}
