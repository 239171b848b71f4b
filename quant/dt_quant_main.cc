// dt-quant: a safetensors checkpoint → a runtime model file (.dtm), in fp32, bf16 or int8.
//   dt-quant --precision {fp32,bf16,int8} [--calib N | --inputs A.safetensors,B...]
//            [--calib-method minmax|percentile|mse] [--percentile P] [--calib-seed S]
//            [--override NAME_GLOB=PRECISION ...] [--rig RIG.json] [--threads N]
//            [--preset tiny|ecu|paper] [--map FILE|NAME] [--no-decoder]
//            [--stress-outliers SEED [--stress-channels K]] [--smooth ALPHA] in.safetensors -o model.dtm
// --map: a name-map file or a shipped map (drivetok, dinov3-hf, timm-vit; quant/name_map.h).
// int8 calibrates activation scales by running the fp32 model over N synthetic frames
// (render_synthetic_frames, seeds S, S+1, …; default 8 frames from seed 1000) or over
// input frame sets (--inputs), printing a progress line per frame; through the decoder and
// heads too when the checkpoint has them (their Linears and convs follow the same precision
// rules); --no-decoder leaves the decoder's tensors out (a tokenizer-only model). Rules:
// docs/quantization.md.
// --stress-outliers applies the exact outlier transform of quant/outliers.h first (a test of
// the int8 scheme); --smooth migrates activation outliers into the int8 weights (SmoothQuant).
#include <cstdio>
#include <cstring>
#include <memory>
#include <set>
#include <string>

#include "host/cli.h"
#include "host/host_runtime.h"
#include "host/rig_file.h"
#include "quant/convert.h"
#include "quant/outliers.h"
#include "quant/quantize.h"
#include "host/seeded_init.h"
#include "host/thread_pool.h"

using namespace dtrt;

