// Every branch of the fast kernels against the scalar references, on every set this CPU
// runs (x86: x86-avx2, x86-avx512; aarch64: arm-neon … arm-bf16, run under qemu-aarch64 by
// tests/aarch64/run.sh): the paths the whole-model goldens never reach. docs/testing.md lists
// each branch with the test here that reaches it. Tolerances as in gemm_simd_test.cc and
// msda_simd_test.cc (float sums in another order), stated per test.
//   - MSDA: the per-lane vector path (L·P ≤ 32) at every group shape (T < 8, 8 < T < 16,
//     T = 16, 16 < T < 32, T = 32), the per-tap path for L·P > 32 (33 and 36 = 4 levels × 9
//     points), head sizes 1…64 (1–4 vectors), > 64 (the reference fallback) and not a
//     multiple of 4 (NEON's fallback), accumulate on and off, taps on every border;
//   - softmax / exp rows on scores of magnitude 1e3–1e4 (the max subtraction matters),
//     −inf entries (exactly masked), tails and n < 16, zero rows;
//   - LayerNorm / GELU / add: tails, n < 16, zero sizes, constant rows, saturated erf;
//   - Linears and gemm_nn: strided weights (ldw > K), no bias, M = 0 and N = 0, misaligned
//     (odd-float offset) inputs and outputs.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "host/seeded_init.h"
#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/norm_act.h"
#include "tests/unit/aligned_buffer.h"

