// The fp32 scene tokenizer (runtime/graph/tokenizer.h) end to end on the tiny preset:
// seeded weights, the nuscenes6 rig, synthetic frames.
#include "runtime/graph/tokenizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "host/rig_file.h"
#include "host/synthetic_scene.h"
#include "host/model_writer.h"
#include "host/seeded_init.h"
#include "runtime/core/config.h"

namespace dtrt {
namespace {

// Pinned required_arena_bytes (keep_stages = false), from `build/bin/dt-inspect --plan-all`
// with the arena guard canaries (commit eed5e84).
// A preset that grows by more than 2% fails (a memory regression on the ECU); one that
// shrinks by more than 10% fails too, so that the pin gets updated and keeps guarding.
constexpr size_t kPinnedArenaTiny = 5754559;  // issue 4: + int8 tables, pack scratch, planned bev.query0; − packed FPN weights
// issue 10: the DINOv3 encoder's 5 extra tokens per camera and its RoPE tables.
constexpr size_t kPinnedArenaEcu = 118670015;
constexpr size_t kPinnedArenaPaper = 128730175;

// 64-aligned storage; base(m) has misalignment m.
struct ArenaBytes {
  std::vector<uint8_t> storage;
  explicit ArenaBytes(size_t n) : storage(n + 128) {}
  uint8_t* base(size_t m) {
    const uintptr_t p = reinterpret_cast<uintptr_t>(storage.data());
    return storage.data() + (64 - p % 64) % 64 + m;
  }
};

// Shared by every test: the tiny model file (in aligned memory), the rig, two frame sets.
struct Fixture {
  ModelConfig cfg;
  std::vector<uint8_t> file_storage;
  ModelFile model;
  Rig rig;
  std::vector<float> frames[2];
};

const Fixture& fixture() {
  static Fixture* f = [] {
    Fixture* x = new Fixture;
    EXPECT_TRUE(preset_config("tiny", &x->cfg));
    std::vector<ModelTensor> ts;
    for (const NamedTensor& t : make_seeded_weights(x->cfg, 3)) ts.push_back(to_model_tensor(t));
    std::vector<uint8_t> bytes;
    Status st = serialize_model(x->cfg, ts, &bytes);
    EXPECT_TRUE(st.ok()) << st.message;
    x->file_storage.assign(bytes.size() + 64, 0);
    const uintptr_t p = reinterpret_cast<uintptr_t>(x->file_storage.data());
    uint8_t* aligned = x->file_storage.data() + (64 - p % 64) % 64;
    std::memcpy(aligned, bytes.data(), bytes.size());
    st = parse_model_file(aligned, bytes.size(), &x->model);
    EXPECT_TRUE(st.ok()) << st.message;
    st = load_rig_file("firmware/rigs/nuscenes6.json", &x->rig);
    EXPECT_TRUE(st.ok()) << st.message << " (tests run from the repo root)";
    const size_t n = static_cast<size_t>(x->cfg.n_cams) * 3 * x->cfg.img_h * x->cfg.img_w;
    for (int s = 0; s < 2; ++s) {
      x->frames[s].resize(n);
      st = render_synthetic_frames(x->rig, x->cfg.img_h, x->cfg.img_w, 100 + s, x->frames[s].data());
      EXPECT_TRUE(st.ok()) << st.message;
    }
    return x;
  }();
  return *f;
}

void fill_input(const Tokenizer& tok, int frame_set) {
  const TensorView in = tok.input();
  const std::vector<float>& src = fixture().frames[frame_set];
  ASSERT_EQ(static_cast<size_t>(in.numel()), src.size());
  std::memcpy(in.data, src.data(), src.size() * sizeof(float));
}

std::vector<float> tokens_of(const Tokenizer& tok) {
  const TensorView t = tok.scene_tokens();
  const float* p = t.f32();
  return std::vector<float>(p, p + t.numel());
}

// init at the given base misalignment with exactly required_arena_bytes, run on a frame
// set, return the tokens.
std::vector<float> run_tiny(bool keep_stages, int frame_set, size_t misalign = 0) {
  const Fixture& fx = fixture();
  TokenizerOptions opts;
  opts.keep_stages = keep_stages;
  auto tok = std::make_unique<Tokenizer>();
  Status st = tok->plan(fx.cfg, opts);
  EXPECT_TRUE(st.ok()) << st.message;
  const size_t need = tok->required_arena_bytes();
  ArenaBytes arena(need);
  st = tok->init(fx.model, fx.rig, arena.base(misalign), need, opts);
  EXPECT_TRUE(st.ok()) << st.message;
  if (!st.ok()) return {};
  fill_input(*tok, frame_set);
  st = tok->run();
  EXPECT_TRUE(st.ok()) << st.message;
  return tokens_of(*tok);
}

// Cached: the production-mode tokens of frame set 0 at an aligned base.
const std::vector<float>& reference_tokens() {
  static const std::vector<float> t = run_tiny(false, 0);
  return t;
}

TEST(Tokenizer, ArenaOneByteTooSmall) {
  const Fixture& fx = fixture();
  auto tok = std::make_unique<Tokenizer>();
  ASSERT_TRUE(tok->plan(fx.cfg, TokenizerOptions()).ok());
  const size_t need = tok->required_arena_bytes();
  ASSERT_GT(need, 1000000u);
  ArenaBytes arena(need);
  Status st = tok->init(fx.model, fx.rig, arena.base(0), need - 1, TokenizerOptions());
  EXPECT_EQ(st.code, StatusCode::kArenaTooSmall) << st.message;
  const std::string msg = st.message;
  EXPECT_NE(msg.find(std::to_string(need - 1)), std::string::npos) << msg;
  EXPECT_NE(msg.find(std::to_string(need)), std::string::npos) << msg;
  Status r = tok->run();
  EXPECT_FALSE(r.ok()) << "run() after a failed init must not run";
  // A null arena is too small as well.
  st = tok->init(fx.model, fx.rig, nullptr, need, TokenizerOptions());
  EXPECT_EQ(st.code, StatusCode::kArenaTooSmall) << st.message;
}

TEST(Tokenizer, ExactArenaWorksAndShapesAreRight) {
  const Fixture& fx = fixture();
  auto tok = std::make_unique<Tokenizer>();
  ASSERT_TRUE(tok->plan(fx.cfg, TokenizerOptions()).ok());
  const size_t need = tok->required_arena_bytes();
  ArenaBytes arena(need);
  Status st = tok->init(fx.model, fx.rig, arena.base(0), need, TokenizerOptions());
  ASSERT_TRUE(st.ok()) << st.message;
  const TensorView in = tok->input();
  ASSERT_EQ(in.ndim, 4);
  EXPECT_EQ(in.shape[0], 6);
  EXPECT_EQ(in.shape[1], 3);
  EXPECT_EQ(in.shape[2], 64);
  EXPECT_EQ(in.shape[3], 176);
  const TensorView out = tok->scene_tokens();
  ASSERT_EQ(out.ndim, 3);
  EXPECT_EQ(out.shape[0], 32);
  EXPECT_EQ(out.shape[1], 32);
  EXPECT_EQ(out.shape[2], 128);
  // Both inside the caller's arena, 64-aligned.
  const uint8_t* lo = arena.base(0);
  for (const TensorView* v : {&in, &out}) {
    const uint8_t* p = static_cast<const uint8_t*>(v->data);
    EXPECT_GE(p, lo);
    EXPECT_LE(p + v->nbytes(), lo + need);
    EXPECT_EQ(reinterpret_cast<uintptr_t>(p) % 64, 0u);
  }
  const std::vector<float>& t = reference_tokens();
  ASSERT_EQ(t.size(), 32u * 32 * 128);
  for (float v : t) ASSERT_TRUE(std::isfinite(v));
}

TEST(Tokenizer, MisalignedArenaBaseWithExactSize) {
  // bytes_needed includes one alignment of slack, so any base works with the exact size,
  // and the result does not depend on where the arena is.
  for (size_t m : {size_t{1}, size_t{63}}) {
    const std::vector<float> t = run_tiny(false, 0, m);
    ASSERT_EQ(t.size(), reference_tokens().size()) << "misalignment " << m;
    EXPECT_EQ(std::memcmp(t.data(), reference_tokens().data(), t.size() * sizeof(float)), 0) << "misalignment " << m;
  }
}

TEST(Tokenizer, RigWithFiveCamerasIsRejected) {
  const Fixture& fx = fixture();
  Rig rig = fx.rig;
  rig.n_cams = 5;
  auto tok = std::make_unique<Tokenizer>();
  ASSERT_TRUE(tok->plan(fx.cfg, TokenizerOptions()).ok());
  ArenaBytes arena(tok->required_arena_bytes());
  Status st = tok->init(fx.model, rig, arena.base(0), tok->required_arena_bytes(), TokenizerOptions());
  EXPECT_EQ(st.code, StatusCode::kBadRig) << st.message;
  EXPECT_NE(std::string(st.message).find("5"), std::string::npos) << st.message;
  EXPECT_FALSE(tok->run().ok());
}

// The deepest config validate_config accepts (64 ViT blocks, 32 BEV layers) needs more graph
// nodes than this build holds (kMaxNodes): plan() says so instead of writing past its node
// table. The paper preset's depths then plan on the same object (an overflow of the refused
// plan once stuck to it: GraphMemory::clear kept the flag).
TEST(Tokenizer, AGraphLargerThanTheBuildIsRefused) {
  ModelConfig c;
  ASSERT_TRUE(preset_config("tiny", &c));
  c.vit_depth = 64, c.enc_layers = 32;
  c.vit_out_idx[0] = 20, c.vit_out_idx[1] = 41, c.vit_out_idx[2] = 63;
  ASSERT_TRUE(validate_config(c).ok());
  auto t = std::make_unique<Tokenizer>();
  const Status st = t->plan(c, TokenizerOptions());
  EXPECT_EQ(st.code, StatusCode::kUnsupported);
  EXPECT_EQ(std::string(st.message).rfind("unsupported: graph too large for this build (", 0), 0u) << st.message;
  c.vit_depth = 12, c.enc_layers = 6;  // the paper preset's depths
  c.vit_out_idx[0] = 3, c.vit_out_idx[1] = 7, c.vit_out_idx[2] = 11;
  const Status ok = t->plan(c, TokenizerOptions());
  EXPECT_TRUE(ok.ok()) << ok.message;
}

TEST(Tokenizer, RunBeforeInitIsAnError) {
  auto tok = std::make_unique<Tokenizer>();
  Status st = tok->run();
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.code, StatusCode::kInvalidArgument) << st.message;
  // plan() alone is not init().
  ASSERT_TRUE(tok->plan(fixture().cfg, TokenizerOptions()).ok());
  EXPECT_FALSE(tok->run().ok());
}

TEST(Tokenizer, UnparsedModelIsRejected) {
  const Fixture& fx = fixture();
  auto tok = std::make_unique<Tokenizer>();
  ModelFile empty;
  ArenaBytes arena(64);
  Status st = tok->init(empty, fx.rig, arena.base(0), 64, TokenizerOptions());
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(st.code, StatusCode::kInvalidArgument) << st.message;
}

TEST(Tokenizer, RunsAreDeterministicAndInputsMatter) {
  const Fixture& fx = fixture();
  auto tok = std::make_unique<Tokenizer>();
  ASSERT_TRUE(tok->plan(fx.cfg, TokenizerOptions()).ok());
  const size_t need = tok->required_arena_bytes();
  ArenaBytes arena(need);
  ASSERT_TRUE(tok->init(fx.model, fx.rig, arena.base(0), need, TokenizerOptions()).ok());

  fill_input(*tok, 0);
  ASSERT_TRUE(tok->run().ok());
  const std::vector<float> a = tokens_of(*tok);
  fill_input(*tok, 1);
  ASSERT_TRUE(tok->run().ok());
  const std::vector<float> b = tokens_of(*tok);
  fill_input(*tok, 0);  // the input buffer is reused by the plan: fill before every run
  ASSERT_TRUE(tok->run().ok());
  const std::vector<float> a2 = tokens_of(*tok);

  ASSERT_EQ(a.size(), a2.size());
  EXPECT_EQ(std::memcmp(a.data(), a2.data(), a.size() * sizeof(float)), 0) << "same input, different tokens";
  EXPECT_EQ(std::memcmp(a.data(), reference_tokens().data(), a.size() * sizeof(float)), 0)
      << "a fresh tokenizer gives other tokens";
  size_t differ = 0;
  double diff2 = 0, norm2 = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    differ += a[i] != b[i];
    diff2 += (static_cast<double>(a[i]) - b[i]) * (static_cast<double>(a[i]) - b[i]);
    norm2 += static_cast<double>(a[i]) * a[i];
  }
  std::printf("[tokenizer] frame sets 0 vs 1: %zu of %zu tokens values differ, relative L2 %.3f\n", differ, a.size(),
              std::sqrt(diff2 / norm2));
  EXPECT_GT(differ, a.size() * 9 / 10) << "different scenes must give different tokens";
  EXPECT_GT(diff2, 1e-4 * norm2);
}

