// Every fast kernel set the CPU runs (kern::available_kernels: x86-avx2 / x86-avx512,
// arm-neon / dotprod / i8mm / bf16) against the scalar references, on random shapes with
// odd sizes and tails. int8: bit-exact (int32 core and the fused fp32 / requantised int8 epilogue).
// Float paths: |fast − ref| ≤ tol·(Σ_k |x_k·w_k| + |bias|) per output, tol stated per test
// (fp32 1e-5, bf16 1e-5 on top of the shared bf16 rounding of the inputs).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "host/seeded_init.h"
#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/attention.h"
#include "runtime/kernels/ref/norm_act.h"
#include "tests/unit/aligned_buffer.h"

namespace dtrt {
namespace {

std::vector<const kern::KernelSet*> fast_sets() {
  const kern::KernelSet* all[kern::kMaxKernelSets];
  const int n = kern::available_kernels(all, kern::kMaxKernelSets);
  std::vector<const kern::KernelSet*> out;
  for (int i = 0; i < n; ++i)
    if (all[i] != kern::scalar_kernels()) out.push_back(all[i]);
  static bool printed = false;
  if (!printed) {
    printed = true;
    std::printf("[ kernels ] cpu: %s; fast sets tested:", kern::cpu_features());
    for (auto* k : out) std::printf(" %s", k->name);
    std::printf("%s\n", out.empty() ? " none (scalar only)" : "");
  }
  return out;
}

// The fast sets of this CPU, or the test is reported SKIPPED (never a vacuous pass) on a
// machine that runs only the scalar set.
#define FAST_SETS_OR_SKIP(var)                                                       \
  const std::vector<const kern::KernelSet*> var = fast_sets();                       \
  if (var.empty()) GTEST_SKIP() << "no fast kernel set on this CPU (scalar only)"

std::vector<float> rnd(SplitMix64* r, size_t n, float lo = -1.0f, float hi = 1.0f) {
  std::vector<float> v(n);
  for (float& x : v) x = r->uniform(lo, hi);
  return v;
}

struct Shape {
  int64_t M, K, N;
};
const Shape kShapes[] = {{1, 1, 1},   {3, 5, 7},     {16, 16, 12},  {17, 33, 13}, {31, 64, 25},
                         {64, 96, 24}, {65, 130, 37}, {100, 257, 50}, {7, 384, 1}, {130, 7, 70}};

// A random int8 Linear of N × K: its weights (quantised with the int8 weight rule), the
// dequantisation scales for input scale in_scale and the row sums the kernels take.
struct S8Weights {
  std::vector<int8_t> w;
  std::vector<float> deq;
  std::vector<int32_t> wsum;
  S8Weights(SplitMix64* r, const Shape& s, float in_scale) : w(s.N * s.K), deq(s.N), wsum(s.N) {
    auto wf = rnd(r, s.N * s.K);
    std::vector<float> ws(s.N);
    ref::quantize_weight_s8(wf.data(), s.N, s.K, w.data(), ws.data());
    for (int64_t n = 0; n < s.N; ++n) deq[n] = in_scale * ws[n];
    ref::weight_row_sums_s8(w.data(), s.N, s.K, wsum.data());
  }
};

TEST(GemmSimd, LinearF32MatchesReference) {
  SplitMix64 r{1};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (const Shape& s : kShapes)
      for (int act = 0; act < 2; ++act) {
        const int64_t ldx = s.K + 3, ldy = s.N + 2;
        auto x = rnd(&r, s.M * ldx), w = rnd(&r, s.N * s.K), b = rnd(&r, s.N);
        std::vector<float> y0(s.M * ldy, -7.0f), y1(s.M * ldy, -7.0f);
        AlignedBuffer pack(kern::linear_pack_bytes(s.K));
        ref::linear_act_f32(x.data(), s.M, s.K, ldx, w.data(), b.data(), s.N, y0.data(), ldy, ref::Act(act));
        ks->linear_f32(x.data(), s.M, s.K, ldx, w.data(), s.K, b.data(), s.N, y1.data(), ldy, ref::Act(act), pack.p);
        for (int64_t m = 0; m < s.M; ++m)
          for (int64_t n = 0; n < ldy; ++n) {
            const size_t i = m * ldy + n;
            if (n >= s.N) {
              ASSERT_EQ(y1[i], -7.0f) << ks->name << " wrote past N";
              continue;
            }
            double mag = std::fabs(b[n]);
            for (int64_t k = 0; k < s.K; ++k) mag += std::fabs(x[m * ldx + k] * w[n * s.K + k]);
            ASSERT_NEAR(y1[i], y0[i], 1e-5 * mag + 1e-7) << ks->name << " M" << s.M << " K" << s.K << " N" << s.N;
          }
      }
}

TEST(GemmSimd, LinearBf16MatchesReference) {
  SplitMix64 r{2};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (const Shape& s : kShapes) {
      const int64_t ldx = s.K, ldy = s.N;
      auto x = rnd(&r, s.M * ldx), wf = rnd(&r, s.N * s.K), b = rnd(&r, s.N);
      std::vector<uint16_t> w(wf.size());
      for (size_t i = 0; i < w.size(); ++i) w[i] = f32_to_bf16(wf[i]);
      std::vector<float> y0(s.M * ldy), y1(s.M * ldy);
      AlignedBuffer pack(kern::linear_pack_bytes(s.K));
      ref::linear_bf16(x.data(), s.M, s.K, ldx, w.data(), b.data(), s.N, y0.data(), ldy, ref::Act::kRelu);
      ks->linear_bf16(x.data(), s.M, s.K, ldx, w.data(), b.data(), s.N, y1.data(), ldy, ref::Act::kRelu, pack.p);
      for (int64_t m = 0; m < s.M; ++m)
        for (int64_t n = 0; n < s.N; ++n) {
          double mag = std::fabs(b[n]);
          for (int64_t k = 0; k < s.K; ++k) mag += std::fabs(x[m * ldx + k] * wf[n * s.K + k]);
          ASSERT_NEAR(y1[m * ldy + n], y0[m * ldy + n], 1e-5 * mag + 1e-7)
              << ks->name << " M" << s.M << " K" << s.K << " N" << s.N;
        }
    }
}

TEST(GemmSimd, LinearS8BitExact) {
  SplitMix64 r{3};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (const Shape& s : kShapes)
      for (int mode = 0; mode < 3; ++mode) {  // 0: fp32 out, 1: fp32 + ReLU, 2: int8 out
        const int64_t ldx = s.K + 1, ldy = s.N + 3;
        auto x = rnd(&r, s.M * ldx, -3.0f, 3.0f);
        const float in_scale = 2.5f / 127.0f;
        const S8Weights sw(&r, s, in_scale);
        const std::vector<int8_t>& w = sw.w;
        const std::vector<float>& deq = sw.deq;
        const std::vector<int32_t>& wsum = sw.wsum;
        auto b = rnd(&r, s.N);
        x[0] = 1e9f;  // clamps
        if (x.size() > 2) x[2] = -INFINITY;
        std::vector<float> y0(s.M * ldy, 5.0f), y1(s.M * ldy, 5.0f);
        std::vector<int8_t> q0(s.M * ldy, 9), q1(s.M * ldy, 9);
        AlignedBuffer pack(kern::linear_pack_bytes(s.K));
        const ref::Act act = mode == 1 ? ref::Act::kRelu : ref::Act::kNone;
        int8_t* yq0 = mode == 2 ? q0.data() : nullptr;
        int8_t* yq1 = mode == 2 ? q1.data() : nullptr;
        ref::linear_s8(x.data(), s.M, s.K, ldx, in_scale, w.data(), deq.data(), b.data(), s.N, y0.data(), ldy, act,
                       yq0, 20.0f);
        ks->linear_s8(x.data(), s.M, s.K, ldx, in_scale, w.data(), deq.data(), wsum.data(), b.data(), s.N, y1.data(),
                      ldy, act, yq1, 20.0f, pack.p);
        ASSERT_EQ(0, std::memcmp(y0.data(), y1.data(), y0.size() * 4)) << ks->name << " M" << s.M << " K" << s.K
                                                                        << " N" << s.N << " mode " << mode;
        ASSERT_EQ(q0, q1) << ks->name << " M" << s.M << " K" << s.K << " N" << s.N;
      }
}

// The blocking of the x86 AVX-512 int8 Linear (gemm_s8_avx512.cc): register tiles of 8 rows
// × 48 channels (every row tail 1..7, channel tails of 1, 2 and 3 vectors, partial vectors),
// row blocks of 256 (M across one and two block boundaries), the weight repack's 64-byte
// K steps (K % 64 ≠ 0, K % 4 ≠ 0, K > 1024), no bias, and x / y / yq one element off
// their alignment. Bit-exact, fp32, ReLU and int8 outputs; nothing written past N.
TEST(GemmSimd, LinearS8BitExactAcrossTilesAndBlocks) {
  SplitMix64 r{13};
  FAST_SETS_OR_SKIP(sets);
  const Shape shapes[] = {{8, 64, 48},    {9, 65, 49},   {15, 63, 47},  {23, 4, 96},   {1, 1030, 17},
                          {7, 130, 97},   {255, 36, 16}, {256, 40, 33}, {257, 12, 50}, {300, 68, 144},
                          {520, 20, 145}, {6, 384, 1536}, {128, 384, 192}};
  for (const kern::KernelSet* ks : sets)
    for (const Shape& s : shapes)
      for (int mode = 0; mode < 3; ++mode) {  // 0: fp32 out, no bias, 1: fp32 + ReLU, 2: int8 out + ReLU
        const int64_t ldx = s.K + 2, ldy = s.N + 1;
        auto x = rnd(&r, s.M * ldx + 1, -3.0f, 3.0f);
        const float in_scale = 2.0f / 127.0f;
        const S8Weights sw(&r, s, in_scale);
        const std::vector<int8_t>& w = sw.w;
        const std::vector<float>& deq = sw.deq;
        const std::vector<int32_t>& wsum = sw.wsum;
        auto b = rnd(&r, s.N);
        std::vector<float> y0(s.M * ldy + 1, 5.0f), y1(s.M * ldy + 1, 5.0f);
        std::vector<int8_t> q0(s.M * ldy + 1, 9), q1(s.M * ldy + 1, 9);
        AlignedBuffer pack(kern::linear_pack_bytes(s.K));
        const ref::Act act = mode ? ref::Act::kRelu : ref::Act::kNone;
        const float* bias = mode ? b.data() : nullptr;
        int8_t* yq0 = mode == 2 ? q0.data() + 1 : nullptr;
        int8_t* yq1 = mode == 2 ? q1.data() + 1 : nullptr;
        ref::linear_s8(x.data() + 1, s.M, s.K, ldx, in_scale, w.data(), deq.data(), bias, s.N, y0.data() + 1, ldy, act,
                       yq0, 30.0f);
        ks->linear_s8(x.data() + 1, s.M, s.K, ldx, in_scale, w.data(), deq.data(), wsum.data(), bias, s.N,
                      y1.data() + 1, ldy, act, yq1, 30.0f, pack.p);
        ASSERT_EQ(0, std::memcmp(y0.data(), y1.data(), y0.size() * 4))
            << ks->name << " M" << s.M << " K" << s.K << " N" << s.N << " mode " << mode;
        ASSERT_EQ(q0, q1) << ks->name << " M" << s.M << " K" << s.K << " N" << s.N;
        for (int64_t m = 0; m < s.M; ++m) {  // the column past N of every row is untouched
          ASSERT_EQ(y1[1 + m * ldy + s.N], 5.0f) << ks->name << " wrote past N";
          ASSERT_EQ(q1[1 + m * ldy + s.N], 9) << ks->name << " wrote past N";
        }
      }
}

// Weights packed ahead (KernelSet::pack_weights_s8, run once per frame by a ViT block) and
// linear_s8_packed: bit-exact with the reference on every set, the scalar one included (its
// layout is the file's rows). The weight is packed in column ranges on kS8PackColumns
// boundaries, in reverse order (as threads may), into a buffer of exactly
// packed_weights_s8_bytes(K, N) whose guard after it must stay untouched; the call's pack
// scratch starts out as garbage.
TEST(GemmSimd, LinearS8PackedWeightsBitExact) {
  SplitMix64 r{17};
  std::vector<const kern::KernelSet*> sets = fast_sets();
  sets.push_back(kern::scalar_kernels());
  const Shape shapes[] = {{1, 1, 1},     {9, 65, 49},   {23, 4, 96},   {7, 130, 97},  {1, 1030, 17},
                          {64, 384, 192}, {257, 12, 50}, {300, 68, 144}, {65, 384, 1152}, {3, 5, 0}};
  for (const kern::KernelSet* ks : sets)
    for (const Shape& s : shapes)
      for (int mode = 0; mode < 3; ++mode) {  // 0: fp32 out, no bias, 1: fp32 + ReLU, 2: int8 out + ReLU
        const int64_t ldx = s.K + 1, ldy = s.N + 2;
        auto x = rnd(&r, s.M * ldx, -3.0f, 3.0f);
        const float in_scale = 2.0f / 127.0f;
        const S8Weights sw(&r, s, in_scale);
        const std::vector<int8_t>& w = sw.w;
        const std::vector<float>& deq = sw.deq;
        const std::vector<int32_t>& wsum = sw.wsum;
        auto b = rnd(&r, s.N);

        const size_t bytes = kern::packed_weights_s8_bytes(s.K, s.N);
        AlignedBuffer packed(bytes + 64);
        std::memset(packed.p, 0x5a, bytes + 64);
        const int64_t step = 2 * kern::kS8PackColumns;
        for (int64_t n0 = (s.N > 0 ? (s.N - 1) / step * step : 0); n0 >= 0; n0 -= step)
          ks->pack_weights_s8(w.data(), s.K, s.N, n0, n0 + step < s.N ? n0 + step : s.N,
                              static_cast<int8_t*>(packed.p));
        for (size_t i = 0; i < 64; ++i)
          ASSERT_EQ(static_cast<uint8_t*>(packed.p)[bytes + i], 0x5a) << ks->name << " packed past its bytes";

        std::vector<float> y0(s.M * ldy, 5.0f), y1(s.M * ldy, 5.0f);
        std::vector<int8_t> q0(s.M * ldy, 9), q1(s.M * ldy, 9);
        AlignedBuffer pack(kern::linear_pack_bytes(s.K));
        std::memset(pack.p, 0xa5, kern::linear_pack_bytes(s.K));
        const ref::Act act = mode ? ref::Act::kRelu : ref::Act::kNone;
        const float* bias = mode ? b.data() : nullptr;
        int8_t* yq0 = mode == 2 ? q0.data() : nullptr;
        int8_t* yq1 = mode == 2 ? q1.data() : nullptr;
        ref::linear_s8(x.data(), s.M, s.K, ldx, in_scale, w.data(), deq.data(), bias, s.N, y0.data(), ldy, act, yq0,
                       30.0f);
        ks->linear_s8_packed(x.data(), s.M, s.K, ldx, in_scale, static_cast<const int8_t*>(packed.p), deq.data(),
                             wsum.data(), bias, s.N, y1.data(), ldy, act, yq1, 30.0f, pack.p);
        ASSERT_EQ(0, std::memcmp(y0.data(), y1.data(), y0.size() * 4))
            << ks->name << " M" << s.M << " K" << s.K << " N" << s.N << " mode " << mode;
        ASSERT_EQ(q0, q1) << ks->name << " M" << s.M << " K" << s.K << " N" << s.N;
      }
}

TEST(GemmSimd, GemmNnMatchesReference) {
  SplitMix64 r{4};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (const Shape& s : kShapes) {
      const int64_t lda = s.K + 1, ldb = s.N + 5, ldc = s.N + 1;
      auto a = rnd(&r, s.M * lda), b = rnd(&r, s.K * ldb);
      std::vector<float> c0(s.M * ldc, 3.0f), c1(s.M * ldc, 3.0f);
      kern::scalar_kernels()->gemm_nn_f32(a.data(), s.M, s.K, lda, b.data(), ldb, s.N, c0.data(), ldc);
      ks->gemm_nn_f32(a.data(), s.M, s.K, lda, b.data(), ldb, s.N, c1.data(), ldc);
      for (int64_t m = 0; m < s.M; ++m)
        for (int64_t n = 0; n < ldc; ++n) {
          if (n >= s.N) {
            ASSERT_EQ(c1[m * ldc + n], 3.0f);
            continue;
          }
          double mag = 0;
          for (int64_t k = 0; k < s.K; ++k) mag += std::fabs(a[m * lda + k] * b[k * ldb + n]);
          ASSERT_NEAR(c1[m * ldc + n], c0[m * ldc + n], 1e-5 * mag + 1e-7) << ks->name;
        }
    }
}

TEST(GemmSimd, RowKernelsMatchReference) {
  SplitMix64 r{5};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {1, 7, 16, 33, 384, 705}) {
      auto x = rnd(&r, 3 * n, -30.0f, 30.0f);
      // softmax with scale: max relative error 2e-6 per probability
      std::vector<float> s0 = x, s1 = x;
      kern::scalar_kernels()->softmax_f32(s0.data(), 3, n, n, 0.125f);
      ks->softmax_f32(s1.data(), 3, n, n, 0.125f);
      for (size_t i = 0; i < s0.size(); ++i) ASSERT_NEAR(s1[i], s0[i], 2e-6 * s0[i] + 1e-9) << ks->name << " n" << n;
      // GELU: |err| ≤ 4e-7·(1 + |x|)
      auto g = rnd(&r, n, -8.0f, 8.0f);
      std::vector<float> g0 = g, g1 = g;
      ref::gelu_f32(g0.data(), n);
      ks->gelu_f32(g1.data(), n);
      for (int64_t i = 0; i < n; ++i) ASSERT_NEAR(g1[i], g0[i], 4e-7 * (1 + std::fabs(g[i]))) << ks->name;
      // LayerNorm: 2e-5 absolute on unit-variance outputs
      auto gm = rnd(&r, n, 0.5f, 1.5f), bt = rnd(&r, n);
      std::vector<float> l0(3 * n), l1(3 * n);
      ref::layernorm_f32(x.data(), 3, n, gm.data(), bt.data(), 1e-5f, l0.data());
      ks->layernorm_f32(x.data(), 3, n, gm.data(), bt.data(), 1e-5f, l1.data());
      for (size_t i = 0; i < l0.size(); ++i) ASSERT_NEAR(l1[i], l0[i], 2e-5) << ks->name << " n" << n;
    }
}

TEST(GemmSimd, AttentionMatchesReferenceHead) {
  SplitMix64 r{6};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (int64_t nk : {1, 5, 70, 129}) {
      const int64_t hd = 32, ld = 3 * 64;
      auto qkv = rnd(&r, nk * ld, -2.0f, 2.0f);
      std::vector<float> o0(nk * 64), o1(nk * 64), sc(nk);
      ref::attention_head_f32(qkv.data(), ld, qkv.data() + 64, ld, qkv.data() + 128, ld, nk, nk, hd, 0.17f, sc.data(),
                              o0.data(), 64);
      AlignedBuffer scratch(kern::attention_scratch_bytes(nk, hd));
      kern::attention_f32(*ks, qkv.data(), ld, qkv.data() + 64, ld, qkv.data() + 128, ld, nk, nk, hd, 0.17f,
                          scratch.p, o1.data(), 64);
      for (int64_t i = 0; i < nk; ++i)
        for (int64_t d = 0; d < hd; ++d) ASSERT_NEAR(o1[i * 64 + d], o0[i * 64 + d], 2e-5) << ks->name << " nk" << nk;
    }
}

// Row quantisation: bit-exact, incl. tails, an all-zero row, NaN and infinity; q = null.
// Row counts below, at and past the 16 rows the vector sets fold together, with the special
// rows in the first block and again in the last one.
TEST(GemmSimd, QuantizeRowsS8MatchesReferenceBitExactly) {
  SplitMix64 r{7};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (int64_t rows : {5, 16, 37})
    for (int64_t n : {1, 5, 16, 17, 64, 70, 704}) {
      const int64_t ld = n + 3;
      auto x = rnd(&r, rows * ld, -3.0f, 3.0f);
      for (int64_t b : {int64_t{0}, rows - 4}) {
        for (int64_t i = 0; i < n; ++i) x[(b + 1) * ld + i] = 0.0f;  // an all-zero row: scale 0, q 0
        x[(b + 2) * ld + n / 2] = NAN;                               // ignored by the max, quantised to 0
        x[(b + 3) * ld] = INFINITY;                                  // scale inf: every finite q is 0
      }
      x[(rows - 1) * ld + n - 1] = -1e30f;  // the largest magnitude last in its row, negative
      std::vector<int8_t> q0(rows * n, 9), q1(rows * n, 9);
      std::vector<float> s0(rows), s1(rows), s2(rows);
      ref::quantize_rows_s8(x.data(), rows, n, ld, q0.data(), n, s0.data());
      ks->quantize_rows_s8(x.data(), rows, n, ld, q1.data(), n, s1.data());
      ks->quantize_rows_s8(x.data(), rows, n, ld, nullptr, 0, s2.data());
      for (int64_t i = 0; i < rows; ++i) {
        EXPECT_EQ(std::memcmp(&s0[i], &s1[i], 4), 0) << ks->name << " n" << n << " row " << i;
        EXPECT_EQ(std::memcmp(&s0[i], &s2[i], 4), 0) << ks->name << " scales only";
      }
      EXPECT_EQ(s0[1], 0.0f);
      EXPECT_EQ(q0, q1) << ks->name << " n" << n;
    }
}

// exp(x·scale − max): within 3e-7 relative of the reference; the row maximum exactly 1.
TEST(GemmSimd, ExpRowsMatchesReference) {
  SplitMix64 r{8};
  FAST_SETS_OR_SKIP(sets);
  for (const kern::KernelSet* ks : sets)
    for (int64_t n : {1, 7, 16, 33, 704}) {
      const int64_t rows = 3, ld = n + 5;
      auto x = rnd(&r, rows * ld, -30.0f, 30.0f);
      std::vector<float> e0 = x, e1 = x;
      ref::exp_rows_f32(e0.data(), rows, n, ld, 0.125f);
      ks->exp_rows_f32(e1.data(), rows, n, ld, 0.125f);
      for (int64_t i = 0; i < rows; ++i) {
        float mx = 0.0f;
        for (int64_t j = 0; j < n; ++j) {
          ASSERT_NEAR(e1[i * ld + j], e0[i * ld + j], 3e-7f * e0[i * ld + j] + 1e-30f) << ks->name << " n" << n;
          mx = e1[i * ld + j] > mx ? e1[i * ld + j] : mx;
        }
        EXPECT_EQ(mx, 1.0f) << ks->name;
        for (int64_t j = n; j < ld && i + 1 < rows; ++j) EXPECT_EQ(e1[i * ld + j], x[i * ld + j]) << "wrote past n";
      }
    }
}

// The int8 attention head: the composite over the scalar set equals the straight-loop
// reference bit-exactly; every fast set is within 2% of max|v| of it (its vector exp may
// move an e·127 across a rounding boundary); and int8 stays close to the fp32 head.
TEST(GemmSimd, AttentionS8MatchesReferenceHead) {
  SplitMix64 r{9};
  std::vector<const kern::KernelSet*> sets = fast_sets();
  const bool no_fast_set = sets.empty();
  sets.insert(sets.begin(), kern::scalar_kernels());
  for (int64_t nk : {0, 1, 5, 70, 129, 200})
    for (int64_t hd : {8, 33, 64}) {
      const int64_t ld = 3 * 64 + 1, nq = nk ? nk : 3;
      auto qkv = rnd(&r, (nq > nk ? nq : nk) * ld, -2.0f, 2.0f);
      if (nk > 4)
        for (int64_t d = 0; d < hd; ++d) qkv[3 * ld + 64 + d] = 0.0f;  // an all-zero key
      std::vector<float> o_ref(nq * 64, 7.0f), o_f32(nq * 64), sc(2 * nk + hd + (nk * hd + 1) / 2);
      ref::attention_head_s8(qkv.data(), ld, qkv.data() + 64, ld, qkv.data() + 128, ld, nq, nk, hd, 0.17f, sc.data(),
                             o_ref.data(), 64);
      std::vector<float> sc32(nk + 1);
      ref::attention_head_f32(qkv.data(), ld, qkv.data() + 64, ld, qkv.data() + 128, ld, nq, nk, hd, 0.17f,
                              sc32.data(), o_f32.data(), 64);
      double err2 = 0.0, ref2 = 0.0;
      for (int64_t i = 0; i < nq; ++i)
        for (int64_t d = 0; d < hd; ++d) {
          err2 += (o_ref[i * 64 + d] - o_f32[i * 64 + d]) * (o_ref[i * 64 + d] - o_f32[i * 64 + d]);
          ref2 += o_f32[i * 64 + d] * o_f32[i * 64 + d];
        }
      // Quantised scores (errors growing with hd) and e·127 rounding: here under 1% of
      // max|v| = 2 (relative to the output's own norm a few percent, as averaging over many
      // keys shrinks the output). The whole model's figure is dt-accuracy's.
      const double rms = std::sqrt(err2 / static_cast<double>(nq * hd));
      std::printf("[ s8 attn ] nk %3lld hd %2lld: rms error %.5f (%.2f%% of the output rms)\n",
                  static_cast<long long>(nk), static_cast<long long>(hd), rms, 100.0 * std::sqrt(err2 / (ref2 + 1e-30)));
      if (nk) EXPECT_LT(rms, 0.02) << "int8 vs fp32 attention, nk " << nk << " hd " << hd;
      else EXPECT_EQ(ref2, 0.0);
      for (const kern::KernelSet* ks : sets) {
        std::vector<float> o(nq * 64, 7.0f);
        AlignedBuffer scratch(kern::attention_s8_scratch_bytes(nk, hd));
        kern::attention_s8(*ks, qkv.data(), ld, qkv.data() + 64, ld, qkv.data() + 128, ld, nq, nk, hd, 0.17f,
                           scratch.p, o.data(), 64);
        for (int64_t i = 0; i < nq; ++i)
          for (int64_t d = 0; d < hd; ++d) {
            if (ks == kern::scalar_kernels())
              ASSERT_EQ(o[i * 64 + d], o_ref[i * 64 + d]) << "scalar composite, nk " << nk << " hd " << hd;
            else
              ASSERT_NEAR(o[i * 64 + d], o_ref[i * 64 + d], 0.02f * 2.0f) << ks->name << " nk " << nk << " hd " << hd;
          }
        for (int64_t i = 0; i < nq; ++i)
          for (int64_t d = hd; d < 64; ++d) ASSERT_EQ(o[i * 64 + d], 7.0f) << "wrote past hd";
      }
    }
  if (no_fast_set) GTEST_SKIP() << "scalar composite checked; no fast kernel set on this CPU to compare";
}

}  // namespace
}  // namespace dtrt
