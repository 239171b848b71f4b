// The tiled masked-attention kernel against its dense oracle
// (runtime/kernels/ref/masked_attention.h): random masks of several densities, fully
// masked rows, sizes that are not multiples of the tile, tiles of every shape, and the
// properties the decoder relies on (masked weights exactly 0, the summary changes the cost
// but never the result, permutation equivariance).
#include "runtime/kernels/ref/masked_attention.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

namespace dtrt {
namespace {

struct Problem {
  int64_t nq, nk, hd;
  std::vector<float> q, k, v;
  std::vector<uint8_t> mask;
};

Problem random_problem(int64_t nq, int64_t nk, int64_t hd, double density, uint32_t seed, float qk_scale = 1.0f) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> nd(0.0f, 1.0f);
  std::bernoulli_distribution bd(density);
  Problem p{nq, nk, hd, {}, {}, {}, {}};
  p.q.resize(static_cast<size_t>(nq * hd));
  p.k.resize(static_cast<size_t>(nk * hd));
  p.v.resize(static_cast<size_t>(nk * hd));
  p.mask.resize(static_cast<size_t>(nq * nk));
  for (float& x : p.q) x = nd(rng) * qk_scale;
  for (float& x : p.k) x = nd(rng) * qk_scale;
  for (float& x : p.v) x = nd(rng);
  for (uint8_t& m : p.mask) m = bd(rng) ? 1 : 0;
  return p;
}

struct Tiling {
  std::vector<int32_t> qs, ks;
  std::vector<uint8_t> summary;
  ref::MaskTiles t;
  int64_t counts[3];
};

Tiling tile(const Problem& p, int64_t tq, int64_t tk) {
  Tiling x;
  x.qs.resize(static_cast<size_t>(ref::tiles_for(p.nq, tq) + 1));
  x.ks.resize(static_cast<size_t>(ref::tiles_for(p.nk, tk) + 1));
  x.t.nq = p.nq, x.t.nk = p.nk;
  x.t.n_qt = ref::uniform_tile_starts(p.nq, tq, x.qs.data());
  x.t.n_kt = ref::uniform_tile_starts(p.nk, tk, x.ks.data());
  x.summary.resize(static_cast<size_t>(x.t.n_qt) * static_cast<size_t>(x.t.n_kt));
  ref::summarize_mask_tiles(p.mask.data(), p.nk, x.qs.data(), x.t.n_qt, x.ks.data(), x.t.n_kt, x.summary.data(),
                            x.counts);
  x.t.q_start = x.qs.data(), x.t.k_start = x.ks.data(), x.t.summary = x.summary.data();
  x.t.mask = p.mask.data(), x.t.ld_mask = p.nk;
  return x;
}

std::vector<float> run_tiled(const Problem& p, const ref::MaskTiles& t, int64_t tq, int64_t tk) {
  std::vector<float> out(static_cast<size_t>(p.nq * p.hd), -7.0f);
  std::vector<float> scratch(ref::masked_attention_scratch_floats(tq, tk, p.hd));
  ref::masked_attention_tiled_f32(p.q.data(), p.hd, p.k.data(), p.hd, p.v.data(), p.hd, p.hd,
                                  1.0f / std::sqrt(static_cast<float>(p.hd)), t, 0, t.n_qt, scratch.data(), out.data(),
                                  p.hd);
  return out;
}

std::vector<float> run_dense(const Problem& p) {
  std::vector<float> out(static_cast<size_t>(p.nq * p.hd), -7.0f), scores(static_cast<size_t>(p.nk) + 1);
  ref::masked_attention_dense_f32(p.q.data(), p.hd, p.k.data(), p.hd, p.v.data(), p.hd, p.nq, p.nk, p.hd,
                                  1.0f / std::sqrt(static_cast<float>(p.hd)), p.mask.data(), p.nk, scores.data(),
                                  out.data(), p.hd);
  return out;
}

float max_abs(const std::vector<float>& a) {
  float m = 0.0f;
  for (float x : a) m = std::fmax(m, std::fabs(x));
  return m;
}

// Outputs are convex combinations of v rows, so the error is measured against max|v|.
// rel 1e-5: fp32 sums of a few hundred terms, folded tile by tile.
void expect_close(const std::vector<float>& got, const std::vector<float>& want, float vmax, const char* what,
                  float rel = 1e-5f) {
  ASSERT_EQ(got.size(), want.size());
  float err = 0.0f;
  for (size_t i = 0; i < got.size(); ++i) {
    ASSERT_TRUE(std::isfinite(got[i])) << what << " element " << i;
    err = std::fmax(err, std::fabs(got[i] - want[i]));
  }
  EXPECT_LE(err, rel * vmax + 1e-7f) << what;
}

TEST(MaskedAttention, TiledMatchesDenseOnRandomMasks) {
  const double densities[] = {0.0, 0.1, 0.5, 1.0};
  struct Shape { int64_t nq, nk, hd; } shapes[] = {{1, 1, 1}, {7, 13, 3}, {64, 64, 16}, {65, 130, 8}, {100, 37, 64},
                                                  {129, 200, 5}};
  struct Tile { int64_t q, k; } tiles[] = {{64, 64}, {16, 8}, {1, 1}, {3, 50}, {256, 256}};
  uint32_t seed = 1;
  for (double d : densities)
    for (const Shape& s : shapes)
      for (const Tile& t : tiles) {
        const Problem p = random_problem(s.nq, s.nk, s.hd, d, seed++);
        Tiling x = tile(p, t.q, t.k);
        char what[160];
        std::snprintf(what, sizeof what, "density %.1f nq %lld nk %lld hd %lld tile %lldx%lld", d,
                      static_cast<long long>(s.nq), static_cast<long long>(s.nk), static_cast<long long>(s.hd),
                      static_cast<long long>(t.q), static_cast<long long>(t.k));
        expect_close(run_tiled(p, x.t, t.q, t.k), run_dense(p), max_abs(p.v), what);
        if (d == 0.0) {
          EXPECT_EQ(x.counts[ref::kTileNone], x.t.n_qt * x.t.n_kt) << what;
        }
        if (d == 1.0) {
          EXPECT_EQ(x.counts[ref::kTileAll], x.t.n_qt * x.t.n_kt) << what;
        }
      }
}

TEST(MaskedAttention, FullyMaskedRowsGiveZerosNotNaN) {
  Problem p = random_problem(70, 90, 8, 0.3, 5);
  const int64_t empty_rows[] = {0, 1, 33, 64, 69};  // first, inside and last tile
  for (int64_t r : empty_rows) std::memset(&p.mask[static_cast<size_t>(r * p.nk)], 0, static_cast<size_t>(p.nk));
  for (auto tq : {int64_t{64}, int64_t{7}}) {
    Tiling x = tile(p, tq, 16);
    const std::vector<float> got = run_tiled(p, x.t, tq, 16), want = run_dense(p);
    for (int64_t r : empty_rows)
      for (int64_t d = 0; d < p.hd; ++d) {
        EXPECT_EQ(got[static_cast<size_t>(r * p.hd + d)], 0.0f) << "row " << r;
        EXPECT_EQ(want[static_cast<size_t>(r * p.hd + d)], 0.0f) << "row " << r;
      }
    expect_close(got, want, max_abs(p.v), "with empty rows");
  }
  // Everything masked: all zeros, the tiled kernel and the dense oracle; and with a single
  // key (no other key to make the row's sum non-zero).
  for (int64_t nk : {int64_t{10}, int64_t{1}}) {
    Problem z = random_problem(10, nk, 4, 0.0, 6);
    Tiling x = tile(z, 4, 4);
    for (float o : run_tiled(z, x.t, 4, 4)) EXPECT_EQ(o, 0.0f) << "nk " << nk;
    for (float o : run_dense(z)) EXPECT_EQ(o, 0.0f) << "dense oracle, nk " << nk;
  }
}

// A masked pair contributes exactly nothing: keys that every query masks may hold NaN in
// k and v, and the result equals attention over the other keys alone.
TEST(MaskedAttention, MaskedKeysContributeExactlyNothing) {
  Problem p = random_problem(40, 60, 8, 0.6, 7);
  Problem kept = p;  // the same problem without keys 10..29
  kept.nk = 40;
  kept.k.clear(), kept.v.clear(), kept.mask.clear();
  for (int64_t j = 0; j < p.nk; ++j) {
    const bool dead = j >= 10 && j < 30;
    for (int64_t i = 0; i < p.nq; ++i)
      if (dead) p.mask[static_cast<size_t>(i * p.nk + j)] = 0;
    if (dead) {
      for (int64_t d = 0; d < p.hd; ++d) p.k[static_cast<size_t>(j * p.hd + d)] = p.v[static_cast<size_t>(j * p.hd + d)] = NAN;
      continue;
    }
    kept.k.insert(kept.k.end(), p.k.begin() + j * p.hd, p.k.begin() + (j + 1) * p.hd);
    kept.v.insert(kept.v.end(), p.v.begin() + j * p.hd, p.v.begin() + (j + 1) * p.hd);
  }
  for (int64_t i = 0; i < p.nq; ++i)
    for (int64_t j = 0; j < p.nk; ++j)
      if (j < 10 || j >= 30) kept.mask.push_back(p.mask[static_cast<size_t>(i * p.nk + j)]);
  for (auto tk : {int64_t{10}, int64_t{16}, int64_t{64}}) {  // dead keys in none tiles, and in mixed ones
    Tiling x = tile(p, 8, tk);
    expect_close(run_tiled(p, x.t, 8, tk), run_dense(kept), max_abs(kept.v), "NaN keys masked");
  }
}

// Summarising every tile as mixed must give bit-identical results: the summary may only
// change how much work is done.
TEST(MaskedAttention, SummaryChangesCostNotResult) {
  Problem p = random_problem(150, 170, 16, 0.5, 8);
  // Make the mask block-structured so that there are none, all and mixed tiles.
  for (int64_t i = 0; i < p.nq; ++i)
    for (int64_t j = 0; j < p.nk; ++j) {
      uint8_t& m = p.mask[static_cast<size_t>(i * p.nk + j)];
      if (i < 64 && j < 64) m = 0;
      else if (i >= 64 && j < 128) m = 1;
    }
  Tiling x = tile(p, 32, 32);
  EXPECT_GT(x.counts[ref::kTileNone], 0);
  EXPECT_GT(x.counts[ref::kTileAll], 0);
  EXPECT_GT(x.counts[ref::kTileMixed], 0);
  const std::vector<float> a = run_tiled(p, x.t, 32, 32);
  std::vector<uint8_t> mixed(x.summary.size(), ref::kTileMixed);
  ref::MaskTiles all_mixed = x.t;
  all_mixed.summary = mixed.data();
  const std::vector<float> b = run_tiled(p, all_mixed, 32, 32);
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(float)));
  expect_close(a, run_dense(p), max_abs(p.v), "block mask");
}

