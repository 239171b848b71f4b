#include "quant/quantize.h"

#include <fnmatch.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>

#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "host/safetensors.h"
#include "runtime/graph/decoder_weights.h"
#include "runtime/graph/pipeline.h"
#include "runtime/graph/weights.h"
#include "runtime/kernels/ref/gemm.h"

namespace dtrt {

bool parse_precision(const std::string& s, DType* out) {
  if (s == "fp32" || s == "f32") *out = DType::kF32;
  else if (s == "bf16") *out = DType::kBF16;
  else if (s == "int8" || s == "i8") *out = DType::kI8;
  else return false;
  return true;
}

const char* precision_name(DType t) {
  const WeightFormat* f = weight_format(t);
  return f ? f->name : "?";
}

Status parse_override(const std::string& arg, PrecisionOverride* out) {
  const size_t eq = arg.rfind('=');
  if (eq == std::string::npos || eq == 0 || !parse_precision(arg.substr(eq + 1), &out->dtype))
    return make_status(StatusCode::kInvalidArgument, "--override '%s': want NAME_GLOB=fp32|bf16|int8", arg.c_str());
  out->glob = arg.substr(0, eq);
  return Status::Ok();
}

namespace {
bool glob_match(const std::string& glob, const std::string& name) {
  if (fnmatch(glob.c_str(), name.c_str(), 0) == 0) return true;
  const std::string suffix = ".weight";
  if (name.size() > suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0)
    return fnmatch(glob.c_str(), name.substr(0, name.size() - suffix.size()).c_str(), 0) == 0;
  return false;
}
}  // namespace
bool fnmatch_any(const std::string& glob, const std::string& name) { return glob_match(glob, name); }
namespace {
struct NameList {
  std::vector<std::string> names;
};
void collect_name(void* ctx, const char* name, int64_t, int64_t) { static_cast<NameList*>(ctx)->names.push_back(name); }
}  // namespace

std::map<std::string, DType> precision_plan(const ModelConfig& cfg, DType base,
                                            const std::vector<PrecisionOverride>& overrides) {
  NameList list;
  list_linear_weights(cfg, &collect_name, &list);
  list_decoder_linear_weights(cfg, &collect_name, &list);
  std::map<std::string, DType> plan;
  for (const std::string& n : list.names) {
    DType d = base;
    if (n == "bev_embedding.weight") {  // a table, not a Linear: bf16 at most (docs/quantization.md)
      d = base == DType::kF32 ? DType::kF32 : DType::kBF16;
      for (const PrecisionOverride& o : overrides)
        if (glob_match(o.glob, n) && o.dtype != DType::kI8) d = o.dtype;
      plan[n] = d;
      continue;
    }
    if (base == DType::kI8 &&
        (n.find("sampling_offsets") != std::string::npos || n.find("attention_weights") != std::string::npos))
      d = DType::kBF16;
    for (const PrecisionOverride& o : overrides)
      if (glob_match(o.glob, n)) d = o.dtype;
    plan[n] = d;
  }
  return plan;
}

bool parse_calib_method(const std::string& s, CalibMethod* out) {
  if (s == "minmax") *out = CalibMethod::kMinMax;
  else if (s == "percentile") *out = CalibMethod::kPercentile;
  else if (s == "mse") *out = CalibMethod::kMse;
  else return false;
  return true;
}

namespace {

struct Collector {
  std::mutex mu;
  std::map<std::string, LayerStats>* stats;
  bool histogram = false;  // pass 2
};

void observe(void* ctx, const char* name, const float* x, int64_t rows, int64_t cols, int64_t ld) {
  Collector* c = static_cast<Collector*>(ctx);
  if (name == nullptr || x == nullptr) return;  // x null: an int8 conv that makes no input rows
  if (!c->histogram) {
    std::vector<double> col(static_cast<size_t>(cols), 0.0);
    uint64_t non_finite = 0;
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t k = 0; k < cols; ++k) {
        const float v = x[r * ld + k];
        if (!std::isfinite(v)) {
          ++non_finite;
          continue;
        }
        col[k] = std::max(col[k], static_cast<double>(std::fabs(v)));
      }
    std::lock_guard<std::mutex> lock(c->mu);
    LayerStats& s = (*c->stats)[name];
    s.non_finite += non_finite;
    if (s.col_absmax.size() != col.size()) s.col_absmax.assign(col.size(), 0.0);
    for (size_t k = 0; k < col.size(); ++k) {
      s.col_absmax[k] = std::max(s.col_absmax[k], col[k]);
      s.absmax = std::max(s.absmax, col[k]);
    }
    s.count += static_cast<uint64_t>(rows * cols);
    return;
  }
  std::vector<uint64_t> h(kHistBins, 0);
  double hmax;
  {
    std::lock_guard<std::mutex> lock(c->mu);
    hmax = (*c->stats)[name].hist_max;
  }
  if (!(hmax > 0) || !std::isfinite(hmax)) return;
  const double inv = kHistBins / hmax;
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t k = 0; k < cols; ++k) {
      const float v = x[r * ld + k];
      if (!std::isfinite(v)) continue;  // counted in pass 1
      const double a = std::fabs(static_cast<double>(v)) * inv;
      const int b = a >= kHistBins ? kHistBins - 1 : static_cast<int>(a);
      ++h[static_cast<size_t>(b)];
    }
  std::lock_guard<std::mutex> lock(c->mu);
  LayerStats& s = (*c->stats)[name];
  if (s.hist.empty()) s.hist.assign(kHistBins, 0);
  for (int i = 0; i < kHistBins; ++i) s.hist[i] += h[i];
}

}  // namespace