namespace dtrt {
namespace {

std::vector<const kern::KernelSet*> fast() {
  const kern::KernelSet* all[kern::kMaxKernelSets];
  const int n = kern::available_kernels(all, kern::kMaxKernelSets);
  std::vector<const kern::KernelSet*> out;
  for (int i = 0; i < n; ++i)
    if (all[i] != kern::scalar_kernels()) out.push_back(all[i]);
  return out;
}
#define FAST_OR_SKIP(var)                                  \
  const std::vector<const kern::KernelSet*> var = fast(); \
  if (var.empty()) GTEST_SKIP() << "no fast kernel set on this CPU (scalar only)"

std::vector<float> rnd(SplitMix64* r, size_t n, float lo = -1.0f, float hi = 1.0f) {
  std::vector<float> v(n);
  for (float& x : v) x = r->uniform(lo, hi);
  return v;
}

// ---------------------------------------------------------------------------------------------
// Multi-scale deformable attention.

struct MsdaCase {
  int L, P;
  int64_t hd;
};

void check_msda(const kern::KernelSet& ks, const MsdaCase& cs, SplitMix64* r) {
  // Levels: odd sizes, a 1×1 level and a 1-row level (W = 1 / H = 1 borders).
  const int32_t all_hw[10] = {7, 13, 4, 6, 1, 5, 2, 3, 1, 1};
  int32_t hw[10];
  int64_t start[5], keys = 0;
  for (int l = 0; l < cs.L; ++l) {
    hw[2 * l] = all_hw[2 * l], hw[2 * l + 1] = all_hw[2 * l + 1];
    start[l] = keys;
    keys += static_cast<int64_t>(hw[2 * l]) * hw[2 * l + 1];
  }
  const ref::MsdaLevels lv{cs.L, hw, start};
  const int64_t H = 2, nq = 5, hd = cs.hd, C = H * hd, T = static_cast<int64_t>(cs.L) * cs.P;
  auto vhm = rnd(r, static_cast<size_t>(keys * C));
  std::vector<float> loc(static_cast<size_t>(nq * H * T * 2)), aw(static_cast<size_t>(nq * H * T));
  for (size_t i = 0; i < loc.size(); ++i) {
    const uint64_t kind = r->next() % 10;
    // inside, exactly on 0 / 1, just outside (one corner in), far outside, and the
    // half-pixel borders of a level (px = -1 and px = W - 1 exactly: the strict range test)
    loc[i] = kind == 0   ? r->uniform(-3, 4)
             : kind == 1 ? (r->next() % 2 ? 0.0f : 1.0f)
             : kind == 2 ? (r->next() % 2 ? -0.01f : 1.01f)
                         : r->uniform(-0.1f, 1.1f);
  }
  for (float& x : aw) x = r->uniform(0, 1);
  double mag = 0;
  for (float x : aw) mag += x;
  for (bool acc : {false, true}) {
    std::vector<float> a(static_cast<size_t>(nq * C), 0.25f), b(static_cast<size_t>(nq * C), 0.25f);
    ref::msda_hm_f32(vhm.data(), keys, lv, H, hd, loc.data(), aw.data(), nq, cs.P, a.data(), acc);
    ks.msda_hm_f32(vhm.data(), keys, lv, H, hd, loc.data(), aw.data(), nq, cs.P, b.data(), acc);
    for (size_t i = 0; i < a.size(); ++i)
      ASSERT_NEAR(b[i], a[i], 1e-5 * mag + 1e-7)
          << ks.name << " L " << cs.L << " P " << cs.P << " (L·P " << T << ") hd " << hd << " accumulate " << acc
          << " at " << i;
  }
}

TEST(KernelBranches, MsdaEveryPathAndHeadSize) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{41};
  // L·P: 1, 6 (< 8), 10 (8..16), 16, 20 (16..32), 32 (the last vector-path size), 33, 36 (the
  // per-tap path, > 32: 4 levels × 9 points), 45 (5 levels × 9).
  const MsdaCase shapes[] = {{1, 1, 0}, {2, 3, 0}, {2, 5, 0}, {4, 4, 0}, {4, 5, 0},
                             {4, 8, 0}, {3, 11, 0}, {4, 9, 0}, {5, 9, 0}};
  for (const kern::KernelSet* ks : sets)
    for (MsdaCase cs : shapes)
      for (int64_t hd : {1, 3, 4, 16, 17, 32, 33, 48, 50, 64, 65, 96}) {
        cs.hd = hd;
        check_msda(*ks, cs, &r);
        if (HasFatalFailure()) return;
      }
}

// A tap exactly on the bilinear midpoint between two keys of different values: a kernel that
// swaps the x and y corner weights (or uses 1 − a for a) gives another value.
TEST(KernelBranches, MsdaBilinearWeightsAreNotSymmetric) {
  FAST_OR_SKIP(sets);
  const int32_t hw[2] = {4, 4};
  const int64_t start[1] = {0};
  const ref::MsdaLevels lv{1, hw, start};
  for (int P : {1, 9, 33}) {  // the vector path, and the per-tap path (L·P = 33 > 32)
    const int64_t hd = 16, keys = 16;
    std::vector<float> v(static_cast<size_t>(keys * hd));
    for (int64_t k = 0; k < keys; ++k)
      for (int64_t d = 0; d < hd; ++d) v[static_cast<size_t>(k * hd + d)] = static_cast<float>(k % 4) + 10.0f * static_cast<float>(k / 4);
    std::vector<float> loc(static_cast<size_t>(2 * P)), aw(static_cast<size_t>(P), 0.0f);
    for (int p = 0; p < P; ++p) loc[2 * p] = 0.30f, loc[2 * p + 1] = 0.55f;  // px = 0.7, py = 1.7
    aw[0] = 1.0f;
    std::vector<float> a(hd), b(hd);
    ref::msda_hm_f32(v.data(), keys, lv, 1, hd, loc.data(), aw.data(), 1, P, a.data(), false);
    // x + 10 y at (0.7, 1.7) = 17.7: the reference is bilinear.
    ASSERT_NEAR(a[0], 17.7f, 1e-4f);
    for (const kern::KernelSet* ks : sets) {
      ks->msda_hm_f32(v.data(), keys, lv, 1, hd, loc.data(), aw.data(), 1, P, b.data(), false);
      for (int64_t d = 0; d < hd; ++d) ASSERT_NEAR(b[d], a[d], 1e-4f) << ks->name << " P " << P;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Softmax and row exponentials.

// Rows of scores: magnitude 1e3–1e4, near-ties at 1e4, −inf entries, and moderate ones.
// A masked row keeps one finite score: a row of −inf only is outside softmax's contract (the
// reference gives NaN; the callers never pass one: the decoder's fully masked rows give zeros
// before any softmax, tests/unit/decoder_attention_test.cc, masked_attention_test.cc).
std::vector<float> extreme_rows(SplitMix64* r, int64_t rows, int64_t n, int64_t ld) {
  std::vector<float> x(static_cast<size_t>(rows * ld), 12345.0f);  // the gaps between rows: must stay
  for (int64_t i = 0; i < rows; ++i)
    for (int64_t j = 0; j < n; ++j) {
      float& e = x[static_cast<size_t>(i * ld + j)];
      switch (i % 5) {
        case 0: e = r->uniform(-1e4f, 1e4f); break;           // one dominant score
        case 1: e = 1e4f - r->uniform(0.0f, 20.0f); break;    // near-ties far from 0
        case 2: e = -3e3f + r->uniform(-8.0f, 8.0f); break;   // all large and negative
        case 3: e = j > 0 && r->next() % 3 == 0 ? -INFINITY : 1e3f + r->uniform(-5.0f, 5.0f); break;  // masked entries
        default: e = r->uniform(-30.0f, 30.0f); break;
      }
    }
  return x;
}

TEST(KernelBranches, SoftmaxOnLargeAndMaskedScores) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{42};
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {1, 2, 15, 16, 17, 31, 33, 100})
      for (float scale : {1.0f, 0.125f, 0.17f}) {
        const int64_t rows = 10, ld = n + 3;
        auto x = extreme_rows(&r, rows, n, ld);
        std::vector<float> a = x, b = x;
        kern::scalar_kernels()->softmax_f32(a.data(), rows, n, ld, scale);
        ks->softmax_f32(b.data(), rows, n, ld, scale);
        for (int64_t i = 0; i < rows; ++i) {
          // The fast kernels may fuse x·scale − max (one rounding less than the reference):
          // with scale not a power of two, |Δexponent| ≤ ulp(max|x·scale|), so the relative
          // tolerance grows with the scores' magnitude.
          float mx = 0.0f;
          for (int64_t j = 0; j < n; ++j) {
            const float v = std::fabs(x[static_cast<size_t>(i * ld + j)] * scale);
            if (std::isfinite(v)) mx = std::max(mx, v);
          }
          const bool exact_scale = scale == 1.0f || scale == 0.125f;  // x·scale exact: no extra rounding
          const double rel = 2e-6 + (exact_scale ? 0.0 : 2.0 * mx * 0x1p-24);
          double sum = 0;
          for (int64_t j = 0; j < n; ++j) {
            const size_t k = static_cast<size_t>(i * ld + j);
            ASSERT_TRUE(std::isfinite(b[k])) << ks->name << " n " << n << " row " << i;
            ASSERT_NEAR(b[k], a[k], rel * a[k] + 1e-9) << ks->name << " n " << n << " row " << i << " scale " << scale;
            if (x[k] == -INFINITY) {
              ASSERT_LT(b[k], 1e-30f) << "a masked score must get probability 0";
            }
            sum += b[k];
          }
          ASSERT_NEAR(sum, 1.0, 1e-5) << ks->name;
          for (int64_t j = n; j < ld && i + 1 < rows; ++j) ASSERT_EQ(b[static_cast<size_t>(i * ld + j)], 12345.0f);
        }
      }
}

// Short rows end to end (ld = n: the deformable attentions' weights, rows of 4 and 32), which
// x86-avx512 packs 16 / n to a vector: the same bits as the same rows apart (ld = n + 3, one
// row at a time), for every row count around the packing (whole vectors and a tail), the
// extreme and masked rows above, and within the reference's tolerance.
TEST(KernelBranches, SoftmaxOfContiguousShortRowsEqualsThemApart) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{45};
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {1, 2, 3, 4, 8, 16, 32})
      for (int64_t rows : {1, 3, 4, 5, 8, 9, 17, 40})
        for (float scale : {1.0f, 0.17f}) {
          const int64_t ld = n + 3;
          const std::vector<float> apart = extreme_rows(&r, rows, n, ld);
          std::vector<float> joined(static_cast<size_t>(rows * n) + 1, 12345.0f);
          for (int64_t i = 0; i < rows; ++i)
            for (int64_t j = 0; j < n; ++j) joined[static_cast<size_t>(i * n + j)] = apart[static_cast<size_t>(i * ld + j)];
          std::vector<float> a = apart, b = joined, c = joined;
          ks->softmax_f32(a.data(), rows, n, ld, scale);
          ks->softmax_f32(b.data(), rows, n, n, scale);
          kern::scalar_kernels()->softmax_f32(c.data(), rows, n, n, scale);
          for (int64_t i = 0; i < rows; ++i)
            for (int64_t j = 0; j < n; ++j) {
              const float got = b[static_cast<size_t>(i * n + j)], want = c[static_cast<size_t>(i * n + j)];
              ASSERT_EQ(std::memcmp(&got, &a[static_cast<size_t>(i * ld + j)], sizeof got), 0)
                  << ks->name << " n " << n << " rows " << rows << " row " << i << " scale " << scale;
              float mx = 0.0f;  // the tolerance of SoftmaxOnLargeAndMaskedScores
              for (int64_t k = 0; k < n; ++k) {
                const float v = std::fabs(joined[static_cast<size_t>(i * n + k)] * scale);
                if (std::isfinite(v)) mx = std::max(mx, v);
              }
              const double rel = 2e-6 + (scale == 1.0f ? 0.0 : 2.0 * mx * 0x1p-24);
              ASSERT_NEAR(got, want, rel * want + 1e-9) << ks->name << " n " << n << " row " << i;
            }
          ASSERT_EQ(b.back(), 12345.0f) << ks->name << " wrote past the rows";
        }
}

