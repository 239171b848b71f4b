// The decoder's GEMM-based masked attention (runtime/graph/decoder_attention.h) against the
// scalar tiled kernel, its oracle, for every kernel set this build and CPU can run: on the
// decoder's own schedule (tiny and ecu shapes, nuscenes6 mask, the packed [T][3D] layout),
// on uniform tiles with mixed tiles (which fall back to the scalar kernel), and with query
// tiles that may see nothing. Then the int8 version: its scalar definition against attention_head_s8
// and the fp32 oracle, and its GEMM path against the definition on the same schedules.
#include "runtime/graph/decoder_attention.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "host/rig_file.h"
#include "runtime/geometry/view_geometry.h"
#include "runtime/graph/decoder_tiles.h"
#include "runtime/kernels/ref/attention.h"

namespace dtrt {
namespace {

struct Aligned {
  std::vector<uint8_t> s;
  uint8_t* p;
  explicit Aligned(size_t n) : s(n + 64) { p = s.data() + (64 - reinterpret_cast<uintptr_t>(s.data()) % 64) % 64; }
};

// Runs both kernels on heads of a packed [T][3D] qkv; returns the max error over max|v|.
float compare(const kern::KernelSet& ks, const ref::MaskTiles& t, int64_t D, int64_t hd, int heads, uint32_t seed,
              int64_t max_q, int64_t max_k) {
  const int64_t T = t.nq;
  std::mt19937 rng(seed);
  std::normal_distribution<float> nd;
  std::vector<float> qkv(static_cast<size_t>(T * 3 * D)), want(static_cast<size_t>(T * D), -1.0f), got(want);
  for (float& x : qkv) x = nd(rng);
  std::vector<float> rs(ref::masked_attention_scratch_floats(max_q, max_k, hd));
  Aligned gs(masked_attention_gemm_scratch_bytes(max_q, max_k, T, hd));
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  for (int h = 0; h < heads; ++h) {
    const float* b = qkv.data() + h * hd;
    ref::masked_attention_tiled_f32(b, 3 * D, b + D, 3 * D, b + 2 * D, 3 * D, hd, scale, t, 0, t.n_qt, rs.data(),
                                    want.data() + h * hd, D);
    masked_attention_gemm_f32(ks, b, 3 * D, b + D, 3 * D, b + 2 * D, 3 * D, hd, scale, t, 0, t.n_qt, gs.p,
                              got.data() + h * hd, D);
  }
  float err = 0.0f;
  for (size_t i = 0; i < got.size(); ++i) {
    if (!std::isfinite(got[i])) return INFINITY;
    err = std::fmax(err, std::fabs(got[i] - want[i]));
  }
  return err;  // |v| is N(0, 1): max|v| ≈ 5
}

// The decoder's tile schedule for a preset on the nuscenes6 rig (tiles of 64).
struct DecoderSchedule {
  ModelConfig c;
  std::vector<uint8_t> vis;
  Aligned storage;
  DecoderTiles dt;
  explicit DecoderSchedule(const char* preset) : storage((preset_config(preset, &c), decoder_tiles_bytes(c, 64))) {
    Rig rig;
    EXPECT_TRUE(load_rig_file("firmware/rigs/nuscenes6.json", &rig).ok());
    vis.resize(static_cast<size_t>(c.n_cams) * kSceneTokens);
    compute_token_visibility(c, rig, vis.data());
    build_decoder_tiles(c, vis.data(), 64, storage.p, &dt);
  }
};

TEST(DecoderAttention, GemmPathMatchesTheScalarKernelOnTheDecoderSchedule) {
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int n_sets = kern::available_kernels(sets, kern::kMaxKernelSets);
  for (const char* name : {"tiny", "ecu"}) {
    const DecoderSchedule sch(name);
    const DecoderTiles& dt = sch.dt;
    const int64_t D = sch.c.dec_dim, hd = D / sch.c.dec_heads;
    // tiny: every kernel set, 4 heads; ecu (the benchmark's shape): the best set, one head.
    for (int i = name[0] == 't' ? 0 : n_sets - 1; i < n_sets; ++i) {
      const float err = compare(*sets[i], dt.mask_tiles(), D, hd, name[0] == 't' ? 4 : 1, 7, dt.max_tile, dt.max_tile);
      std::printf("%s, kernel set %s: max error %.2e\n", name, sets[i]->name, static_cast<double>(err));
      EXPECT_LT(err, 5e-5f) << name << " with kernel set " << sets[i]->name;
    }
  }
}

// Uniform tiles of `tile` tokens over a block-structured T×T mask: the first query tile sees
// nothing; keys 48…95 are none / all blocks; keys from 150 on are random (mixed tiles).
struct BlockMaskTiles {
  std::vector<uint8_t> mask, summary;
  std::vector<int32_t> start;
  ref::MaskTiles t;
  int64_t counts[3] = {0, 0, 0};
  BlockMaskTiles(int64_t T, int64_t tile) : mask(static_cast<size_t>(T * T)) {
    std::mt19937 rng(3);
    for (int64_t i = 0; i < T; ++i)
      for (int64_t j = 0; j < T; ++j) {
        uint8_t m = 1;
        if (i < tile) m = 0;
        else if (j >= 48 && j < 96) m = i < 120 ? 0 : 1;
        else if (j >= 150) m = static_cast<uint8_t>(rng() & 1);
        mask[static_cast<size_t>(i * T + j)] = m;
      }
    start.resize(static_cast<size_t>(ref::tiles_for(T, tile) + 1));
    t.nq = t.nk = T;
    t.n_qt = t.n_kt = ref::uniform_tile_starts(T, tile, start.data());
    t.q_start = t.k_start = start.data();
    summary.resize(static_cast<size_t>(t.n_qt * t.n_kt));
    ref::summarize_mask_tiles(mask.data(), T, start.data(), t.n_qt, start.data(), t.n_kt, summary.data(), counts);
    t.summary = summary.data(), t.mask = mask.data(), t.ld_mask = T;
  }
};

// Uniform tiles over a block-structured mask: none, all and mixed tiles, and a query tile
// that sees nothing.
TEST(DecoderAttention, MixedTilesFallBackAndEmptyRowsGiveZeros) {
  const int64_t T = 200, D = 32, hd = 16, tile = 24;
  const BlockMaskTiles b(T, tile);
  const ref::MaskTiles& t = b.t;
  ASSERT_GT(b.counts[ref::kTileMixed], 0);
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int n_sets = kern::available_kernels(sets, kern::kMaxKernelSets);
  for (int i = 0; i < n_sets; ++i) EXPECT_LT(compare(*sets[i], t, D, hd, 2, 9, tile, tile), 5e-5f) << sets[i]->name;
}

// ---- the int8 masked attention ----

// A packed [T][3D] qkv of N(0, 1) values (one key row all zero, to exercise scale 0).
std::vector<float> random_qkv(int64_t T, int64_t D, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> nd;
  std::vector<float> qkv(static_cast<size_t>(T * 3 * D));
  for (float& x : qkv) x = nd(rng);
  if (T > 3)
    for (int64_t d = 0; d < D; ++d) qkv[static_cast<size_t>(3 * 3 * D + D + d)] = 0.0f;
  return qkv;
}

// Query tiles [begin, end) to compute; rows outside them keep the sentinel.
struct QtRange {
  int32_t begin, end;
};
std::vector<QtRange> whole(const ref::MaskTiles& t) { return {{0, t.n_qt}}; }
constexpr float kSentinel = -3.0f;

// Every head of the int8 scalar definition; columns of `out` past each head's hd stay as they were.
void run_ref_s8(const ref::MaskTiles& t, const std::vector<QtRange>& qts, const std::vector<float>& qkv, int64_t D,
                int64_t hd, int heads, std::vector<float>* out) {
  std::vector<float> sc(ref::masked_attention_s8_scratch_floats(t.nk, hd));
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  for (int h = 0; h < heads; ++h)
    for (const QtRange& r : qts) {
      const float* b = qkv.data() + h * hd;
      ref::masked_attention_s8(b, 3 * D, b + D, 3 * D, b + 2 * D, 3 * D, hd, scale, t, r.begin, r.end, sc.data(),
                               out->data() + h * hd, D);
    }
}

// The GEMM path of one kernel set over every head.
void run_gemm_s8(const kern::KernelSet& ks, const ref::MaskTiles& t, const std::vector<QtRange>& qts,
                 const std::vector<float>& qkv, int64_t D, int64_t hd, int heads, int64_t max_q,
                 std::vector<float>* out) {
  Aligned gs(masked_attention_gemm_s8_scratch_bytes(max_q, t.nk, hd));
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  for (int h = 0; h < heads; ++h)
    for (const QtRange& r : qts) {
      const float* b = qkv.data() + h * hd;
      masked_attention_gemm_s8(ks, b, 3 * D, b + D, 3 * D, b + 2 * D, 3 * D, hd, scale, t, r.begin, r.end, gs.p,
                               out->data() + h * hd, D);
    }
}

// The fp32 tiled kernel (masked_attention_test.cc checks it against the dense oracle), every head.
void run_tiled_f32(const ref::MaskTiles& t, const std::vector<QtRange>& qts, const std::vector<float>& qkv,
                   int64_t D, int64_t hd, int heads, int64_t max_tile, std::vector<float>* out) {
  std::vector<float> sc(ref::masked_attention_scratch_floats(max_tile, max_tile, hd));
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  for (int h = 0; h < heads; ++h)
    for (const QtRange& r : qts) {
      const float* b = qkv.data() + h * hd;
      ref::masked_attention_tiled_f32(b, 3 * D, b + D, 3 * D, b + 2 * D, 3 * D, hd, scale, t, r.begin, r.end,
                                      sc.data(), out->data() + h * hd, D);
    }
}

// The GEMM path of every kernel set against the int8 definition: the scalar set's composite
// bit-exactly, the fast sets within 2 % of max|v| ≈ 5 (a vector exp may move an e·127 across a
// rounding boundary, as in the ViT's int8 attention). Also returns the definition's output.
void expect_gemm_s8_matches_ref(const ref::MaskTiles& t, const std::vector<QtRange>& qts,
                                const std::vector<float>& qkv, int64_t D, int64_t hd, int heads, int64_t max_q,
                                std::vector<float>* want, bool best_set_only = false) {
  want->assign(static_cast<size_t>(t.nq * D), kSentinel);
  run_ref_s8(t, qts, qkv, D, hd, heads, want);
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  int n_sets = kern::available_kernels(sets, kern::kMaxKernelSets);
  std::vector<const kern::KernelSet*> run(sets, sets + n_sets);
  if (best_set_only) run.assign(1, sets[n_sets - 1]);
  if (run[0] != kern::scalar_kernels()) run.insert(run.begin(), kern::scalar_kernels());
  for (const kern::KernelSet* ks : run) {
    std::vector<float> got(want->size(), kSentinel);
    run_gemm_s8(*ks, t, qts, qkv, D, hd, heads, max_q, &got);
    float err = 0.0f;
    for (size_t i = 0; i < got.size(); ++i) {
      if (ks == kern::scalar_kernels()) {
        ASSERT_EQ(got[i], (*want)[i]) << "scalar composite, element " << i;
      }
      err = std::fmax(err, std::fabs(got[i] - (*want)[i]));
      ASSERT_TRUE(std::isfinite(got[i])) << ks->name;
    }
    std::printf("int8 masked attention, kernel set %s: max difference to the definition %.2e\n", ks->name,
                static_cast<double>(err));
    EXPECT_LT(err, 0.1f) << ks->name;
  }
}

// RMS error of the int8 definition against the fp32 kernel, over the output's rms (elements
// both left at the sentinel are not counted).
double relative_rms(const std::vector<float>& got, const std::vector<float>& want) {
  double e2 = 0.0, w2 = 0.0;
  for (size_t i = 0; i < got.size(); ++i) {
    if (got[i] == kSentinel && want[i] == kSentinel) continue;
    e2 += (got[i] - want[i]) * (got[i] - want[i]);
    w2 += want[i] * want[i];
  }
  return std::sqrt(e2 / (w2 + 1e-30));
}

// With every pair allowed and tiles of kAttnBlockS8 queries, the masked definition is the
// ViT's int8 head: the same query blocks, the same scales, bit for bit.
TEST(DecoderAttentionS8, AllAllowedIsTheVitInt8Head) {
  for (int64_t T : {1, 63, 64, 150}) {
    const int64_t D = 96, hd = 33;
    const std::vector<float> qkv = random_qkv(T, D, 5);
    std::vector<int32_t> st(static_cast<size_t>(ref::tiles_for(T, ref::kAttnBlockS8) + 1));
    ref::MaskTiles t;
    t.nq = t.nk = T;
    t.n_qt = t.n_kt = ref::uniform_tile_starts(T, ref::kAttnBlockS8, st.data());
    t.q_start = t.k_start = st.data();
    std::vector<uint8_t> sum(static_cast<size_t>(t.n_qt * t.n_kt), ref::kTileAll);
    t.summary = sum.data();
    std::vector<float> masked(static_cast<size_t>(T * D), kSentinel), vit(masked);
    run_ref_s8(t, whole(t), qkv, D, hd, 1, &masked);
    std::vector<float> sc(static_cast<size_t>(2 * T + hd + (T * hd + 1) / 2));
    ref::attention_head_s8(qkv.data(), 3 * D, qkv.data() + D, 3 * D, qkv.data() + 2 * D, 3 * D, T, T, hd,
                           1.0f / std::sqrt(static_cast<float>(hd)), sc.data(), vit.data(), D);
    for (size_t i = 0; i < masked.size(); ++i) ASSERT_EQ(masked[i], vit[i]) << "T " << T << " element " << i;
  }
}

// The decoder's own schedule (tiny: every set, 4 heads, every query tile; ecu: the scalar
// composite and the best set, one head, the first and last 8 query tiles — the CLS and scene
// groups, and view tokens — which keeps the scalar definition's T² work small under qemu),
// and the int8 definition close to the fp32 kernel on the same tiles.
TEST(DecoderAttentionS8, GemmPathMatchesTheDefinitionOnTheDecoderSchedule) {
  for (const char* name : {"tiny", "ecu"}) {
    const DecoderSchedule sch(name);
    const DecoderTiles& dt = sch.dt;
    const ref::MaskTiles t = dt.mask_tiles();
    const int64_t D = sch.c.dec_dim, hd = D / sch.c.dec_heads, T = t.nq;
    const bool tiny = name[0] == 't';
    const int heads = tiny ? 4 : 1;
    const std::vector<QtRange> qts = tiny ? whole(t) : std::vector<QtRange>{{0, 8}, {t.n_qt - 8, t.n_qt}};
    const std::vector<float> qkv = random_qkv(T, D, 11);
    std::vector<float> want;
    expect_gemm_s8_matches_ref(t, qts, qkv, D, hd, heads, dt.max_tile, &want, !tiny);
    std::vector<float> f32(want.size(), kSentinel);
    run_tiled_f32(t, qts, qkv, D, hd, heads, dt.max_tile, &f32);
    for (int64_t i = 0; i < T; ++i)
      for (int64_t d = heads * hd; d < D; ++d)
        ASSERT_EQ(want[static_cast<size_t>(i * D + d)], kSentinel) << "wrote past";
    const double rel = relative_rms(want, f32);
    std::printf("%s: int8 vs fp32 masked attention, relative rms error %.4f\n", name, rel);
    EXPECT_LT(rel, 0.05) << name;
  }
}

// Uniform tiles with none / all / mixed tiles and a query tile that sees nothing; tiles larger
// than kAttnBlockS8 (two query blocks in a tile); a key count that is not a multiple of 4.
TEST(DecoderAttentionS8, MixedTilesEmptyRowsAndLargeTiles) {
  for (int64_t tile : {24, 100}) {
    const int64_t T = 203, D = 32, hd = 16;
    const BlockMaskTiles b(T, tile);
    const ref::MaskTiles& t = b.t;
    ASSERT_GT(b.counts[ref::kTileMixed], 0);
    const std::vector<float> qkv = random_qkv(T, D, 13);
    std::vector<float> want;
    expect_gemm_s8_matches_ref(t, whole(t), qkv, D, hd, 2, tile, &want);
    for (int64_t i = 0; i < tile; ++i)
      for (int64_t d = 0; d < 2 * hd; ++d) ASSERT_EQ(want[static_cast<size_t>(i * D + d)], 0.0f) << "sees nothing";
    std::vector<float> f32(want.size(), kSentinel);
    run_tiled_f32(t, whole(t), qkv, D, hd, 2, tile, &f32);
    const double rel = relative_rms(want, f32);
    std::printf("tile %lld: int8 vs fp32, relative rms error %.4f\n", static_cast<long long>(tile), rel);
    EXPECT_LT(rel, 0.05);
  }
}

// Queries but no keys at all: zeros, from the definition and from every set.
TEST(DecoderAttentionS8, NoKeysGivesZeros) {
  const int64_t D = 16, hd = 16;
  int32_t qs[2] = {0, 5}, ks[1] = {0};
  ref::MaskTiles t;
  t.nq = 5, t.n_qt = 1, t.q_start = qs, t.k_start = ks;
  const std::vector<float> qkv = random_qkv(5, D, 1);
  std::vector<float> want;
  expect_gemm_s8_matches_ref(t, whole(t), qkv, D, hd, 1, 5, &want);
  for (float x : want) EXPECT_EQ(x, 0.0f);
}

// The values' quantisation into Vᵀ on every set against the reference, bit for bit: key
// counts around the 16-key transpose (none, tails), channel counts around the 16-channel
// slab, a row stride past hd, NaN and ±Inf values, an all-zero channel, a channel with an
// Inf (its scale Inf, its codes 0), and nothing written past Vᵀ.
TEST(DecoderAttentionS8, ValuesQuantisedIntoVtEqualTheReference) {
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int n_sets = kern::available_kernels(sets, kern::kMaxKernelSets);
  std::mt19937 rng(5);
  std::normal_distribution<float> nd;
  for (int64_t nk : {0, 1, 15, 16, 17, 40, 100})
    for (int64_t hd : {1, 3, 16, 17, 33, 64}) {
      const int64_t ldv = 3 * hd + 1;
      std::vector<float> v(static_cast<size_t>((nk + 1) * ldv));
      for (float& x : v) x = 3.0f * nd(rng);
      if (nk > 2 && hd > 2) {
        for (int64_t j = 0; j < nk; ++j) v[j * ldv + 1] = 0.0f;  // channel 1 all zero
        v[1 * ldv + 2] = INFINITY;                               // channel 2 has an Inf
        v[2 * ldv + 0] = NAN, v[0 * ldv + hd - 1] = -INFINITY;
      }
      const size_t n = static_cast<size_t>(hd * nk);
      std::vector<int8_t> want(n + 16, 77);
      std::vector<float> want_s(static_cast<size_t>(hd) + 1, 9.0f);
      ref::quantize_value_channels_s8(v.data(), ldv, nk, hd, want.data(), 1, nk, want_s.data());
      for (int s = 0; s < n_sets; ++s) {
        std::vector<int8_t> got(n + 16, 77);
        std::vector<float> got_s(static_cast<size_t>(hd) + 1, 9.0f);
        masked_quantize_values_s8(*sets[s], v.data(), ldv, nk, hd, got.data(), got_s.data());
        ASSERT_EQ(want, got) << sets[s]->name << " nk " << nk << " hd " << hd;
        ASSERT_EQ(0, std::memcmp(want_s.data(), got_s.data(), got_s.size() * sizeof(float)))
            << sets[s]->name << " scales, nk " << nk << " hd " << hd;
      }
    }
}

}  // namespace
}  // namespace dtrt