namespace {

int fail(const Status& st) {
  std::fprintf(stderr, "dt-quant: %s\n", st.message);
  return kExitError;
}

struct Args {
  std::string precision = "fp32", preset, map_path, in, out, rig_path = default_rig_path(), method_name = "mse";
  std::vector<std::string> calib_files, override_texts;
  int calib_n = 8, threads = 2, stress_channels = 4;
  bool no_decoder = false;
  uint64_t calib_seed = 1000, stress_seed = 0;
  double smooth = 0.5;
  bool stress = false, smoothing = false;  // --stress-outliers / --smooth given
  double percentile = 99.99;
  DType base = DType::kF32;
  CalibMethod method = CalibMethod::kMse;
  std::vector<PrecisionOverride> overrides;
};

int parse_args(int argc, char** argv, Args* a) {
  Cli cli("dt-quant", "A safetensors checkpoint to a runtime model file (.dtm) in fp32, bf16 or int8.");
  cli.choice("--precision", &a->precision, {"fp32", "bf16", "int8"}, "precision of the Linear weights");
  cli.number("--calib", &a->calib_n, 1, 10000, "int8: synthetic calibration frames");
  cli.input_list("--inputs", &a->calib_files, "A,B,...", "int8: calibrate on these input frame sets instead");
  cli.choice("--calib-method", &a->method_name, {"minmax", "percentile", "mse"}, "int8 activation scale rule");
  cli.number("--percentile", &a->percentile, 50.0, 100.0, "percentile of --calib-method percentile");
  cli.number("--calib-seed", &a->calib_seed, uint64_t{0}, UINT64_MAX, "seed of the first synthetic frame");
  cli.texts("--override", &a->override_texts, "GLOB=PRECISION", "precision of the weights matching GLOB (repeatable)");
  cli.rig(&a->rig_path, false, "rig the calibration frames are rendered for");
  cli.threads(&a->threads);
  cli.choice("--preset", &a->preset, {"tiny", "ecu", "paper"}, "preset of the checkpoint (default: its metadata)");
  cli.input_file("--map", &a->map_path, "FILE|NAME", "tensor name map (a file, or shipped: drivetok, dinov3-hf, timm-vit)");
  cli.flag("--no-decoder", &a->no_decoder, "leave the decoder's weights out (a tokenizer-only model)");
  const CliOpt stress = cli.number("--stress-outliers", &a->stress_seed, uint64_t{0}, UINT64_MAX,
                                   "first apply the exact outlier transform with this seed (quant/outliers.h)");
  const CliOpt channels = cli.number("--stress-channels", &a->stress_channels, 1, 1 << 20,
                                     "--stress-outliers: scaled channels per LayerNorm -> Linear pair");
  channels.needs(stress);
  const CliOpt smooth = cli.number("--smooth", &a->smooth, 0.0, 1.0,
                                   "int8: SmoothQuant, activation outliers moved into the weights with strength alpha (off unless given)");
  cli.positional("checkpoint", &a->in, "the safetensors checkpoint").required();
  cli.out(&a->out, "MODEL.dtm", "the model file to write").required();
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  a->stress = stress.given();
  a->smoothing = smooth.given();
  for (const std::string& t : a->override_texts) {
    PrecisionOverride o;
    const Status s = parse_override(t, &o);
    if (!s.ok()) {
      std::fprintf(stderr, "dt-quant: --override: %s\n", s.message);
      return kExitUsage;
    }
    a->overrides.push_back(o);
  }
  parse_precision(a->precision, &a->base);
  if (a->precision == "int8" && a->rig_path.empty()) return cli.no_rig();  // calibration renders for a rig
  parse_calib_method(a->method_name, &a->method);
  return kCliContinue;
}

// The checkpoint's tensors in fp32 (without the decoder's with --no-decoder).
Status fp32_tensors(const Args& a, ModelConfig* cfg, std::vector<ModelTensor>* tensors) {
  SafetensorsFile st;
  DTRT_RETURN_IF_ERROR(st.open(a.in));
  DTRT_RETURN_IF_ERROR(config_for_checkpoint(st, a.preset, cfg));
  NameMap names;  // empty: every name as it is
  if (!a.map_path.empty()) DTRT_RETURN_IF_ERROR(load_name_map(a.map_path, &names));
  ConvertReport report;
  DTRT_RETURN_IF_ERROR(convert_fp32(st, *cfg, names, tensors, &report));
  for (const std::string& n : report.ignored) std::fprintf(stderr, "dt-quant: note: ignoring unused tensor '%s'\n", n.c_str());
  if (a.no_decoder) {
    std::set<std::string> dec;
    for (const NamedTensor& d : list_decoder_weights(*cfg)) dec.insert(d.name);
    std::vector<ModelTensor> kept;
    for (ModelTensor& t : *tensors)
      if (!dec.count(t.name)) kept.push_back(std::move(t));
    tensors->swap(kept);
  }
  return Status::Ok();
}

// int8: per-layer input statistics from the fp32 model over the calibration frames.
// With --smooth: calibrates, migrates the outliers into the int8 weights (tensors change),
// and calibrates the migrated model.
Status calibration_stats(const Args& a, const ModelConfig& cfg, const std::map<std::string, DType>& plan,
                         std::vector<ModelTensor>* tensors, std::map<std::string, LayerStats>* stats,
                         uint32_t* frames_used) {
  if (a.rig_path.empty())  // an --override to int8 of a bf16 or fp32 model
    return make_status(StatusCode::kInvalidArgument, "int8 calibration needs --rig FILE.json (no installed rigs were found)");
  Rig rig;
  DTRT_RETURN_IF_ERROR(load_rig_file(a.rig_path, &rig));
  DTRT_RETURN_IF_ERROR(check_rig_for_model(rig, cfg));
  std::vector<std::vector<float>> frames;
  if (!a.calib_files.empty()) DTRT_RETURN_IF_ERROR(load_frames(a.calib_files, cfg, &frames));
  else DTRT_RETURN_IF_ERROR(synthetic_frames(rig, cfg, a.calib_seed, a.calib_n, &frames));
  ThreadPool pool(a.threads);
  auto run_calibration = [&]() {
    HostModel fp32;
    DTRT_RETURN_IF_ERROR(model_from_tensors(cfg, *tensors, &fp32));
    auto progress = [](int done, int total) {
      const int n = total / 2, pass = done > n ? 2 : 1;
      std::fprintf(stderr, "dt-quant: calibration pass %d/2 (%s), frame %d/%d\n", pass,
                   pass == 1 ? "ranges" : "histograms", done - (pass - 1) * n, n);
    };
    stats->clear();
    return calibrate(fp32.file, rig, frames, pool.parallel(), stats, progress);
  };
  DTRT_RETURN_IF_ERROR(run_calibration());
  if (a.smoothing) {  // migrate, then calibrate the migrated model
    int done = 0;
    DTRT_RETURN_IF_ERROR(smooth_outliers(tensors, plan, *stats, a.smooth, &done));
    DTRT_RETURN_IF_ERROR(run_calibration());
    std::printf("dt-quant: smoothed %d LayerNorm -> int8 Linear pairs (alpha %.2f)\n", done, a.smooth);
  }
  *frames_used = static_cast<uint32_t>(frames.size());
  uint64_t skipped = 0;  // the policy of docs/reliability.md "Non-finite numbers": skipped and counted
  size_t layers = 0;
  const char* example = nullptr;
  for (const auto& kv : *stats)
    if (kv.second.non_finite) {
      skipped += kv.second.non_finite, ++layers;
      if (!example) example = kv.first.c_str();
    }
  if (skipped)
    std::fprintf(stderr, "dt-quant: warning: calibration skipped %llu non-finite (NaN/Inf) activation values at the "
                 "inputs of %zu layers (e.g. '%s'): the checkpoint's weights overflow\n",
                 static_cast<unsigned long long>(skipped), layers, example);
  std::printf("dt-quant: calibrated %zu layer inputs on %u frame(s), method %s\n", stats->size(), *frames_used,
              a.method_name.c_str());
  return Status::Ok();
}

// What dt-quant writes, the runtime loads: the tensors go through the same parse, bind and
// finiteness checks first (an overflowing checkpoint used to give int8 scales of 0, a
// model file the runtime then refused).
Status check_model_to_write(const ModelConfig& cfg, const std::vector<ModelTensor>& tensors) {
  HostModel m;
  Status s = model_from_tensors(cfg, tensors, &m);
  if (s.ok()) s = verify_model_weights(m.file);
  if (s.ok()) s = check_finite_weights(m.file, "to write");
  if (s.ok()) return s;
  const size_t code_name = std::strlen(status_code_name(s.code)) + 2;  // "bad model file: "
  return make_status(s.code, "the model would not load, nothing written: %s",
                     std::strlen(s.message) > code_name ? s.message + code_name : s.message);
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  if (const int rc = parse_args(argc, argv, &a); rc != kCliContinue) return rc;
  ModelConfig cfg;
  std::vector<ModelTensor> tensors;
  Status s = fp32_tensors(a, &cfg, &tensors);
  if (!s.ok()) return fail(s);
  if (a.stress) {
    StressReport rep;
    if (!(s = stress_outliers(&tensors, a.stress_seed, a.stress_channels, &rep)).ok()) return fail(s);
    std::printf("dt-quant: outlier stress (seed %llu): %d channels of %d LayerNorm -> Linear pairs scaled by %.1f..%.1f\n",
                static_cast<unsigned long long>(a.stress_seed), rep.channels, rep.pairs, rep.min_factor,
                rep.max_factor);
  }
  const std::map<std::string, DType> plan = precision_plan(cfg, a.base, a.overrides);
  bool need_calib = false;
  for (const auto& kv : plan) need_calib = need_calib || kv.second == DType::kI8;
  for (const PrecisionOverride& o : a.overrides) {
    bool any = false;
    for (const auto& kv : plan) any = any || fnmatch_any(o.glob, kv.first);
    if (!any) std::fprintf(stderr, "dt-quant: warning: --override '%s' matches no Linear weight\n", o.glob.c_str());
  }
  std::map<std::string, LayerStats> stats;
  uint32_t frames_used = 0;
  if (need_calib && !(s = calibration_stats(a, cfg, plan, &tensors, &stats, &frames_used)).ok()) return fail(s);
  std::vector<ModelTensor> quantised;
  QuantSummary sum;
  if (!(s = quantize_tensors(tensors, plan, stats, a.method, a.percentile, frames_used, &quantised, &sum)).ok())
    return fail(s);
  if (!(s = check_model_to_write(cfg, quantised)).ok()) return fail(s);
  if (!(s = write_model_file(a.out, cfg, quantised)).ok()) return fail(s);
  std::printf("dt-quant: wrote %s (%s preset, %s: %d int8 + %d bf16 + %d fp32 tensors, %.2f MB of weights)\n",
              a.out.c_str(), cfg.preset, a.precision.c_str(), sum.n_int8, sum.n_bf16, sum.n_f32,
              static_cast<double>(sum.weight_bytes) / 1e6);
  return kExitOk;
}