TEST(KernelBranches, ExpRowsOnLargeAndMaskedScores) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{43};
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {0, 1, 2, 15, 16, 17, 33, 100})
      for (float scale : {1.0f, 0.125f}) {
        const int64_t rows = 10, ld = n + 3;
        auto x = extreme_rows(&r, rows, n, ld);
        std::vector<float> a = x, b = x;
        ref::exp_rows_f32(a.data(), rows, n, ld, scale);
        ks->exp_rows_f32(b.data(), rows, n, ld, scale);
        for (size_t k = 0; k < a.size(); ++k) {
          const int64_t j = static_cast<int64_t>(k) % ld;
          if (j >= n) {
            ASSERT_EQ(b[k], x[k]) << ks->name << " wrote past n = " << n;
            continue;
          }
          ASSERT_TRUE(std::isfinite(b[k])) << ks->name;
          ASSERT_NEAR(b[k], a[k], 3e-7f * a[k] + 1e-30f) << ks->name << " n " << n << " at " << k;
        }
      }
}

// The int8 attentions' exponentials (KernelSet::exp_probs_rows_f32) on the same extreme rows
// and on negative, zero and ordinary scales: within 1e-5 relative of std::exp (2^-126 is the
// floor: −∞ and NaN give at most that), exactly 1 at each row's maximum, never past n.
TEST(KernelBranches, ExpProbsRowsWithinWhatAnInt8ProbabilityResolves) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{45};
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {0, 1, 2, 15, 16, 17, 33, 100, 704})
      for (float scale : {1.0f, 0.125f, 0.17f, -0.5f, 0.0f}) {
        const int64_t rows = 10, ld = n + 3;
        auto x = extreme_rows(&r, rows, n, ld);
        if (scale <= 0.0f)  // −∞·scale would be +∞ or NaN: these scales get finite rows
          for (float& v : x)
            if (std::isinf(v)) v = -7.0f;
        std::vector<float> a = x, b = x;
        ref::exp_rows_f32(a.data(), rows, n, ld, scale);
        ks->exp_probs_rows_f32(b.data(), rows, n, ld, scale);
        for (int64_t i = 0; i < rows; ++i) {
          float mx = 0.0f;
          for (int64_t j = 0; j < ld; ++j) {
            const size_t k = static_cast<size_t>(i * ld + j);
            if (j >= n) {
              if (i + 1 < rows) {
                ASSERT_EQ(b[k], x[k]) << ks->name << " wrote past n = " << n;
              }
              continue;
            }
            ASSERT_NEAR(b[k], a[k], 1e-5f * a[k] + 0x1p-126f) << ks->name << " n " << n << " scale " << scale;
            mx = b[k] > mx ? b[k] : mx;
          }
          if (n > 0) {
            ASSERT_EQ(mx, 1.0f) << ks->name << " row " << i << ": its maximum's e";
          }
        }
      }
}

