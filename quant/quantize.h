// Post-training quantisation of a converted model (docs/quantization.md): which precision
// each Linear gets, activation calibration on frames run through the fp32 model, and the
// int8 / bf16 tensors and "quant.records" written into the .dtm.
//
//   precision_plan(cfg, "int8", overrides)  → every tokenizer Linear weight → f32/bf16/int8
//   calibrate(fp32 model, rig, frames, …)   → per-Linear input statistics (|x| histograms)
//   quantize_tensors(fp32 tensors, plan, stats, method) → the tensors to write
#pragma once
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "host/model_writer.h"
#include "runtime/core/parallel.h"
#include "runtime/geometry/rig.h"
#include "runtime/kernels/quant_types.h"

namespace dtrt {

bool parse_precision(const std::string& s, DType* out);  // "fp32"/"f32", "bf16", "int8"/"i8"
const char* precision_name(DType t);

// NAME_GLOB=PRECISION; the glob (fnmatch) is tried on the weight name and on it without
// ".weight" (so "*.sampling_offsets=int8" works).
struct PrecisionOverride {
  std::string glob;
  DType dtype;
};
Status parse_override(const std::string& arg, PrecisionOverride* out);
bool fnmatch_any(const std::string& glob, const std::string& weight_name);  // the override rule

// Default rule: every Linear/conv of the tokenizer, the decoder and the heads gets `base`,
// except that with base int8 the layers that move sampling locations or weight them
// (sampling_offsets, attention_weights) get bf16; then the overrides, in order (the last
// match wins). Every non-Linear tensor (norms, embeddings, depthwise convs, the ray and
// FiLM MLPs that run once at init) stays fp32.
std::map<std::string, DType> precision_plan(const ModelConfig& cfg, DType base,
                                            const std::vector<PrecisionOverride>& overrides);

// Input statistics of one Linear over the calibration frames.
struct LayerStats {
  double absmax = 0;
  uint64_t count = 0;
  std::vector<uint64_t> hist;  // |x| histogram over [0, hist_max), kHistBins bins
  double hist_max = 0;
  std::vector<double> col_absmax;  // max |x| of each input column (quant/outliers.h)
  uint64_t non_finite = 0;         // NaN / Inf inputs seen (pass 1), left out of every statistic
};
constexpr int kHistBins = 2048;

// Runs the fp32 model over `frames` ([n_cams][3][H][W] each) twice: first for each layer's
// max |x|, then for |x| histograms on [0, max]. With a pool the tokenizer runs
// multi-threaded. A model with the decoder's tensors also runs the decoder and heads (full
// mode) on each frame's scene tokens, so their Linears get statistics too. `progress`
// (optional) is called after every frame with the frames done of 2·frames.size().
// Non-finite activations are skipped and counted (LayerStats::non_finite): a NaN cast to a
// histogram bin used to index out of bounds (docs/reliability.md "Non-finite numbers").
Status calibrate(const ModelFile& fp32_model, const Rig& rig, const std::vector<std::vector<float>>& frames,
                 const Parallel* parallel, std::map<std::string, LayerStats>* stats,
                 const std::function<void(int done, int total)>& progress = nullptr);

// The activation scale for an int8 input from its statistics.
float choose_in_scale(const LayerStats& s, CalibMethod method, double percentile);
bool parse_calib_method(const std::string& s, CalibMethod* out);  // minmax, percentile, mse

struct QuantSummary {
  int n_f32 = 0, n_bf16 = 0, n_int8 = 0;
  size_t weight_bytes = 0;
};

// fp32 tensors (convert_fp32 order) → the model's tensors in their planned precisions,
// plus "quant.records" when any layer is int8. Every int8 layer needs stats.
Status quantize_tensors(const std::vector<ModelTensor>& fp32, const std::map<std::string, DType>& plan,
                        const std::map<std::string, LayerStats>& stats, CalibMethod method, double percentile,
                        uint32_t calib_frames, std::vector<ModelTensor>* out, QuantSummary* summary);

// Synthetic calibration / test frames: render_synthetic_frames with seeds seed0, seed0+1, …
Status synthetic_frames(const Rig& rig, const ModelConfig& cfg, uint64_t seed0, int n,
                        std::vector<std::vector<float>>* out);
// Frames from files: safetensors holding `images` [n_cams, 3, H, W] f32 (dt-init --inputs).
Status load_frames(const std::vector<std::string>& paths, const ModelConfig& cfg,
                   std::vector<std::vector<float>>* out);

}  // namespace dtrt
