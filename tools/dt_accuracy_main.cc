// dt-accuracy: how much a quantised model trades. Runs the fp32 model and a quantised one
// on the same frames and reports, per stage and per layer, cosine similarity, SQNR (dB)
// and max |error|; ends with pass/fail against the thresholds (exit 1 on fail).
//   dt-accuracy --ref fp32.dtm --model q.dtm [--rig RIG.json] [--frames N] [--frame-seed S]
//               [--inputs A.safetensors,B,...] [--min-cosine C] [--min-sqnr DB]
//               [--max-abs-err E] [--layer-rows R] [--sensitivity N] [--threads T] [--json OUT.json]
//               [--mode tokenize|full]
// Stages are docs/model.md's stage outputs; the verdict is on scene_tokens. --mode full also
// runs the decoder and heads (both models need their tensors) and reports each of their
// outputs and their Linears; the cosine and SQNR thresholds then hold for every output. Per layer: each
// Linear's output from the fp32 input (captured in the fp32 run) through its fp32 and its
// stored-precision weight — the layer's own error, not the accumulated one. --sensitivity N
// quantises one layer at a time (the N worst by that local SQNR; 0 = none, -1 = all),
// measures the scene tokens of each single-layer model on the first frame, ranks them
// and suggests --override flags for dt-quant (a progress line per layer on stderr).
// Default frames: 8 synthetic, seeds 2000+ (dt-quant calibrates on 1000+).
// `dt-accuracy --tasks …` measures task metrics instead (host/task_eval.h; its own options,
// `dt-accuracy --tasks --help`).
// Exit status: 0 pass, 1 fail (below a threshold), 2 bad input or error.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "host/cli.h"
#include "host/json.h"
#include "host/output_file.h"
#include "host/rig_file.h"
#include "quant/quantize.h"
#include "host/host_runtime.h"
#include "host/task_eval.h"
#include "host/thread_pool.h"
#include "runtime/graph/decoder.h"

using namespace dtrt;