Status calibrate(const ModelFile& model, const Rig& rig, const std::vector<std::vector<float>>& frames,
                 const Parallel* parallel, std::map<std::string, LayerStats>* stats,
                 const std::function<void(int done, int total)>& progress) {
  if (frames.empty()) return make_status(StatusCode::kInvalidArgument, "calibration needs at least one frame");
  Collector col;
  col.stats = stats;
  PipelineOptions opts;
  opts.parallel = parallel;
  opts.tokenizer.observer = &observe;
  opts.tokenizer.observer_ctx = &col;
  // A model with the decoder's tensors calibrates its Linears too: each frame's scene
  // tokens go through the fp32 decoder and heads (full mode), observed the same way.
  uint32_t decoder_tensors = 0;
  DTRT_RETURN_IF_ERROR(count_decoder_tensors(model, &decoder_tensors));
  if (decoder_tensors > 0) {
    opts.mode = RunMode::kFull;
    opts.decoder.observer = &observe;
    opts.decoder.observer_ctx = &col;
  }
  auto pipe = std::make_unique<Pipeline>();
  DTRT_RETURN_IF_ERROR(pipe->plan(model.config, opts));
  std::vector<uint8_t> arena(pipe->required_arena_bytes());
  const int total = 2 * static_cast<int>(frames.size());
  int done = 0;
  for (int pass = 0; pass < 2; ++pass) {
    col.histogram = pass == 1;
    if (pass == 1)
      for (auto& kv : *stats) kv.second.hist_max = kv.second.absmax > 0 ? kv.second.absmax : 1.0;
    // init runs bev_pos_proj through the observer too: once per pass.
    DTRT_RETURN_IF_ERROR(pipe->init(model, rig, arena.data(), arena.size(), opts));
    for (const std::vector<float>& f : frames) {
      const TensorView in = pipe->input();
      if (static_cast<int64_t>(f.size()) != in.numel())
        return make_status(StatusCode::kShapeMismatch, "calibration frame has %zu values, the model needs %lld",
                           f.size(), static_cast<long long>(in.numel()));
      std::memcpy(in.data, f.data(), in.nbytes());
      DTRT_RETURN_IF_ERROR(pipe->run());
      if (progress) progress(++done, total);
    }
  }
  return Status::Ok();
}

float choose_in_scale(const LayerStats& s, CalibMethod method, double percentile) {
  const double mx = s.absmax > 0 ? s.absmax : 1.0;
  if (method == CalibMethod::kMinMax || s.hist.empty()) return static_cast<float>(mx / 127.0);
  const double bw = s.hist_max / kHistBins;
  uint64_t total = 0;
  for (uint64_t h : s.hist) total += h;
  if (total == 0) return static_cast<float>(mx / 127.0);
  if (method == CalibMethod::kPercentile) {
    const double want = percentile / 100.0 * static_cast<double>(total);
    uint64_t acc = 0;
    for (int i = 0; i < kHistBins; ++i) {
      acc += s.hist[i];
      if (static_cast<double>(acc) >= want) return static_cast<float>(std::max((i + 1) * bw, 1e-8) / 127.0);
    }
    return static_cast<float>(mx / 127.0);
  }
  // MSE: the clip c (a bin edge) minimising Σ count · E[(x − Q_c(x))²], with rounding noise
  // (c/127)²/12 inside the range and (|x| − c)² outside, |x| at the bin centre.
  double best_c = mx, best_e = -1;
  for (int ci = kHistBins / 16; ci <= kHistBins; ++ci) {
    const double c = ci * bw, step = c / 127.0, noise = step * step / 12.0;
    double e = 0;
    for (int i = 0; i < kHistBins; ++i) {
      if (s.hist[i] == 0) continue;
      const double v = (i + 0.5) * bw;
      e += static_cast<double>(s.hist[i]) * (v <= c ? noise : (v - c) * (v - c));
    }
    if (best_e < 0 || e < best_e) best_e = e, best_c = c;
  }
  return static_cast<float>(std::max(best_c, 1e-8) / 127.0);
}