TEST(Tokenizer, KeepStagesOutputsAreHealthyAndTokensUnchanged) {
  const Fixture& fx = fixture();
  TokenizerOptions opts;
  opts.keep_stages = true;
  auto tok = std::make_unique<Tokenizer>();
  ASSERT_TRUE(tok->plan(fx.cfg, opts).ok());
  const size_t need = tok->required_arena_bytes();
  ArenaBytes arena(need);
  Status st = tok->init(fx.model, fx.rig, arena.base(0), need, opts);
  ASSERT_TRUE(st.ok()) << st.message;
  fill_input(*tok, 0);
  ASSERT_TRUE(tok->run().ok());

  // The stage list of docs/model.md: 3 image features, 4 FPN levels, 3 per BEV layer, tokens.
  const char* names[] = {"image_features.0", "image_features.1", "image_features.2", "fpn.0",       "fpn.1",
                         "fpn.2",            "fpn.3",            "bev.layer0.sa",    "bev.layer0.ca", "bev.layer0",
                         "scene_tokens"};
  ASSERT_EQ(tok->stage_count(), 11);
  const int64_t shapes[11][4] = {{6, 4, 11, 64}, {6, 4, 11, 64}, {6, 4, 11, 64}, {6, 8, 22, 64},
                                 {6, 4, 11, 64}, {6, 2, 5, 64},  {6, 1, 3, 64},  {64, 64, 64, 0},
                                 {64, 64, 64, 0}, {64, 64, 64, 0}, {32, 32, 128, 0}};
  for (int i = 0; i < tok->stage_count(); ++i) {
    EXPECT_STREQ(tok->stage_name(i), names[i]);
    const TensorView v = tok->stage(i);
    const int nd = shapes[i][3] == 0 ? 3 : 4;
    ASSERT_EQ(v.ndim, nd) << names[i];
    for (int d = 0; d < nd; ++d) EXPECT_EQ(v.shape[d], shapes[i][d]) << names[i] << " dim " << d;
    const float* p = v.f32();
    const int64_t n = v.numel();
    double sum = 0, sum2 = 0, mx = 0;
    int64_t bad = 0;
    for (int64_t k = 0; k < n; ++k) {
      if (!std::isfinite(p[k])) {
        ++bad;
        continue;
      }
      sum += p[k];
      sum2 += static_cast<double>(p[k]) * p[k];
      mx = std::fmax(mx, std::fabs(p[k]));
    }
    const double mean = sum / static_cast<double>(n);
    const double sd = std::sqrt(std::fmax(0.0, sum2 / static_cast<double>(n) - mean * mean));
    std::printf("[tokenizer] stage %-18s mean %+9.4f std %9.4f max|x| %9.3f\n", names[i], mean, sd, mx);
    EXPECT_EQ(bad, 0) << names[i] << " has non-finite values";
    EXPECT_GE(sd, 0.05) << names[i] << " is (nearly) constant";
    EXPECT_LE(sd, 50.0) << names[i] << " explodes";
  }
  const std::vector<float> kept = tokens_of(*tok);
  ASSERT_EQ(kept.size(), reference_tokens().size());
  EXPECT_EQ(std::memcmp(kept.data(), reference_tokens().data(), kept.size() * sizeof(float)), 0)
      << "keep_stages changes the scene tokens";
  EXPECT_GT(need, kPinnedArenaTiny) << "keep_stages must cost arena";
}