// A negative or zero scale (the kernels' contract allows any finite scale): the row maximum
// is that of x·scale, over the row's own lanes. Finite scores only (−inf·scale would be +inf).
TEST(KernelBranches, SoftmaxAndExpRowsWithANegativeOrZeroScale) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{44};
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {1, 2, 15, 16, 17, 33, 100})
      for (float scale : {-1.0f, -0.17f, 0.0f}) {
        const int64_t rows = 6, ld = n + 3;
        std::vector<float> x(static_cast<size_t>(rows * ld), 12345.0f);
        for (int64_t i = 0; i < rows; ++i)
          for (int64_t j = 0; j < n; ++j) x[static_cast<size_t>(i * ld + j)] = r.uniform(-20.0f, 20.0f);
        std::vector<float> a = x, b = x, c = x, d = x;
        kern::scalar_kernels()->softmax_f32(a.data(), rows, n, ld, scale);
        ks->softmax_f32(b.data(), rows, n, ld, scale);
        ref::exp_rows_f32(c.data(), rows, n, ld, scale);
        ks->exp_rows_f32(d.data(), rows, n, ld, scale);
        for (size_t k = 0; k < a.size(); ++k) {
          if (static_cast<int64_t>(k) % ld >= n) {
            ASSERT_EQ(b[k], 12345.0f) << ks->name << " softmax wrote past n";
            ASSERT_EQ(d[k], 12345.0f) << ks->name << " exp rows wrote past n";
            continue;
          }
          // Scores up to 20: the fused x·scale − max may differ by ulp(20) in the exponent.
          ASSERT_NEAR(b[k], a[k], (2e-6 + 40.0 * 0x1p-24) * a[k] + 1e-9)
              << ks->name << " softmax n " << n << " scale " << scale << " at " << k;
          // The vector exp against std::exp: a few ulp over x·scale − max down to −14.
          ASSERT_NEAR(d[k], c[k], 1e-6f * c[k] + 1e-30f) << ks->name << " exp rows n " << n << " scale " << scale;
        }
      }
}

