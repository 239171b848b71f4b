// Quantisation formats and tools (runtime/kernels/quant_types.h, quant/quantize.h): the
// scalar conversions, the int8 weight rule, calibration scale choices, the precision plan
// and its overrides, and model files: an int8 / bf16 tiny model binds and runs, its scene
// tokens stay close to fp32, and a bad quant record is a clear error.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "quant/outliers.h"
#include "quant/quantize.h"
#include "runtime/kernels/dispatch.h"
#include "host/seeded_init.h"
#include "runtime/kernels/ref/gemm.h"
#include "host/host_runtime.h"

namespace dtrt {
namespace {

TEST(QuantFormats, Bf16RoundsToNearestEven) {
  EXPECT_EQ(f32_to_bf16(1.0f), 0x3f80);
  float f;
  uint32_t u = 0x3f808000;  // exactly halfway between 0x3f80 and 0x3f81: to even
  std::memcpy(&f, &u, 4);
  EXPECT_EQ(f32_to_bf16(f), 0x3f80);
  u = 0x3f818000;  // halfway, odd below: up
  std::memcpy(&f, &u, 4);
  EXPECT_EQ(f32_to_bf16(f), 0x3f82);
  u = 0x3f808001;
  std::memcpy(&f, &u, 4);
  EXPECT_EQ(f32_to_bf16(f), 0x3f81);
  EXPECT_EQ(bf16_to_f32(0xc0a0), -5.0f);
  EXPECT_TRUE(std::isnan(bf16_to_f32(f32_to_bf16(NAN))));
}

TEST(QuantFormats, S8RoundHalfEvenAndClamp) {
  EXPECT_EQ(quantize_s8(2.5f, 1.0f), 2);
  EXPECT_EQ(quantize_s8(3.5f, 1.0f), 4);
  EXPECT_EQ(quantize_s8(-2.5f, 1.0f), -2);
  EXPECT_EQ(quantize_s8(1e9f, 1.0f), 127);
  EXPECT_EQ(quantize_s8(-INFINITY, 1.0f), -127);
  EXPECT_EQ(quantize_s8(NAN, 1.0f), 0);
  EXPECT_EQ(sizeof(QuantRecord), 128u);
  ASSERT_NE(weight_format(DType::kI8), nullptr);
  EXPECT_EQ(weight_format(DType::kI8)->k_group, 4u);
  EXPECT_EQ(weight_format(DType::kI32), nullptr);
}

TEST(QuantFormats, WeightPerChannelErrorBound) {
  SplitMix64 r{1};
  const int64_t N = 5, K = 77;
  std::vector<float> w(N * K);
  for (float& x : w) x = r.uniform(-2, 2);
  w[3] = 0;
  for (int64_t k = 0; k < K; ++k) w[4 * K + k] = 0;  // an all-zero row gets scale 1
  std::vector<int8_t> q(N * K);
  std::vector<float> s(N);
  ref::quantize_weight_s8(w.data(), N, K, q.data(), s.data());
  EXPECT_EQ(s[4], 1.0f);
  for (int64_t n = 0; n < N; ++n) {
    float mx = 0;
    for (int64_t k = 0; k < K; ++k) mx = std::max(mx, std::fabs(w[n * K + k]));
    for (int64_t k = 0; k < K; ++k) {
      ASSERT_LE(std::abs(static_cast<int>(q[n * K + k])), 127);
      ASSERT_LE(std::fabs(q[n * K + k] * s[n] - w[n * K + k]), 0.5f * s[n] * 1.0001f);
    }
    int64_t arg = 0;
    for (int64_t k = 0; k < K; ++k)
      if (std::fabs(w[n * K + k]) > std::fabs(w[n * K + arg])) arg = k;
    if (mx > 0) {
      EXPECT_EQ(std::abs(static_cast<int>(q[n * K + arg])), 127);
    }
  }
}

TEST(QuantCalib, ScaleMethods) {
  LayerStats s;
  s.absmax = 10.0;
  s.count = 1000;
  s.hist_max = 10.0;
  s.hist.assign(kHistBins, 0);
  s.hist[100] = 9990;          // the bulk near 0.5
  s.hist[kHistBins - 1] = 10;  // a few outliers at 10
  EXPECT_FLOAT_EQ(choose_in_scale(s, CalibMethod::kMinMax, 99.99), 10.0f / 127.0f);
  const float p = choose_in_scale(s, CalibMethod::kPercentile, 99.0);
  EXPECT_NEAR(p * 127.0f, 101 * 10.0 / kHistBins, 1e-4);
  const float m = choose_in_scale(s, CalibMethod::kMse, 99.99);
  EXPECT_LT(m, 10.0f / 127.0f);  // clips the outliers
  EXPECT_GT(m * 127.0f, 0.5f);   // keeps the bulk
}

// The percentile rule at its boundary: the first bin whose cumulative count reaches the
// wanted share (>=), not the first that exceeds it.
TEST(QuantCalib, PercentileTakesTheBinThatReachesTheShare) {
  LayerStats s;
  s.absmax = 10.0;
  s.count = 100;
  s.hist_max = 10.0;
  s.hist.assign(kHistBins, 0);
  s.hist[200] = 99;            // 99 % of the values in bin 200
  s.hist[kHistBins - 1] = 1;   // the last 1 % at the top
  const float p = choose_in_scale(s, CalibMethod::kPercentile, 99.0);
  EXPECT_NEAR(p * 127.0f, 201 * 10.0 / kHistBins, 1e-4) << "bin 200 holds exactly 99 %: its upper edge";
}

TEST(QuantPlan, DefaultsAndOverrides) {
  ModelConfig cfg;
  ASSERT_TRUE(preset_config("tiny", &cfg));
  auto plan = precision_plan(cfg, DType::kI8, {});
  const std::string so = "encoder.layers.0.attentions.1.deformable_attention.sampling_offsets.weight";
  const std::string aw = "encoder.layers.0.attentions.0.attention_weights.weight";
  EXPECT_EQ(plan.at(so), DType::kBF16);
  EXPECT_EQ(plan.at(aw), DType::kBF16);
  EXPECT_EQ(plan.at("img_backbone.blocks.0.attn.qkv.weight"), DType::kI8);
  EXPECT_EQ(plan.at("bev_embedding.weight"), DType::kBF16);
  EXPECT_EQ(plan.count("img_backbone.blocks.0.norm1.weight"), 0u);  // not a Linear
  PrecisionOverride o1, o2, o3;
  ASSERT_TRUE(parse_override("*.sampling_offsets=int8", &o1).ok());
  ASSERT_TRUE(parse_override("img_backbone.blocks.0.*=fp32", &o2).ok());
  ASSERT_TRUE(parse_override("bev_embedding=int8", &o3).ok());  // not allowed for the table
  plan = precision_plan(cfg, DType::kI8, {o1, o2, o3});
  EXPECT_EQ(plan.at(so), DType::kI8);
  EXPECT_EQ(plan.at("img_backbone.blocks.0.mlp.fc1.weight"), DType::kF32);
  EXPECT_EQ(plan.at("img_backbone.blocks.1.mlp.fc1.weight"), DType::kI8);
  EXPECT_EQ(plan.at("bev_embedding.weight"), DType::kBF16);
  PrecisionOverride bad;
  EXPECT_FALSE(parse_override("x=int4", &bad).ok());
  EXPECT_FALSE(parse_override("=int8", &bad).ok());
}

// tiny, seeded: quantise, write, parse, run; compare with fp32.
struct TinyModel {
  ModelConfig cfg;
  std::vector<ModelTensor> f32;
  Rig rig;
  std::vector<float> frame;
  TinyModel() {
    preset_config("tiny", &cfg);
    load_rig_file("firmware/rigs/nuscenes6.json", &rig);
    for (const NamedTensor& t : make_seeded_weights(cfg, 4)) f32.push_back(to_model_tensor(t));
    frame.resize(static_cast<size_t>(cfg.n_cams) * 3 * cfg.img_h * cfg.img_w);
    render_synthetic_frames(rig, cfg.img_h, cfg.img_w, 21, frame.data());
  }
};

struct Loaded {
  AlignedBytes al;
  ModelFile mf;
  Status load(const ModelConfig& cfg, const std::vector<ModelTensor>& t) {
    std::vector<uint8_t> bytes;
    DTRT_RETURN_IF_ERROR(serialize_model(cfg, t, &bytes));
    al.storage.assign(bytes.size() + 64, 0);
    al.data = al.storage.data() + (64 - reinterpret_cast<uintptr_t>(al.storage.data()) % 64) % 64;
    std::memcpy(al.data, bytes.data(), bytes.size());
    return parse_model_file(al.data, bytes.size(), &mf);
  }
};

std::vector<float> run(const ModelFile& mf, const TinyModel& t, Status* st) {
  HostPipeline ht;
  *st = make_pipeline(mf, t.rig, PipelineOptions(), &ht);
  if (!st->ok()) return {};
  std::memcpy(ht.pipe->input().data, t.frame.data(), ht.pipe->input().nbytes());
  *st = ht.pipe->run();
  const TensorView v = ht.pipe->scene_tokens();
  return std::vector<float>(v.f32(), v.f32() + v.numel());
}

double cosine(const std::vector<float>& a, const std::vector<float>& b) {
  double ab = 0, aa = 0, bb = 0;
  for (size_t i = 0; i < a.size(); ++i) ab += double(a[i]) * b[i], aa += double(a[i]) * a[i], bb += double(b[i]) * b[i];
  return ab / std::sqrt(aa * bb);
}

// The fp32 tiny model loaded, and its layers' statistics on the model's frame.
Status load_and_calibrate(const TinyModel& t, Loaded* f, std::map<std::string, LayerStats>* stats) {
  DTRT_RETURN_IF_ERROR(f->load(t.cfg, t.f32));
  const std::vector<std::vector<float>> frames = {t.frame};
  return calibrate(f->mf, t.rig, frames, nullptr, stats);
}

TEST(QuantModel, Int8AndBf16RunCloseToFp32) {
  TinyModel t;
  Loaded f;
  std::map<std::string, LayerStats> stats;
  ASSERT_TRUE(load_and_calibrate(t, &f, &stats).ok());
  Status st;
  const std::vector<float> ref = run(f.mf, t, &st);
  ASSERT_TRUE(st.ok()) << st.message;
  for (DType d : {DType::kBF16, DType::kI8}) {
    std::vector<ModelTensor> q;
    QuantSummary sum;
    ASSERT_TRUE(quantize_tensors(t.f32, precision_plan(t.cfg, d, {}), stats, CalibMethod::kMse, 99.99, 1, &q, &sum).ok());
    EXPECT_EQ(sum.n_int8 > 0, d == DType::kI8);
    Loaded l;
    ASSERT_TRUE(l.load(t.cfg, q).ok());
    const std::vector<float> out = run(l.mf, t, &st);
    ASSERT_TRUE(st.ok()) << st.message;
    const double c = cosine(ref, out);
    EXPECT_GT(c, d == DType::kBF16 ? 0.9999 : 0.999) << precision_name(d);
    EXPECT_LT(c, 1.0 - 1e-9) << "quantisation should change something";
  }
}

// The DINOv3 encoder (RoPE, LayerScale, CLS/register tokens) and the rest of the tokenizer on
// every kernel set this build and CPU run, in fp32, bf16 and int8: each agrees with the
// scalar set's result for the same model (fp32 within the golden tolerance; the quantised
// models, whose int8 kernels are exact but whose fp32 parts round differently, by cosine).
TEST(QuantModel, EveryKernelSetAgreesWithScalarInEveryPrecision) {
  TinyModel t;
  Loaded f;
  std::map<std::string, LayerStats> stats;
  ASSERT_TRUE(load_and_calibrate(t, &f, &stats).ok());
  const kern::KernelSet* sets[4];
  const int n_sets = kern::available_kernels(sets, 4);
  std::vector<float> fp32;  // the scalar set's fp32 tokens
  for (DType d : {DType::kF32, DType::kBF16, DType::kI8}) {
    std::vector<ModelTensor> q;
    QuantSummary sum;
    ASSERT_TRUE(quantize_tensors(t.f32, precision_plan(t.cfg, d, {}), stats, CalibMethod::kMse, 99.99, 1, &q, &sum).ok());
    Loaded l;
    ASSERT_TRUE(l.load(t.cfg, q).ok());
    std::vector<float> scalar;
    for (int i = 0; i < n_sets; ++i) {
      const std::string name = sets[i]->name;
      PipelineOptions opts;
      opts.kernels = name == "scalar" ? "scalar" : name.c_str() + name.find('-') + 1;  // "x86-avx2" -> "avx2"
      HostPipeline ht;
      ASSERT_TRUE(make_pipeline(l.mf, t.rig, opts, &ht).ok()) << name;
      std::memcpy(ht.pipe->input().data, t.frame.data(), ht.pipe->input().nbytes());
      ASSERT_TRUE(ht.pipe->run().ok());
      const TensorView v = ht.pipe->scene_tokens();
      const std::vector<float> out(v.f32(), v.f32() + v.numel());
      if (i == 0) {
        ASSERT_STREQ(sets[0]->name, "scalar");
        scalar = out;
        continue;
      }
      double err = 0, big = 0;
      for (size_t k = 0; k < out.size(); ++k)
        err = std::max(err, std::fabs(double(out[k]) - scalar[k])), big = std::max(big, std::fabs(double(scalar[k])));
      if (d == DType::kF32) {
        EXPECT_LE(err, 1e-4 * big + 1e-5) << name;
        fp32 = scalar;
      } else {
        // The kernel set's own difference must stay below what quantising costs (about a third
        // of it on AVX-512, whose bf16 dot products round the activations to bf16 as well and
        // whose float parts move a few int8 activations by one step).
        const double set_noise = 1.0 - cosine(scalar, out), quant_noise = 1.0 - cosine(fp32, scalar);
        EXPECT_LT(set_noise, 0.5 * quant_noise) << name << " " << precision_name(d) << ": " << set_noise << " vs "
                                                 << quant_noise;
      }
    }
  }
  kern::select_kernels("auto");
}

// Full mode in int8 on every kernel set against the scalar set: the decoder's blocks and the
// heads too (x86-avx512 packs the decoder blocks' int8 weights once per frame, runtime/graph/
// linear.h S8Prepack; the scalar set reads the file's rows). As above, a set's own difference
// must stay well below what quantising costs, per decoder output: the scene and view tokens
// (the decoder blocks) and the occupancy. (Not the RGB head: there x86-avx512's difference,
// 1 − cos = 6.1e-4, is above half of the quantisation's, 5.1e-4, with or without the packing;
// docs/testing.md.)
TEST(QuantModel, FullModeInt8EveryKernelSetAgreesWithScalar) {
  TinyModel t;
  Loaded f;
  std::map<std::string, LayerStats> stats;
  ASSERT_TRUE(load_and_calibrate(t, &f, &stats).ok());
  std::vector<ModelTensor> q;
  QuantSummary sum;
  ASSERT_TRUE(quantize_tensors(t.f32, precision_plan(t.cfg, DType::kI8, {}), stats, CalibMethod::kMse, 99.99, 1, &q,
                               &sum).ok());
  Loaded l;
  ASSERT_TRUE(l.load(t.cfg, q).ok());
  const int outs[] = {Decoder::kOutScene, Decoder::kOutView, Decoder::kOutOccupancy};
  auto run_full = [&](const ModelFile& mf, const char* kernels) {
    PipelineOptions opts;
    opts.mode = RunMode::kFull;
    opts.kernels = kernels;
    HostPipeline ht;
    std::vector<std::vector<float>> got;
    EXPECT_TRUE(make_pipeline(mf, t.rig, opts, &ht).ok()) << kernels;
    if (!ht.pipe) return got;
    std::memcpy(ht.pipe->input().data, t.frame.data(), ht.pipe->input().nbytes());
    EXPECT_TRUE(ht.pipe->run().ok()) << kernels;
    for (int o : outs) {
      const TensorView v = ht.pipe->decoder().output(o);
      got.emplace_back(v.f32(), v.f32() + v.numel());
    }
    return got;
  };
  const std::vector<std::vector<float>> fp32 = run_full(f.mf, "scalar"), scalar = run_full(l.mf, "scalar");
  ASSERT_EQ(fp32.size(), 3u);
  ASSERT_EQ(scalar.size(), 3u);
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int n_sets = kern::available_kernels(sets, kern::kMaxKernelSets);
  for (int i = 0; i < n_sets; ++i) {
    const std::string name = sets[i]->name;
    if (name == "scalar") continue;
    const std::vector<std::vector<float>> got = run_full(l.mf, name.c_str() + name.find('-') + 1);
    ASSERT_EQ(got.size(), 3u) << name;
    for (size_t o = 0; o < got.size(); ++o) {
      const double set_noise = 1.0 - cosine(scalar[o], got[o]), quant_noise = 1.0 - cosine(fp32[o], scalar[o]);
      EXPECT_LT(set_noise, 0.5 * quant_noise) << name << " " << Decoder::output_name(outs[o]) << ": " << set_noise
                                               << " vs " << quant_noise;
    }
  }
  kern::select_kernels("auto");
}

TEST(QuantModel, BadRecordsAreClearErrors) {
  TinyModel t;
  std::map<std::string, LayerStats> stats;
  for (const auto& kv : precision_plan(t.cfg, DType::kI8, {})) stats[kv.first].absmax = 3, stats[kv.first].count = 1;
  std::vector<ModelTensor> q;
  QuantSummary sum;
  ASSERT_TRUE(quantize_tensors(t.f32, precision_plan(t.cfg, DType::kI8, {}), stats, CalibMethod::kMinMax, 99, 1, &q, &sum).ok());
  // Drop the records: every int8 layer lacks its input scale.
  std::vector<ModelTensor> no_rec;
  for (const ModelTensor& m : q)
    if (m.name != kQuantRecordsTensor) no_rec.push_back(m);
  Loaded l;
  ASSERT_TRUE(l.load(t.cfg, no_rec).ok());
  TokenizerWeights* w = new TokenizerWeights;
  Status st = bind_from_model(l.mf, w);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::strstr(st.message, "no input scale"), nullptr) << st.message;
  // A negative weight scale.
  for (ModelTensor& m : q)
    if (!m.scales.empty()) {
      m.scales[0] = -1.0f;
      break;
    }
  Loaded l2;
  ASSERT_TRUE(l2.load(t.cfg, q).ok());
  st = bind_from_model(l2.mf, w);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(std::strstr(st.message, "scale"), nullptr) << st.message;
  delete w;
}


double sqnr_db(const std::vector<float>& ref, const std::vector<float>& out) {
  double ss = 0, ee = 0;
  for (size_t i = 0; i < ref.size(); ++i) ss += double(ref[i]) * ref[i], ee += (double(ref[i]) - out[i]) * (ref[i] - out[i]);
  return 10.0 * std::log10(ss / ee);
}

// int8 tokens of `tensors` (calibrated on the test frame), optionally SmoothQuant-migrated.
std::vector<float> int8_tokens(const TinyModel& t, std::vector<ModelTensor> tensors, double smooth, Status* st) {
  const auto plan = precision_plan(t.cfg, DType::kI8, {});
  std::vector<std::vector<float>> frames = {t.frame};
  std::map<std::string, LayerStats> stats;
  for (int pass = 0; pass < (smooth >= 0 ? 2 : 1); ++pass) {
    Loaded f;
    if (!(*st = f.load(t.cfg, tensors)).ok()) return {};
    stats.clear();
    if (!(*st = calibrate(f.mf, t.rig, frames, nullptr, &stats)).ok()) return {};
    int done = 0;
    if (pass == 0 && smooth >= 0 && !(*st = smooth_outliers(&tensors, plan, stats, smooth, &done)).ok()) return {};
  }
  std::vector<ModelTensor> q;
  QuantSummary sum;
  if (!(*st = quantize_tensors(tensors, plan, stats, CalibMethod::kMse, 99.99, 1, &q, &sum)).ok()) return {};
  Loaded l;
  if (!(*st = l.load(t.cfg, q)).ok()) return {};
  return run(l.mf, t, st);
}

// The outlier stress is an exact transform in fp32, breaks per-tensor int8 inputs, and the
// SmoothQuant migration brings int8 back (quant/outliers.h).
TEST(QuantOutliers, StressIsExactHurtsInt8AndSmoothingFixesIt) {
  TinyModel t;
  std::vector<ModelTensor> stressed = t.f32;
  StressReport rep;
  ASSERT_TRUE(stress_outliers(&stressed, 1, 4, &rep).ok());
  EXPECT_EQ(rep.pairs, 2 * t.cfg.vit_depth + 2 * t.cfg.dec_blocks) << "norm1 -> qkv and norm2 -> fc1 of every block";
  EXPECT_GE(rep.min_factor, 20.0);
  EXPECT_LE(rep.max_factor, 100.0);
  Loaded a, b;
  ASSERT_TRUE(a.load(t.cfg, t.f32).ok());
  ASSERT_TRUE(b.load(t.cfg, stressed).ok());
  Status st;
  const std::vector<float> ref = run(a.mf, t, &st), same = run(b.mf, t, &st);
  ASSERT_TRUE(st.ok()) << st.message;
  float mx = 0, err = 0;
  for (size_t i = 0; i < ref.size(); ++i) mx = std::max(mx, std::fabs(ref[i])), err = std::max(err, std::fabs(ref[i] - same[i]));
  EXPECT_LE(err, 1e-4f * mx + 1e-5f) << "fp32 outputs unchanged by the stress";

  const double plain = sqnr_db(ref, int8_tokens(t, t.f32, -1, &st));
  ASSERT_TRUE(st.ok()) << st.message;
  const double hurt = sqnr_db(ref, int8_tokens(t, stressed, -1, &st));
  const double fixed = sqnr_db(ref, int8_tokens(t, stressed, 0.5, &st));
  ASSERT_TRUE(st.ok()) << st.message;
  std::printf("int8 scene-token SQNR: %.1f dB, stressed %.1f dB, stressed + smoothing %.1f dB\n", plain, hurt, fixed);
  EXPECT_LT(hurt, plain - 6.0) << "the per-tensor input scale suffers from outlier channels";
  EXPECT_GT(fixed, plain - 3.0) << "smoothing moves the outliers into the per-channel weight scales";
  StressReport none;
  std::vector<ModelTensor> empty;
  EXPECT_FALSE(stress_outliers(&empty, 1, 4, &none).ok());
}

}  // namespace
}  // namespace dtrt