namespace {

int fail(const Status& s) {
  std::fprintf(stderr, "dt-accuracy: %s\n", s.message);
  return 2;
}

// Non-finite values are counted, never summed (a NaN would make every figure NaN, and a
// NaN compares false against every threshold: it used to PASS).
struct ErrStats {
  double ab = 0, aa = 0, bb = 0, ee = 0, max_abs = 0;
  uint64_t n = 0, ref_non_finite = 0, q_non_finite = 0;
  void add(const float* a, const float* b, int64_t count) {  // a: fp32 reference, b: quantised
    for (int64_t i = 0; i < count; ++i) {
      const bool fa = std::isfinite(a[i]), fb = std::isfinite(b[i]);
      if (!fa || !fb) {
        ref_non_finite += !fa, q_non_finite += !fb;
        continue;
      }
      const double x = a[i], y = b[i], e = x - y;
      ab += x * y, aa += x * x, bb += y * y, ee += e * e;
      max_abs = std::max(max_abs, std::fabs(e));
    }
    n += static_cast<uint64_t>(count);
  }
  double cosine() const { return aa > 0 && bb > 0 ? ab / std::sqrt(aa * bb) : (aa == bb ? 1.0 : 0.0); }
  double sqnr_db() const { return ee > 0 ? 10.0 * std::log10(aa / ee) : 999.0; }
};

// Per-layer local error, from the fp32 run's observer.
struct LayerProbe {
  std::mutex mu;
  std::map<std::string, const LinearW*> ref_w, q_w;
  std::map<std::string, ErrStats> stats;
  std::vector<std::string> order;
  int64_t max_rows = 64;
};

void probe(void* ctx, const char* name, const float* x, int64_t rows, int64_t cols, int64_t ld) {
  LayerProbe* p = static_cast<LayerProbe*>(ctx);
  if (name == nullptr || x == nullptr) return;  // x null: an int8 conv that makes no input rows
  auto a = p->ref_w.find(name), b = p->q_w.find(name);
  if (a == p->ref_w.end() || b == p->q_w.end()) return;
  const LinearW& lr = *a->second;
  const LinearW& lq = *b->second;
  const int64_t m = std::min(rows, p->max_rows), N = lr.out;
  std::vector<float> ya(m * N), yb(m * N);
  std::vector<uint8_t> pack(kern::linear_pack_bytes(cols) + 64);
  void* pk = pack.data() + (64 - reinterpret_cast<uintptr_t>(pack.data()) % 64) % 64;
  const kern::KernelSet& ks = kern::kernels();
  ks.linear_f32(x, m, cols, ld, lr.w, cols, lr.b, N, ya.data(), N, kern::Act::kNone, pk);
  if (lq.dtype == DType::kI8)
    ks.linear_s8(x, m, cols, ld, lq.in_scale, static_cast<const int8_t*>(lq.data), lq.deq, lq.wsum, lq.b, N, yb.data(),
                 N, kern::Act::kNone, nullptr, 0.0f, pk);
  else if (lq.dtype == DType::kBF16)
    ks.linear_bf16(x, m, cols, ld, static_cast<const uint16_t*>(lq.data), lq.b, N, yb.data(), N, kern::Act::kNone, pk);
  else
    ks.linear_f32(x, m, cols, ld, lq.w, cols, lq.b, N, yb.data(), N, kern::Act::kNone, pk);
  std::lock_guard<std::mutex> lock(p->mu);
  auto it = p->stats.find(name);
  if (it == p->stats.end()) {
    p->order.push_back(name);
    it = p->stats.emplace(name, ErrStats()).first;
  }
  it->second.add(ya.data(), yb.data(), m * N);
}

std::map<std::string, const LinearW*> linear_map(const TokenizerWeights& w, const ModelConfig& cfg,
                                                 const DecoderWeights* dw = nullptr) {
  std::map<std::string, const LinearW*> m;
  LinearW* ls[1024];
  int n = collect_linears(const_cast<TokenizerWeights*>(&w), cfg, ls, 1024);
  for (int i = 0; i < n; ++i)
    if (ls[i]->name) m[ls[i]->name] = ls[i];
  n = dw ? collect_decoder_linears(const_cast<DecoderWeights*>(dw), cfg, ls, 1024) : 0;
  for (int i = 0; i < n; ++i)
    if (ls[i]->name) m[ls[i]->name] = ls[i];
  return m;
}

const char* dtype_name(DType d) { return precision_name(d); }

// The host copy of a model file's tensors (to build single-layer variants).
std::vector<ModelTensor> model_tensors(const ModelFile& m) {
  std::vector<ModelTensor> out;
  for (uint32_t i = 0; i < m.n_tensors; ++i) {
    const DtmTensor& t = m.table[i];
    ModelTensor mt;
    mt.name = t.name;
    mt.dtype = static_cast<DType>(t.dtype);
    mt.shape.assign(t.shape, t.shape + t.ndim);
    const uint8_t* p = static_cast<const uint8_t*>(m.payload(t));
    mt.data.assign(p, p + t.nbytes);
    if (t.n_scales) mt.scales.assign(m.scales(t), m.scales(t) + t.n_scales);
    out.push_back(std::move(mt));
  }
  return out;
}

// The reference must be the fp32 model: the per-layer probe runs its Linears in fp32 (an
// int8 or bf16 --ref has no fp32 weights to run: it crashed on a null weight pointer).
Status check_fp32_reference(const ModelFile& ref, const std::string& path) {
  for (uint32_t i = 0; i < ref.n_tensors; ++i) {
    const DtmTensor& t = ref.table[i];
    if (static_cast<DType>(t.dtype) != DType::kF32)
      return make_status(StatusCode::kInvalidArgument,
                         "--ref %s is not an fp32 model (tensor '%s' is %s): give the fp32 model as --ref", path.c_str(),
                         t.name, dtype_name(static_cast<DType>(t.dtype)));
  }
  return Status::Ok();
}

struct RunResult {
  std::vector<std::string> names;
  std::vector<std::vector<float>> stages;  // per frame × stage, concatenated per stage
  double seconds = 0;
};

Status run_frames(const ModelFile& model, const Rig& rig, const std::vector<std::vector<float>>& frames,
                  const PipelineOptions& base, std::vector<std::vector<std::vector<float>>>* out,
                  std::vector<std::string>* names, std::unique_ptr<HostPipeline>* keep = nullptr) {
  PipelineOptions opts = base;
  opts.keep_stages = true;
  auto hp = std::make_unique<HostPipeline>();
  DTRT_RETURN_IF_ERROR(make_pipeline(model, rig, opts, hp.get()));
  const Tokenizer& tok = hp->pipe->tokenizer();
  out->clear();
  for (const std::vector<float>& f : frames) {
    std::memcpy(hp->pipe->input().data, f.data(), hp->pipe->input().nbytes());
    DTRT_RETURN_IF_ERROR(hp->pipe->run());
    std::vector<std::vector<float>> st;
    names->clear();
    for (int i = 0; i < tok.stage_count(); ++i) {
      const TensorView v = tok.stage(i);
      names->push_back(tok.stage_name(i));
      st.emplace_back(v.f32(), v.f32() + v.numel());
    }
    for (int o = 0; opts.mode == RunMode::kFull && o < Decoder::kNumOutputs; ++o) {
      const TensorView v = hp->pipe->decoder().output(o);
      names->push_back(Decoder::output_name(o));
      st.emplace_back(v.f32(), v.f32() + v.numel());
    }
    out->push_back(std::move(st));
  }
  if (keep) *keep = std::move(hp);
  return Status::Ok();
}

void json_stats(JsonWriter* j, const ErrStats& s) {
  j->begin_object().field("cosine", s.cosine()).field("sqnr_db", s.sqnr_db()).field("max_abs_err", s.max_abs);
  j->field("n", s.n).field("ref_non_finite", s.ref_non_finite).field("quantised_non_finite", s.q_non_finite);
  j->end_object();
}

struct Args {
  std::string ref_path, model_path, rig_path = default_rig_path(), json_path;
  std::vector<std::string> frame_files;
  int n_frames = 8, threads = 2, sensitivity = 0;
  uint64_t frame_seed = 2000;
  double min_cos = 0.99, min_sqnr = 20.0, max_abs = -1;
  int64_t layer_rows = 64;
  std::string mode = "tokenize";
};

int parse_args(int argc, char** argv, Args* a) {
  Cli cli("dt-accuracy", "How much a quantised model trades: per stage and per layer against the fp32 model.");
  cli.input_file("--ref", &a->ref_path, "FP32.dtm", "the fp32 reference model").required();
  cli.model(&a->model_path, "the quantised model").required();
  cli.rig(&a->rig_path);
  cli.number("--frames", &a->n_frames, 1, 100000, "synthetic frames");
  cli.number("--frame-seed", &a->frame_seed, uint64_t{0}, UINT64_MAX, "seed of the first synthetic frame");
  cli.input_list("--inputs", &a->frame_files, "A,B,...", "input frame sets instead of synthetic frames");
  cli.number("--min-cosine", &a->min_cos, -1.0, 1.0, "pass: scene-token cosine at least this");
  cli.number("--min-sqnr", &a->min_sqnr, -1000.0, 1000.0, "pass: scene-token SQNR (dB) at least this");
  cli.number("--max-abs-err", &a->max_abs, -1.0, 1e30, "pass: scene-token max |error| at most this (-1: no limit)");
  cli.number("--layer-rows", &a->layer_rows, int64_t{1}, int64_t{1} << 30, "rows per call of the per-layer probe");
  cli.number("--sensitivity", &a->sensitivity, -1, 100000, "quantise the N worst layers one at a time (-1: all)");
  cli.threads(&a->threads);
  cli.json(&a->json_path);
  cli.choice("--mode", &a->mode, {"tokenize", "full"}, "full: the decoder and heads too (both models need them)");
  bool tasks = false;  // seen by main() before this parser: listed here for --help
  cli.flag("--tasks", &tasks, "task metrics of full-mode models on dt-synth samples instead (dt-accuracy --tasks --help)");
  return cli.parse(argc, argv);
}

// `dt-accuracy --tasks`: its own command line (host/task_eval.h).
bool tasks_mode(int argc, char** argv) {
  for (int i = 1; i < argc; ++i)
    if (std::strcmp(argv[i], "--tasks") == 0) return true;
  return false;
}

int parse_task_args(int argc, char** argv, TaskEvalArgs* a) {
  Cli cli("dt-accuracy", "dt-accuracy --tasks: task metrics in full mode on held-out dt-synth scenes, with the "
                         "trivial baselines (docs/accuracy.md).");
  bool tasks = false;
  a->rig_path = default_rig_path();
  cli.flag("--tasks", &tasks, "task metrics mode").required();
  cli.text("--data", &a->data, "DIR", "dt-synth directory with heldout/ and train/").required();
  cli.input_files("--model", &a->models, "MODEL.dtm", "runtime model file (.dtm) to evaluate (repeatable)");
  cli.texts("--name", &a->names, "NAME", "row name of each --model, in order (default: the file name)");
  cli.input_files("--rows", &a->rows_files, "ROWS.json", "JSON with extra \"rows\" (tools/train/evaluate.py), repeatable");
  cli.number("--scenes", &a->scenes, size_t{0}, size_t{1} << 30, "held-out samples to use (0: all)");
  cli.number("--baseline-scenes", &a->baseline_scenes, size_t{0}, size_t{1} << 30,
             "training samples for the baselines (0: none)");
  cli.rig(&a->rig_path);
  cli.json(&a->json_path, "write the rows and baselines as JSON to FILE");
  return cli.parse(argc, argv);
}

}  // namespace