Status quantize_tensors(const std::vector<ModelTensor>& fp32, const std::map<std::string, DType>& plan,
                        const std::map<std::string, LayerStats>& stats, CalibMethod method, double percentile,
                        uint32_t calib_frames, std::vector<ModelTensor>* out, QuantSummary* summary) {
  out->clear();
  *summary = QuantSummary();
  std::vector<QuantRecord> records;
  for (const ModelTensor& t : fp32) {
    auto it = plan.find(t.name);
    const DType d = it == plan.end() ? DType::kF32 : it->second;
    if (t.dtype != DType::kF32)
      return make_status(StatusCode::kInvalidArgument, "tensor '%s' is not fp32 before quantisation", t.name.c_str());
    ModelTensor q;
    q.name = t.name;
    q.shape = t.shape;
    q.dtype = d;
    const float* src = reinterpret_cast<const float*>(t.data.data());
    const int64_t numel = static_cast<int64_t>(t.data.size() / 4);
    const int64_t rows = t.shape.empty() ? 1 : t.shape[0], cols = rows ? numel / rows : 0;
    if (d == DType::kF32) {
      q.data = t.data;
      ++summary->n_f32;
    } else if (d == DType::kBF16) {
      q.data.resize(static_cast<size_t>(numel) * 2);
      uint16_t* dst = reinterpret_cast<uint16_t*>(q.data.data());
      for (int64_t i = 0; i < numel; ++i) dst[i] = f32_to_bf16(src[i]);
      ++summary->n_bf16;
    } else {
      auto st = stats.find(t.name);
      if (st == stats.end() || st->second.count == 0)
        return make_status(StatusCode::kInvalidArgument, "int8 layer '%s' has no calibration statistics",
                           t.name.c_str());
      q.data.resize(static_cast<size_t>(numel));
      q.scales.resize(static_cast<size_t>(rows));
      ref::quantize_weight_s8(src, rows, cols, reinterpret_cast<int8_t*>(q.data.data()), q.scales.data());
      QuantRecord r;
      std::memset(&r, 0, sizeof r);
      if (t.name.size() >= sizeof r.weight)
        return make_status(StatusCode::kInvalidArgument, "weight name '%s' too long for a quant record",
                           t.name.c_str());
      std::memcpy(r.weight, t.name.c_str(), t.name.size());
      r.in_scale = choose_in_scale(st->second, method, percentile);
      r.in_absmax = static_cast<float>(st->second.absmax);
      r.method = static_cast<uint32_t>(method);
      r.calib_frames = calib_frames;
      records.push_back(r);
      ++summary->n_int8;
    }
    summary->weight_bytes += q.data.size() + q.scales.size() * 4;
    out->push_back(std::move(q));
  }
  if (!records.empty()) {
    ModelTensor r;
    r.name = kQuantRecordsTensor;
    r.dtype = DType::kU8;
    r.shape = {static_cast<uint32_t>(records.size() * sizeof(QuantRecord))};
    r.data.resize(records.size() * sizeof(QuantRecord));
    std::memcpy(r.data.data(), records.data(), r.data.size());
    summary->weight_bytes += r.data.size();
    out->push_back(std::move(r));
  }
  return Status::Ok();
}

Status synthetic_frames(const Rig& rig, const ModelConfig& cfg, uint64_t seed0, int n,
                        std::vector<std::vector<float>>* out) {
  out->clear();
  DTRT_RETURN_IF_ERROR(check_rig_for_model(rig, cfg));  // the frames are sized for the model
  for (int i = 0; i < n; ++i) {
    std::vector<float> f(static_cast<size_t>(cfg.n_cams) * 3 * cfg.img_h * cfg.img_w);
    DTRT_RETURN_IF_ERROR(render_synthetic_frames(rig, cfg.img_h, cfg.img_w, seed0 + static_cast<uint64_t>(i), f.data()));
    out->push_back(std::move(f));
  }
  return Status::Ok();
}

Status load_frames(const std::vector<std::string>& paths, const ModelConfig& cfg,
                   std::vector<std::vector<float>>* out) {
  out->clear();
  const std::vector<int64_t> want = {cfg.n_cams, 3, cfg.img_h, cfg.img_w};
  for (const std::string& p : paths) {
    SafetensorsFile st;
    DTRT_RETURN_IF_ERROR(st.open(p));
    const SafeTensor* im = st.find("images");
    if (im == nullptr || im->dtype != DType::kF32 || im->shape != want)
      return make_status(StatusCode::kShapeMismatch, "%s: needs f32 'images' [%u, 3, %u, %u]", p.c_str(), cfg.n_cams,
                         cfg.img_h, cfg.img_w);
    std::vector<float> f(static_cast<size_t>(im->numel()));
    std::memcpy(f.data(), im->data, f.size() * 4);
    for (size_t i = 0; i < f.size(); ++i)  // an input frame is data, not an activation: refused, not skipped
      if (!std::isfinite(f[i]))
        return make_status(StatusCode::kInvalidArgument, "%s: 'images' holds NaN or Inf (element %zu)", p.c_str(), i);
    out->push_back(std::move(f));
  }
  return Status::Ok();
}

}  // namespace dtrt