// Row quantisation on a rounding boundary: q = round(x · (1 / (max/127))). For this row
// maximum 1/(m/127) and 127/m are different floats, and x · each rounds to a different
// integer (2 vs 1): a kernel that computes its inverse scale the other way is not bit-exact.
TEST(KernelBranches, QuantizeRowsS8OnARoundingBoundary) {
  FAST_OR_SKIP(sets);
  auto from_bits = [](uint32_t u) {
    float f;
    std::memcpy(&f, &u, 4);
    return f;
  };
  const float m = from_bits(1081376603u), x = from_bits(1027133734u);  // 3.8202732, 0.045121334
  ASSERT_NE(1.0f / (m / 127.0f), 127.0f / m) << "the probe needs the two inverses to differ";
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {2, 16, 17, 33}) {
      std::vector<float> row(static_cast<size_t>(n), 0.01f);
      row[0] = m, row[static_cast<size_t>(n - 1)] = x;
      std::vector<int8_t> q0(static_cast<size_t>(n)), q1(static_cast<size_t>(n));
      float s0, s1;
      ref::quantize_rows_s8(row.data(), 1, n, n, q0.data(), n, &s0);
      ks->quantize_rows_s8(row.data(), 1, n, n, q1.data(), n, &s1);
      ASSERT_EQ(q0[static_cast<size_t>(n - 1)], 2) << "the reference: round(x / (m / 127)) = 2";
      ASSERT_EQ(q1, q0) << ks->name << " n " << n;
      ASSERT_EQ(std::memcmp(&s0, &s1, 4), 0) << ks->name;
    }
}

// ---------------------------------------------------------------------------------------------
// LayerNorm, GELU, add.