TEST(MaskedAttention, SummaryOfKnownTiles) {
  Problem p = random_problem(5, 7, 1, 1.0, 9);
  // Rows 0..1 allow keys 0..2 only; rows 2..4 allow everything except key 6 of row 4.
  for (int64_t i = 0; i < 5; ++i)
    for (int64_t j = 0; j < 7; ++j) p.mask[static_cast<size_t>(i * 7 + j)] = (i < 2 ? j < 3 : !(i == 4 && j == 6)) ? 1 : 0;
  const int32_t qs[] = {0, 2, 5}, ks[] = {0, 3, 6, 7};
  uint8_t summary[6];
  int64_t counts[3];
  ref::summarize_mask_tiles(p.mask.data(), 7, qs, 2, ks, 3, summary, counts);
  const uint8_t want[6] = {ref::kTileAll, ref::kTileNone, ref::kTileNone, ref::kTileAll, ref::kTileAll, ref::kTileMixed};
  for (int i = 0; i < 6; ++i) EXPECT_EQ(summary[i], want[i]) << "tile " << i;
  EXPECT_EQ(counts[ref::kTileNone], 2);
  EXPECT_EQ(counts[ref::kTileAll], 3);
  EXPECT_EQ(counts[ref::kTileMixed], 1);
}

// Attention is permutation-equivariant: permuting queries and keys (and the mask with
// them) permutes the output rows. This is what lets the decoder reorder its tokens.
TEST(MaskedAttention, PermutationEquivariant) {
  const Problem p = random_problem(90, 90, 8, 0.4, 10);
  std::vector<int64_t> perm(90);
  for (int64_t i = 0; i < 90; ++i) perm[static_cast<size_t>(i)] = (i * 37 + 11) % 90;  // 37 is coprime with 90
  Problem r = p;
  for (int64_t i = 0; i < 90; ++i) {
    const int64_t a = perm[static_cast<size_t>(i)];
    for (int64_t d = 0; d < 8; ++d) {
      r.q[static_cast<size_t>(i * 8 + d)] = p.q[static_cast<size_t>(a * 8 + d)];
      r.k[static_cast<size_t>(i * 8 + d)] = p.k[static_cast<size_t>(a * 8 + d)];
      r.v[static_cast<size_t>(i * 8 + d)] = p.v[static_cast<size_t>(a * 8 + d)];
    }
    for (int64_t j = 0; j < 90; ++j)
      r.mask[static_cast<size_t>(i * 90 + j)] = p.mask[static_cast<size_t>(a * 90 + perm[static_cast<size_t>(j)])];
  }
  Tiling xp = tile(p, 16, 16), xr = tile(r, 16, 16);
  const std::vector<float> op = run_tiled(p, xp.t, 16, 16), orr = run_tiled(r, xr.t, 16, 16);
  std::vector<float> back(op.size());
  for (int64_t i = 0; i < 90; ++i)
    for (int64_t d = 0; d < 8; ++d)
      back[static_cast<size_t>(perm[static_cast<size_t>(i)] * 8 + d)] = orr[static_cast<size_t>(i * 8 + d)];
  expect_close(back, op, max_abs(p.v), "permuted");
}

// Scores of several hundred (q·k large) must not overflow: the online softmax rescales.
// (s − max is rounded at |s| ≈ 500, ulp 3e-5: hence the looser bound.)
TEST(MaskedAttention, LargeScoresStayFinite) {
  const Problem p = random_problem(50, 300, 16, 0.7, 11, 12.0f);
  Tiling x = tile(p, 8, 32);
  expect_close(run_tiled(p, x.t, 8, 32), run_dense(p), max_abs(p.v), "large scores", 2e-4f);
}

}  // namespace
}  // namespace dtrt
