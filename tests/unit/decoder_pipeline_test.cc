// The decoder and the runtime modes (runtime/graph/decoder.h, pipeline.h) on the tiny
// preset with seeded weights and the nuscenes6 rig: the arena plan of each mode, full mode
// end to end, and the model-file rules for decoder tensors.
#include "runtime/graph/pipeline.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "host/model_writer.h"
#include "host/seeded_init.h"
#include "tests/unit/test_rig.h"

namespace dtrt {
namespace {

struct ModelBytes {
  std::vector<uint8_t> storage;
  ModelFile file;
};

bool starts_with(const std::string& s, const char* p) { return s.compare(0, std::strlen(p), p) == 0; }

// The tiny model without the tensors for which drop(name) is true.
template <typename Drop>
std::unique_ptr<ModelBytes> tiny_model(Drop drop) {
  ModelConfig cfg;
  EXPECT_TRUE(preset_config("tiny", &cfg));
  std::vector<ModelTensor> ts;
  for (const NamedTensor& t : make_seeded_weights(cfg, 5)) {
    if (drop(t.name)) continue;
    ts.push_back(to_model_tensor(t));
  }
  std::vector<uint8_t> bytes;
  Status st = serialize_model(cfg, ts, &bytes);
  EXPECT_TRUE(st.ok()) << st.message;
  auto mb = std::make_unique<ModelBytes>();
  mb->storage.assign(bytes.size() + 64, 0);
  uint8_t* aligned = mb->storage.data() + (64 - reinterpret_cast<uintptr_t>(mb->storage.data()) % 64) % 64;
  std::memcpy(aligned, bytes.data(), bytes.size());
  st = parse_model_file(aligned, bytes.size(), &mb->file);
  EXPECT_TRUE(st.ok()) << st.message;
  return mb;
}

const ModelBytes& full_model() {
  static ModelBytes* m = tiny_model([](const std::string&) { return false; }).release();
  return *m;
}


std::vector<float> frame(const ModelConfig& c, uint64_t seed) {
  std::vector<float> f(static_cast<size_t>(c.n_cams) * 3 * c.img_h * c.img_w);
  EXPECT_TRUE(render_synthetic_frames(nuscenes6(), c.img_h, c.img_w, seed, f.data()).ok());
  return f;
}

PipelineOptions full_opts() {
  PipelineOptions o;
  o.mode = RunMode::kFull;
  return o;
}

TEST(Pipeline, TokenizeModeArenaIsExactlyTheTokenizers) {
  for (const char* name : {"tiny", "ecu", "paper"}) {
    ModelConfig c;
    ASSERT_TRUE(preset_config(name, &c));
    std::unique_ptr<Pipeline> p(new Pipeline);
    ASSERT_TRUE(p->plan(c, PipelineOptions()).ok());
    size_t tok = 0;
    ASSERT_TRUE(required_arena_bytes(c, TokenizerOptions(), &tok).ok());
    EXPECT_EQ(p->required_arena_bytes(), tok) << name;
    EXPECT_EQ(p->summary().decoder_planned, 0u) << name;
  }
}

// Full mode: the decoder's buffers reuse the tokenizer's planned region, so the arena is
// less than the two graphs side by side, and at least the larger region plus both
// persistent parts.
TEST(Pipeline, FullModeSharesThePlannedRegion) {
  for (const char* name : {"tiny", "ecu"}) {
    ModelConfig c;
    ASSERT_TRUE(preset_config(name, &c));
    std::unique_ptr<Pipeline> p(new Pipeline);
    ASSERT_TRUE(p->plan(c, full_opts()).ok());
    const PipelineSummary& s = p->summary();
    std::unique_ptr<Decoder> d(new Decoder);
    ASSERT_TRUE(d->plan(c, DecoderOptions()).ok());
    size_t tok = 0;
    ASSERT_TRUE(required_arena_bytes(c, TokenizerOptions(), &tok).ok());
    const size_t bigger = s.tokenizer_planned > s.decoder_planned ? s.tokenizer_planned : s.decoder_planned;
    EXPECT_EQ(s.planned, bigger) << name;
    EXPECT_LT(p->required_arena_bytes(), tok + d->required_arena_bytes()) << name;
    EXPECT_GE(p->required_arena_bytes(), bigger + s.tokenizer_persistent + s.decoder_persistent) << name;
    EXPECT_LE(p->required_arena_bytes(), bigger + s.tokenizer_persistent + s.decoder_persistent + 1024) << name;
    std::printf("%s full mode: tokenizer planned %zu, decoder planned %zu, persistent %zu + %zu, arena %zu "
                "(tokenize mode %zu)\n", name, s.tokenizer_planned, s.decoder_planned, s.tokenizer_persistent,
                s.decoder_persistent, p->required_arena_bytes(), tok);
  }
}

// Pinned decoder sizes (planned, persistent; DecoderOptions defaults), as the tokenizer's
// arena is pinned in tokenizer_test.cc: growing by more than 2% fails (a memory regression),
// shrinking by more than 10% too, so that the pin is updated and keeps guarding.
TEST(Decoder, ArenaSizeRegressionGate) {
  struct Pin { const char* preset; size_t planned, persistent; } pins[] = {
      {"tiny", 13021888, 1106176}, {"ecu", 160298560, 9922496}, {"paper", 189172736, 20148416}};
  for (const Pin& p : pins) {
    ModelConfig c;
    ASSERT_TRUE(preset_config(p.preset, &c));
    std::unique_ptr<Decoder> d(new Decoder);
    ASSERT_TRUE(d->plan(c, DecoderOptions()).ok()) << p.preset;
    std::printf("[decoder] %-5s planned %zu B, persistent %zu B, standalone arena %zu B\n", p.preset, d->planned_bytes(),
                d->persistent_bytes(), d->required_arena_bytes());
    for (auto [got, pin, what] : {std::make_tuple(d->planned_bytes(), p.planned, "planned"),
                                  std::make_tuple(d->persistent_bytes(), p.persistent, "persistent")}) {
      const double ratio = static_cast<double>(got) / static_cast<double>(pin);
      EXPECT_LE(ratio, 1.02) << p.preset << " " << what << " grew from " << pin << " to " << got;
      EXPECT_GE(ratio, 0.90) << p.preset << " " << what << " shrank from " << pin << " to " << got << ": update the pin";
    }
  }
}

double stdev(const TensorView& v) {
  const float* x = v.f32();
  double m = 0, q = 0;
  for (int64_t i = 0; i < v.numel(); ++i) m += x[i];
  m /= static_cast<double>(v.numel());
  for (int64_t i = 0; i < v.numel(); ++i) q += (x[i] - m) * (x[i] - m);
  return std::sqrt(q / static_cast<double>(v.numel()));
}

bool all_finite(const TensorView& v) {
  for (int64_t i = 0; i < v.numel(); ++i)
    if (!std::isfinite(v.f32()[i])) return false;
  return true;
}

struct PipeRun {
  std::unique_ptr<Pipeline> pipe = std::make_unique<Pipeline>();
  std::vector<uint8_t> arena;
};

Status start(PipeRun* r, const PipelineOptions& o, const ModelFile& m) {
  Status st = r->pipe->plan(m.config, o);
  if (!st.ok()) return st;
  r->arena.assign(r->pipe->required_arena_bytes(), 0);
  return r->pipe->init(m, nuscenes6(), r->arena.data(), r->arena.size(), o);
}

Status run_frame(PipeRun* r, const std::vector<float>& f) {
  std::memcpy(r->pipe->input().data, f.data(), f.size() * sizeof(float));
  return r->pipe->run();
}

std::vector<float> copy(const TensorView& v) { return std::vector<float>(v.f32(), v.f32() + v.numel()); }

TEST(Pipeline, FullModeRunsTheTinyPresetEndToEnd) {
  const ModelBytes& m = full_model();
  const ModelConfig& c = m.file.config;
  PipeRun full, tok;
  Status st = start(&full, full_opts(), m.file);
  ASSERT_TRUE(st.ok()) << st.message;
  ASSERT_TRUE((st = start(&tok, PipelineOptions(), m.file)).ok()) << st.message;
  const std::vector<float> f0 = frame(c, 1), f1 = frame(c, 2);
  ASSERT_TRUE((st = run_frame(&full, f0)).ok()) << st.message;
  ASSERT_TRUE((st = run_frame(&tok, f0)).ok()) << st.message;

  // The scene tokens are the tokenize mode's, bit for bit.
  const TensorView a = full.pipe->scene_tokens(), b = tok.pipe->scene_tokens();
  ASSERT_EQ(a.numel(), b.numel());
  EXPECT_EQ(0, std::memcmp(a.data, b.data, a.nbytes()));

  const Decoder& d = full.pipe->decoder();
  const int64_t want_numel[Decoder::kNumOutputs] = {
      c.dec_dim, 1024 * c.dec_dim, static_cast<int64_t>(c.n_cams) * cfg_np(c) * c.dec_dim,
      int64_t{c.occ_grid[0]} * c.occ_grid[1] * c.occ_grid[2] * 18,
      static_cast<int64_t>(c.n_cams) * c.img_h * c.img_w * 3, static_cast<int64_t>(c.n_cams) * c.img_h * c.img_w,
      static_cast<int64_t>(c.n_cams) * 2, static_cast<int64_t>(c.n_cams) * c.img_h * c.img_w * 17};
  std::vector<std::vector<float>> first;
  for (int o = 0; o < Decoder::kNumOutputs; ++o) {
    const TensorView v = d.output(o);
    EXPECT_EQ(v.numel(), want_numel[o]) << Decoder::output_name(o);
    EXPECT_TRUE(all_finite(v)) << Decoder::output_name(o);
    if (o != Decoder::kOutCls && o != Decoder::kOutDepthAffine) {
      const double s = stdev(v);
      EXPECT_GT(s, 0.05) << Decoder::output_name(o);
      EXPECT_LT(s, 50.0) << Decoder::output_name(o);
    }
    first.push_back(copy(v));
  }
  // Depth: a > 0 per camera (softplus).
  for (uint32_t cam = 0; cam < c.n_cams; ++cam) EXPECT_GT(d.output(Decoder::kOutDepthAffine).f32()[2 * cam], 0.0f);

  // Deterministic: the same frame again gives the same bits; another frame changes the
  // outputs (the view tokens' initial values do not depend on the frame, V′ must).
  ASSERT_TRUE(run_frame(&full, f1).ok());
  const std::vector<float> other = copy(d.output(Decoder::kOutView));
  ASSERT_TRUE(run_frame(&full, f0).ok());
  for (int o = 0; o < Decoder::kNumOutputs; ++o) {
    const std::vector<float> again = copy(d.output(o));
    EXPECT_EQ(0, std::memcmp(again.data(), first[static_cast<size_t>(o)].data(), again.size() * sizeof(float)))
        << Decoder::output_name(o);
  }
  double diff = 0;
  for (size_t i = 0; i < other.size(); ++i) diff = std::fmax(diff, std::fabs(other[i] - first[Decoder::kOutView][i]));
  EXPECT_GT(diff, 1e-3);
}

// The attention tile size changes the schedule (and the summation order), not the result.
TEST(Pipeline, AttentionTileSizeDoesNotChangeTheResult) {
  const ModelBytes& m = full_model();
  PipelineOptions o16 = full_opts();
  o16.decoder.attn_tile = 16;
  PipeRun a, b;
  ASSERT_TRUE(start(&a, full_opts(), m.file).ok());
  ASSERT_TRUE(start(&b, o16, m.file).ok());
  EXPECT_GT(b.pipe->decoder().tiles().n_tiles, a.pipe->decoder().tiles().n_tiles);
  const std::vector<float> f = frame(m.file.config, 3);
  ASSERT_TRUE(run_frame(&a, f).ok());
  ASSERT_TRUE(run_frame(&b, f).ok());
  for (int o : {Decoder::kOutScene, Decoder::kOutView, Decoder::kOutOccupancy, Decoder::kOutDepth}) {
    const TensorView x = a.pipe->decoder().output(o), y = b.pipe->decoder().output(o);
    float err = 0, mx = 0;
    for (int64_t i = 0; i < x.numel(); ++i) {
      err = std::fmax(err, std::fabs(x.f32()[i] - y.f32()[i]));
      mx = std::fmax(mx, std::fabs(y.f32()[i]));
    }
    EXPECT_LE(err, 1e-5f * mx + 1e-6f) << Decoder::output_name(o);
  }
}

TEST(Pipeline, ArenaOneByteShortIsAnError) {
  const ModelBytes& m = full_model();
  std::unique_ptr<Pipeline> p(new Pipeline);
  ASSERT_TRUE(p->plan(m.file.config, full_opts()).ok());
  std::vector<uint8_t> arena(p->required_arena_bytes() - 1);
  const Status st = p->init(m.file, nuscenes6(), arena.data(), arena.size(), full_opts());
  EXPECT_EQ(st.code, StatusCode::kArenaTooSmall) << st.message;
  EXPECT_NE(std::string(st.message).find("full"), std::string::npos) << st.message;
  EXPECT_FALSE(p->run().ok());
}

// A tokenizer-only file runs in tokenize mode; full mode names what is missing.
TEST(Pipeline, TokenizerOnlyFileRunsInTokenizeModeOnly) {
  auto tok_only = tiny_model([](const std::string& n) { return starts_with(n, "decoder.") || starts_with(n, "heads."); });
  PipeRun t;
  Status st = start(&t, PipelineOptions(), tok_only->file);
  EXPECT_TRUE(st.ok()) << st.message;
  PipeRun f;
  st = start(&f, full_opts(), tok_only->file);
  EXPECT_EQ(st.code, StatusCode::kMissingTensor) << st.message;
  EXPECT_NE(std::string(st.message).find("decoder"), std::string::npos) << st.message;

  // Only some of the decoder's tensors: rejected in every mode, naming one that is missing.
  for (const char* prefix : {"heads.", "decoder."}) {
    auto partial = tiny_model([&](const std::string& n) { return starts_with(n, prefix); });
    PipeRun p;
    st = start(&p, PipelineOptions(), partial->file);
    EXPECT_EQ(st.code, StatusCode::kMissingTensor) << st.message;
    EXPECT_NE(std::string(st.message).find("decoder tensors"), std::string::npos) << st.message;
  }
  auto one_short = tiny_model([](const std::string& n) { return n == "heads.occ.up.0.bias"; });
  PipeRun p;
  st = start(&p, PipelineOptions(), one_short->file);
  EXPECT_EQ(st.code, StatusCode::kMissingTensor) << st.message;
  EXPECT_NE(std::string(st.message).find("heads.occ.up.0.bias"), std::string::npos) << st.message;
}

// Init refuses an unparsed model, a null arena and a malformed rig (checked before any
// persistent data is written), in both modes, with the reason.
TEST(Pipeline, InitRefusesAnUnparsedModelANullArenaAndABadRig) {
  const ModelBytes& m = full_model();
  for (const PipelineOptions& o : {PipelineOptions(), full_opts()}) {
    std::unique_ptr<Pipeline> p(new Pipeline);
    ASSERT_TRUE(p->plan(m.file.config, o).ok());
    std::vector<uint8_t> arena(p->required_arena_bytes());
    EXPECT_STREQ(p->init(ModelFile(), nuscenes6(), arena.data(), arena.size(), o).message,
                 "invalid argument: model file not parsed");
    const std::string null_arena = p->init(m.file, nuscenes6(), nullptr, arena.size(), o).message;
    EXPECT_EQ(null_arena.rfind("arena too small: arena is " + std::to_string(arena.size()) + " bytes, this model and rig need ", 0),
              0u) << null_arena;
    Rig bad = nuscenes6();
    bad.cams[0].K[8] = 2.0;
    EXPECT_STREQ(p->init(m.file, bad, arena.data(), arena.size(), o).message,
                 "bad rig: camera 0 (CAM_FRONT): K must have last row [0, 0, 1]");
    EXPECT_FALSE(p->run().ok()) << "no run after a failed init";
    EXPECT_TRUE(p->init(m.file, nuscenes6(), arena.data(), arena.size(), o).ok());
  }
}

TEST(Pipeline, ModeNames) {
  RunMode m;
  EXPECT_TRUE(parse_run_mode("full", &m));
  EXPECT_EQ(m, RunMode::kFull);
  EXPECT_TRUE(parse_run_mode("tokenize", &m));
  EXPECT_EQ(m, RunMode::kTokenize);
  EXPECT_FALSE(parse_run_mode("Full", &m));
  EXPECT_STREQ(run_mode_name(RunMode::kFull), "full");
  EXPECT_STREQ(run_mode_name(RunMode::kTokenize), "tokenize");
}

}  // namespace
}  // namespace dtrt