TEST(KernelBranches, RowKernelsTailsAndSpecialRows) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{44};
  for (const kern::KernelSet* ks : sets) {
    for (int64_t C : {1, 2, 15, 16, 17, 47, 48, 49}) {
      const int64_t rows = 4;
      auto x = rnd(&r, static_cast<size_t>(rows * C), -3.0f, 3.0f);
      for (int64_t c = 0; c < C; ++c) x[static_cast<size_t>(C + c)] = 2.5f;                 // a constant row: var 0
      for (int64_t c = 0; c < C; ++c) x[static_cast<size_t>(2 * C + c)] += 100.0f;           // an offset row
      auto g = rnd(&r, static_cast<size_t>(C), 0.5f, 1.5f), bt = rnd(&r, static_cast<size_t>(C));
      std::vector<float> a(x.size() + 1, 9.0f), b(x.size() + 1, 9.0f);
      ref::layernorm_f32(x.data(), rows, C, g.data(), bt.data(), 1e-5f, a.data());
      ks->layernorm_f32(x.data(), rows, C, g.data(), bt.data(), 1e-5f, b.data());
      for (size_t i = 0; i < x.size(); ++i) ASSERT_NEAR(b[i], a[i], 5e-5) << ks->name << " C " << C << " at " << i;
      ASSERT_EQ(b[x.size()], 9.0f) << ks->name << " LayerNorm wrote past the rows";
    }
    for (int64_t n : {0, 1, 15, 16, 17, 33}) {
      std::vector<float> v = rnd(&r, static_cast<size_t>(n) + 1, -8.0f, 8.0f);
      if (n >= 6) v[0] = 0.0f, v[1] = 30.0f, v[2] = -30.0f, v[3] = 1e-20f, v[4] = 6.0f, v[5] = -6.0f;  // saturated erf
      v[static_cast<size_t>(n)] = 77.0f;
      std::vector<float> a = v, b = v;
      ref::gelu_f32(a.data(), n);
      ks->gelu_f32(b.data(), n);
      for (int64_t i = 0; i < n; ++i) ASSERT_NEAR(b[i], a[i], 4e-7 * (1 + std::fabs(v[i]))) << ks->name << " n " << n;
      ASSERT_EQ(b[static_cast<size_t>(n)], 77.0f) << ks->name << " GELU wrote past n";
      // add: exact, odd offsets (misaligned vectors), nothing written past n.
      std::vector<float> p = rnd(&r, static_cast<size_t>(n) + 2), q = rnd(&r, static_cast<size_t>(n) + 2);
      std::vector<float> y(static_cast<size_t>(n) + 2, 5.0f);
      ks->add_f32(p.data() + 1, q.data() + 1, y.data() + 1, n);
      ASSERT_EQ(y[0], 5.0f);
      ASSERT_EQ(y[static_cast<size_t>(n) + 1], 5.0f) << ks->name << " add wrote past n";
      for (int64_t i = 1; i <= n; ++i) ASSERT_EQ(y[static_cast<size_t>(i)], p[static_cast<size_t>(i)] + q[static_cast<size_t>(i)]);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Linears and gemm_nn: strided weights, no bias, empty shapes, misaligned pointers.

TEST(KernelBranches, LinearF32StridedWeightsNoBiasMisaligned) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{45};
  struct S {
    int64_t M, K, N, ldw_extra;
  };
  const S shapes[] = {{1, 1, 1, 1}, {5, 9, 16, 3}, {17, 33, 13, 7}, {64, 40, 17, 1}, {70, 16, 33, 16}, {130, 7, 5, 2}};
  for (const kern::KernelSet* ks : sets)
    for (const S& s : shapes)
      for (bool bias : {false, true}) {
        const int64_t ldx = s.K + 1, ldw = s.K + s.ldw_extra, ldy = s.N + 1;
        // +1 float: x, w, bias and y all start off a 16-byte boundary.
        auto x = rnd(&r, static_cast<size_t>(s.M * ldx + 1)), w = rnd(&r, static_cast<size_t>(s.N * ldw + 1));
        auto bv = rnd(&r, static_cast<size_t>(s.N + 1));
        std::vector<float> wd(static_cast<size_t>(s.N * s.K));  // dense copy for the reference
        for (int64_t n = 0; n < s.N; ++n)
          for (int64_t k = 0; k < s.K; ++k) wd[static_cast<size_t>(n * s.K + k)] = w[static_cast<size_t>(1 + n * ldw + k)];
        std::vector<float> zero(static_cast<size_t>(s.N), 0.0f);
        std::vector<float> y0(static_cast<size_t>(s.M * ldy + 1), -7.0f), y1 = y0;
        AlignedBuffer pack(kern::linear_pack_bytes(s.K));
        ref::linear_act_f32(x.data() + 1, s.M, s.K, ldx, wd.data(), bias ? bv.data() + 1 : zero.data(), s.N,
                            y0.data() + 1, ldy, ref::Act::kNone);
        ks->linear_f32(x.data() + 1, s.M, s.K, ldx, w.data() + 1, ldw, bias ? bv.data() + 1 : nullptr, s.N,
                       y1.data() + 1, ldy, ref::Act::kNone, pack.p);
        for (size_t i = 0; i < y0.size(); ++i) {
          const int64_t n = (static_cast<int64_t>(i) - 1) % ldy;
          if (i == 0 || n >= s.N) {
            ASSERT_EQ(y1[i], -7.0f) << ks->name << " wrote outside the output";
            continue;
          }
          const int64_t m = (static_cast<int64_t>(i) - 1) / ldy;
          double mag = bias ? std::fabs(bv[static_cast<size_t>(n + 1)]) : 0.0;
          for (int64_t k = 0; k < s.K; ++k)
            mag += std::fabs(x[static_cast<size_t>(1 + m * ldx + k)] * wd[static_cast<size_t>(n * s.K + k)]);
          ASSERT_NEAR(y1[i], y0[i], 1e-5 * mag + 1e-7)
              << ks->name << " M" << s.M << " K" << s.K << " N" << s.N << " ldw " << ldw << " bias " << bias;
        }
      }
}

TEST(KernelBranches, EmptyShapesWriteNothing) {
  FAST_OR_SKIP(sets);
  SplitMix64 r{46};
  for (const kern::KernelSet* ks : sets)
    for (int64_t M : {0, 3})
      for (int64_t N : {0, 5}) {
        if (M && N) continue;
        const int64_t K = 8;
        auto x = rnd(&r, static_cast<size_t>(3 * K)), w = rnd(&r, static_cast<size_t>(5 * K)), b = rnd(&r, 5);
        std::vector<uint16_t> wb(w.size());
        for (size_t i = 0; i < w.size(); ++i) wb[i] = f32_to_bf16(w[i]);
        std::vector<int8_t> wq(w.size(), 1);
        std::vector<float> deq(5, 0.01f);
        std::vector<int32_t> ws(5, static_cast<int32_t>(K));
        std::vector<float> y(16, 3.0f);
        AlignedBuffer pack(kern::linear_pack_bytes(K));
        ks->linear_f32(x.data(), M, K, K, w.data(), K, b.data(), N, y.data(), 5, ref::Act::kNone, pack.p);
        ks->linear_bf16(x.data(), M, K, K, wb.data(), b.data(), N, y.data(), 5, ref::Act::kNone, pack.p);
        ks->linear_s8(x.data(), M, K, K, 0.01f, wq.data(), deq.data(), ws.data(), b.data(), N, y.data(), 5,
                      ref::Act::kNone, nullptr, 1.0f, pack.p);
        ks->gemm_nn_f32(x.data(), M, K, K, w.data(), 5, N, y.data(), 5);
        ks->softmax_f32(y.data(), M, N, 5, 1.0f);
        ks->exp_rows_f32(y.data(), M, N, 5, 1.0f);
        ks->exp_probs_rows_f32(y.data(), M, N, 5, 1.0f);
        for (float v : y) ASSERT_EQ(v, 3.0f) << ks->name << " M " << M << " N " << N;
      }
}

}  // namespace
}  // namespace dtrt