int main(int argc, char** argv) {
  if (tasks_mode(argc, argv)) {
    TaskEvalArgs targs;
    if (const int rc = parse_task_args(argc, argv, &targs); rc != kCliContinue) return rc;
    return run_task_eval(targs);
  }
  Args args;
  if (const int rc = parse_args(argc, argv, &args); rc != kCliContinue) return rc;
  const std::string &ref_path = args.ref_path, &model_path = args.model_path, &rig_path = args.rig_path;
  const std::string& json_path = args.json_path;
  const int threads = args.threads, sensitivity = args.sensitivity;
  const double min_cos = args.min_cos, min_sqnr = args.min_sqnr, max_abs = args.max_abs;
  const int64_t layer_rows = args.layer_rows;
  HostModel ref_m, q_m;
  Status s = load_model(ref_path, &ref_m);
  if (s.ok()) s = check_fp32_reference(ref_m.file, ref_path);
  if (s.ok()) s = check_finite_weights(ref_m.file, ref_path);
  if (s.ok()) s = load_model(model_path, &q_m);
  if (s.ok()) s = check_finite_weights(q_m.file, model_path);
  if (!s.ok()) return fail(s);
  if (std::memcmp(&ref_m.file.config, &q_m.file.config, sizeof(ModelConfig)) != 0)
    return fail(make_status(StatusCode::kInvalidArgument, "the two models have different configs"));
  Rig rig;
  const ModelConfig& cfg = ref_m.file.config;
  if (!(s = load_rig_file(rig_path, &rig)).ok() || !(s = check_rig_for_model(rig, cfg)).ok()) return fail(s);
  std::vector<std::vector<float>> frames;
  if (!args.frame_files.empty()) s = load_frames(args.frame_files, cfg, &frames);
  else s = synthetic_frames(rig, cfg, args.frame_seed, args.n_frames, &frames);
  if (!s.ok()) return fail(s);

  ThreadPool pool(threads);
  PipelineOptions opts;
  opts.parallel = pool.parallel();
  const bool full = args.mode == "full";
  if (full) opts.mode = RunMode::kFull;

  // The quantised model first (its weights are the probe's), then fp32 with the probe.
  std::vector<std::vector<std::vector<float>>> q_out, r_out;
  std::vector<std::string> names;
  std::unique_ptr<HostPipeline> q_tok;
  double t0 = now_seconds();
  if (!(s = run_frames(q_m.file, rig, frames, opts, &q_out, &names, &q_tok)).ok()) return fail(s);
  const double q_s = (now_seconds() - t0) / frames.size();
  LayerProbe probe_ctx;
  probe_ctx.max_rows = layer_rows;
  probe_ctx.q_w = linear_map(q_tok->pipe->tokenizer().weights(), cfg, full ? &q_tok->pipe->decoder().weights() : nullptr);
  auto ref_w = std::make_unique<TokenizerWeights>();  // the fp32 weights, bound without an arena
  auto ref_dw = std::make_unique<DecoderWeights>();
  if (!(s = bind_from_model(ref_m.file, ref_w.get())).ok()) return fail(s);
  if (full && !(s = bind_decoder_from_model(ref_m.file, ref_dw.get())).ok()) return fail(s);
  probe_ctx.ref_w = linear_map(*ref_w, cfg, full ? ref_dw.get() : nullptr);
  PipelineOptions probed = opts;
  probed.tokenizer.observer = &probe;
  probed.tokenizer.observer_ctx = &probe_ctx;
  probed.decoder.observer = &probe;
  probed.decoder.observer_ctx = &probe_ctx;
  t0 = now_seconds();
  if (!(s = run_frames(ref_m.file, rig, frames, probed, &r_out, &names)).ok()) return fail(s);
  const double r_s = (now_seconds() - t0) / frames.size();

  std::vector<ErrStats> stage(names.size());
  for (size_t f = 0; f < frames.size(); ++f)
    for (size_t i = 0; i < names.size(); ++i)
      stage[i].add(r_out[f][i].data(), q_out[f][i].data(), static_cast<int64_t>(r_out[f][i].size()));

  std::printf("dt-accuracy: %s vs %s, %s preset, %zu frame(s), kernels %s, %d thread(s)\n", model_path.c_str(),
              ref_path.c_str(), cfg.preset, frames.size(), q_tok->pipe->tokenizer().kernel_name(), threads);
  std::printf("\nper stage (fp32 reference vs quantised, all frames):\n  %-22s %12s %10s %12s\n", "stage", "cosine",
              "SQNR dB", "max|err|");
  for (size_t i = 0; i < names.size(); ++i)
    std::printf("  %-22s %12.7f %10.2f %12.4g\n", names[i].c_str(), stage[i].cosine(), stage[i].sqnr_db(),
                stage[i].max_abs);
  std::printf("\nper layer (own error: fp32 input through fp32 vs stored weights, up to %lld rows a call):\n"
              "  %-66s %5s %10s %10s %10s\n",
              static_cast<long long>(layer_rows), "weight", "dtype", "cosine", "SQNR dB", "max|err|");
  for (const std::string& n : probe_ctx.order) {
    const ErrStats& e = probe_ctx.stats[n];
    std::printf("  %-66s %5s %10.7f %10.2f %10.4g\n", n.c_str(), dtype_name(probe_ctx.q_w[n]->dtype), e.cosine(),
                e.sqnr_db(), e.max_abs);
  }

  // Sensitivity: one quantised layer at a time.
  struct Sens {
    std::string name;
    double sqnr, cosine;
  };
  std::vector<Sens> sens;
  if (sensitivity != 0) {
    std::vector<std::string> cand;
    for (const std::string& n : probe_ctx.order)  // the tokenizer's layers: measured on the scene tokens
      if (probe_ctx.q_w[n]->dtype != DType::kF32 && n.compare(0, 8, "decoder.") != 0 && n.compare(0, 6, "heads.") != 0)
        cand.push_back(n);
    std::sort(cand.begin(), cand.end(),
              [&](const std::string& a, const std::string& b) { return probe_ctx.stats[a].sqnr_db() < probe_ctx.stats[b].sqnr_db(); });
    if (sensitivity > 0 && static_cast<size_t>(sensitivity) < cand.size()) cand.resize(static_cast<size_t>(sensitivity));
    const std::vector<ModelTensor> base = model_tensors(ref_m.file), quant = model_tensors(q_m.file);
    const ModelTensor* records = nullptr;
    for (const ModelTensor& t : quant)
      if (t.name == kQuantRecordsTensor) records = &t;
    std::vector<std::vector<float>> one(frames.begin(), frames.begin() + 1);
    const size_t tok_stage = static_cast<size_t>(std::find(names.begin(), names.end(), "scene_tokens") - names.begin());
    const std::vector<float>& ref_tok = r_out[0][tok_stage];
    PipelineOptions tok_opts = opts;
    tok_opts.mode = RunMode::kTokenize;
    for (size_t ci = 0; ci < cand.size(); ++ci) {
      const std::string& n = cand[ci];
      std::fprintf(stderr, "dt-accuracy: sensitivity %zu/%zu: %s\n", ci + 1, cand.size(), n.c_str());
      std::vector<ModelTensor> mix = base;
      for (ModelTensor& t : mix)
        for (const ModelTensor& q : quant)
          if (q.name == t.name && t.name == n) t = q;
      if (records) {
        ModelTensor r = *records;
        std::vector<uint8_t> keep;
        const QuantRecord* rs = reinterpret_cast<const QuantRecord*>(records->data.data());
        for (size_t i = 0; i < records->data.size() / sizeof(QuantRecord); ++i)
          if (n == rs[i].weight) keep.insert(keep.end(), records->data.begin() + i * sizeof(QuantRecord),
                                              records->data.begin() + (i + 1) * sizeof(QuantRecord));
        if (!keep.empty()) {
          r.data = keep;
          r.shape = {static_cast<uint32_t>(keep.size())};
          mix.push_back(r);
        }
      }
      HostModel single;
      if (!(s = model_from_tensors(cfg, mix, &single)).ok()) return fail(s);
      std::vector<std::vector<std::vector<float>>> o;
      std::vector<std::string> nm;
      if (!(s = run_frames(single.file, rig, one, tok_opts, &o, &nm)).ok()) return fail(s);
      ErrStats e;
      e.add(ref_tok.data(), o[0][tok_stage].data(), static_cast<int64_t>(ref_tok.size()));
      sens.push_back({n, e.sqnr_db(), e.cosine()});
    }
    std::sort(sens.begin(), sens.end(), [](const Sens& a, const Sens& b) { return a.sqnr < b.sqnr; });
    std::printf("\nsensitivity (only this layer quantised; scene tokens of frame 0), most sensitive first:\n");
    for (const Sens& e : sens) std::printf("  %-66s SQNR %7.2f dB  cosine %.7f\n", e.name.c_str(), e.sqnr, e.cosine);
  }

  const ErrStats& tok = stage[static_cast<size_t>(std::find(names.begin(), names.end(), "scene_tokens") - names.begin())];
  bool pass = tok.cosine() >= min_cos && tok.sqnr_db() >= min_sqnr && (max_abs < 0 || tok.max_abs <= max_abs);
  // Full mode: the cosine and SQNR thresholds hold for every decoder and head output too
  // (max|err| stays a scene-token bound: logits and depths have their own scales).
  std::string worst_head;
  double worst_sqnr = 1e9;
  for (size_t i = 0; full && i < names.size(); ++i) {
    if (names[i].compare(0, 8, "decoder.") != 0 && names[i].compare(0, 6, "heads.") != 0) continue;
    if (stage[i].sqnr_db() < worst_sqnr) worst_sqnr = stage[i].sqnr_db(), worst_head = names[i];
    pass = pass && stage[i].cosine() >= min_cos && stage[i].sqnr_db() >= min_sqnr;
  }
  for (size_t i = 0; i < names.size(); ++i)
    if (stage[i].ref_non_finite || stage[i].q_non_finite) {
      std::printf("\nstage %s: %llu non-finite (NaN/Inf) values from the fp32 reference, %llu from the quantised "
                  "model: FAIL\n", names[i].c_str(), static_cast<unsigned long long>(stage[i].ref_non_finite),
                  static_cast<unsigned long long>(stage[i].q_non_finite));
      pass = false;
    }
  std::vector<std::string> suggest;
  if (!sens.empty()) {
    // Layers that alone cost more than a tenth of the noise budget.
    const double budget = std::max(min_sqnr, tok.sqnr_db()) + 10.0;
    for (const Sens& e : sens)
      if (e.sqnr < budget && suggest.size() < 8) suggest.push_back(e.name);
    if (!suggest.empty()) {
      std::printf("\nsuggested dt-quant overrides (each alone costs > 1/10 of the noise at %.1f dB):\n ", budget - 10.0);
      for (const std::string& n : suggest) std::printf(" --override '%s=bf16'", n.c_str());
      std::printf("\n");
    }
  }
  std::printf("\nscene_tokens: cosine %.7f (min %.4f), SQNR %.2f dB (min %.1f), max|err| %.4g%s%s\n", tok.cosine(),
              min_cos, tok.sqnr_db(), min_sqnr, tok.max_abs, max_abs >= 0 ? " (max " : "",
              max_abs >= 0 ? (std::to_string(max_abs) + ")").c_str() : "");
  if (full)
    std::printf("decoder and heads: lowest SQNR %.2f dB (%s); every output within the thresholds: %s\n", worst_sqnr,
                worst_head.c_str(), pass ? "yes" : "no");
  std::printf("time per frame: quantised %.3f s, fp32 %.3f s (fp32 includes the per-layer probe)\n", q_s, r_s);
  std::printf("%s\n", pass ? "PASS" : "FAIL");

  if (!json_path.empty()) {
    JsonWriter j;
    j.begin_object().field("ref", ref_path).field("model", model_path).field("preset", cfg.preset);
    j.field("frames", frames.size()).field("kernels", q_tok->pipe->tokenizer().kernel_name());
    j.key("thresholds").begin_object().field("min_cosine", min_cos).field("min_sqnr_db", min_sqnr);
    j.field("max_abs_err", max_abs).end_object();
    json_stats(&j.key("scene_tokens"), tok);
    j.field("pass", pass).key("stages").begin_object();
    for (size_t i = 0; i < names.size(); ++i) json_stats(&j.key(names[i]), stage[i]);
    j.end_object().key("layers").begin_object();
    for (const std::string& n : probe_ctx.order) {
      j.key(n).begin_object().field("dtype", dtype_name(probe_ctx.q_w[n]->dtype));
      json_stats(&j.key("stats"), probe_ctx.stats[n]);
      j.end_object();
    }
    j.end_object().key("sensitivity").begin_array();
    for (const Sens& e : sens)
      j.begin_object().field("layer", e.name).field("sqnr_db", e.sqnr).field("cosine", e.cosine).end_object();
    j.end_array().key("suggested_overrides").begin_array();
    for (const std::string& n : suggest) j.value(n + "=bf16");
    j.end_array().key("seconds_per_frame").begin_object().field("quantised", q_s).field("fp32_probed", r_s);
    j.end_object().end_object();
    if (!(s = write_whole_file(json_path, j.text() + "\n")).ok()) return fail(s);
  }
  return pass ? 0 : 1;
}