TEST(Tokenizer, ArenaSizeRegressionGate) {
  struct Pin {
    const char* preset;
    size_t bytes;
  };
  const Pin pins[] = {{"tiny", kPinnedArenaTiny}, {"ecu", kPinnedArenaEcu}, {"paper", kPinnedArenaPaper}};
  for (const Pin& pin : pins) {
    ModelConfig cfg;
    ASSERT_TRUE(preset_config(pin.preset, &cfg));
    size_t now = 0;
    Status st = required_arena_bytes(cfg, TokenizerOptions(), &now);
    ASSERT_TRUE(st.ok()) << st.message;
    const double ratio = static_cast<double>(now) / static_cast<double>(pin.bytes);
    std::printf("[tokenizer] arena %-5s %zu B (pinned %zu B, %+.2f%%)\n", pin.preset, now, pin.bytes,
                100.0 * (ratio - 1.0));
    EXPECT_LE(ratio, 1.02) << pin.preset << ": required arena grew from " << pin.bytes << " to " << now
                           << " bytes (> 2%)";
    EXPECT_GE(ratio, 0.90) << pin.preset << ": required arena shrank from " << pin.bytes << " to " << now
                           << " bytes (> 10%): update the pin in " << __FILE__;
  }
}

}  // namespace
}  // namespace dtrt
