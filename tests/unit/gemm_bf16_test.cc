// The bf16 Linear of every fast set against ref::linear_bf16, and on x86-avx512 each of its
// two tiles forced in turn (kern::select_bf16_linear_tile: "vdpbf16ps", "widen"), whichever
// the CPU's measured rate picks: odd and tail shapes (M not a multiple of 16 or 64, odd K,
// N tails, zero sizes), strided and misaligned views, the ecu ViT fc1 shape, large
// magnitudes, denormals, NaN and ±Inf.
// Tolerance: |fast − ref| ≤ 1e-5·(Σ_k |x̂_k·w_k| + |bias|) + 1e-7 (x̂: x rounded to bf16),
// the bound of tests/unit/gemm_simd_test.cc. vdpbf16ps treats denormal inputs as zero and
// flushes denormal results (DAZ/FTZ, gemm_bf16_avx512.cc): with |x|, |w| ≤ 1 here that moves
// an output by less than K·1.2e-38, far under the absolute 1e-7.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "host/seeded_init.h"
#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"
#include "tests/unit/aligned_buffer.h"

namespace dtrt {
namespace {

// One way to run the bf16 Linear: a fast set, and for x86-avx512 the tile it is forced to.
struct Variant {
  const kern::KernelSet* ks;
  const char* tile;  // "" when the set has one bf16 Linear
  std::string name() const { return std::string(ks->name) + (*tile ? std::string("/") + tile : ""); }
};

std::vector<Variant> variants() {
  const kern::KernelSet* all[kern::kMaxKernelSets];
  const int n = kern::available_kernels(all, kern::kMaxKernelSets);
  std::vector<Variant> out;
  for (int i = 0; i < n; ++i) {
    if (all[i] == kern::scalar_kernels()) continue;
    if (all[i] == kern::avx512_kernels()) {
      out.push_back({all[i], "vdpbf16ps"});
      out.push_back({all[i], "widen"});
    } else {
      out.push_back({all[i], ""});
    }
  }
  return out;
}

// Forces a variant's tile for the scope, and returns to the measured choice after.
struct TileScope {
  explicit TileScope(const Variant& v) {
    if (*v.tile) {
      EXPECT_TRUE(kern::select_bf16_linear_tile(v.tile)) << v.tile;
    }
  }
  ~TileScope() { kern::select_bf16_linear_tile("auto"); }
};

#define VARIANTS_OR_SKIP(var)                      \
  const std::vector<Variant> var = variants();     \
  if (var.empty()) GTEST_SKIP() << "no fast kernel set on this CPU (scalar only)"

struct Case {
  int64_t M, K, N;
  int64_t x_pad, y_pad;  // ldx = K + x_pad, ldy = N + y_pad
  int x_offset;          // floats: x starts this far into its buffer (misaligned rows)
};

// Runs one case on one variant against the reference; x, w given as fp32 (w rounded here).
void check_case(const Variant& v, const Case& c, const std::vector<float>& xbuf, const std::vector<float>& wf,
                const float* bias, ref::Act act, const char* what) {
  const int64_t ldx = c.K + c.x_pad, ldy = c.N + c.y_pad;
  const float* x = xbuf.data() + c.x_offset;
  std::vector<uint16_t> w(wf.size());
  for (size_t i = 0; i < w.size(); ++i) w[i] = f32_to_bf16(wf[i]);
  std::vector<float> y0(static_cast<size_t>(c.M * ldy) + 1, -7.0f), y1 = y0;
  AlignedBuffer pack(kern::linear_pack_bytes(c.K));
  ref::linear_bf16(x, c.M, c.K, ldx, w.data(), bias, c.N, y0.data(), ldy, act);
  {
    TileScope scope(v);
    v.ks->linear_bf16(x, c.M, c.K, ldx, w.data(), bias, c.N, y1.data(), ldy, act, pack.p);
  }
  for (int64_t m = 0; m < c.M; ++m)
    for (int64_t n = 0; n < ldy; ++n) {
      const size_t i = static_cast<size_t>(m * ldy + n);
      const std::string where = v.name() + " " + what + " M" + std::to_string(c.M) + " K" + std::to_string(c.K) +
                                " N" + std::to_string(c.N) + " at " + std::to_string(m) + "," + std::to_string(n);
      if (n >= c.N) {
        ASSERT_EQ(y1[i], -7.0f) << where << ": wrote past N";
        continue;
      }
      if (std::isnan(y0[i]) || std::isinf(y0[i])) {  // NaN stays NaN, ±Inf the same infinity
        ASSERT_EQ(std::isnan(y1[i]), std::isnan(y0[i])) << where << " ref " << y0[i] << " got " << y1[i];
        if (std::isinf(y0[i])) {
          ASSERT_EQ(y1[i], y0[i]) << where;
        }
        continue;
      }
      double mag = bias ? std::fabs(static_cast<double>(bias[n])) : 0.0;
      for (int64_t k = 0; k < c.K; ++k)
        mag += std::fabs(static_cast<double>(bf16_to_f32(f32_to_bf16(x[m * ldx + k]))) *
                         static_cast<double>(bf16_to_f32(w[n * c.K + k])));
      ASSERT_NEAR(y1[i], y0[i], 1e-5 * mag + 1e-7) << where;
    }
  ASSERT_EQ(y1.back(), -7.0f) << v.name() << " " << what << ": wrote past the last row";
}

std::vector<float> rnd(SplitMix64* r, size_t n, float lo, float hi) {
  std::vector<float> out(n);
  for (float& x : out) x = r->uniform(lo, hi);
  return out;
}

void check_random(const Variant& v, SplitMix64* r, const Case& c, float scale, ref::Act act, bool with_bias,
                  const char* what) {
  const size_t xn = static_cast<size_t>(c.M * (c.K + c.x_pad) + c.x_offset + 1);
  auto x = rnd(r, xn, -scale, scale), w = rnd(r, static_cast<size_t>(c.N * c.K), -1.0f, 1.0f);
  auto b = rnd(r, static_cast<size_t>(c.N) + 1, -1.0f, 1.0f);
  check_case(v, c, x, w, with_bias ? b.data() : nullptr, act, what);
}

TEST(GemmBf16, TileSelection) {
  const std::string chosen = kern::bf16_linear_tile();
  const bool have = kern::find_kernels("x86-avx512") != nullptr;
  std::printf("[ bf16 ] x86-avx512 bf16 Linear tile chosen here: %s\n", have ? chosen.c_str() : "(no x86-avx512 set)");
  EXPECT_FALSE(kern::select_bf16_linear_tile("fast"));  // unknown name: refused
  EXPECT_FALSE(kern::select_bf16_linear_tile(nullptr));
  if (!have) {
    EXPECT_EQ(chosen, "");
    EXPECT_FALSE(kern::select_bf16_linear_tile("widen"));
    return;
  }
  EXPECT_TRUE(chosen == "vdpbf16ps" || chosen == "widen") << chosen;
  ASSERT_TRUE(kern::select_bf16_linear_tile("widen"));
  EXPECT_STREQ(kern::bf16_linear_tile(), "widen");
  EXPECT_FALSE(kern::select_bf16_linear_tile("fast"));  // refused, nothing changed
  EXPECT_STREQ(kern::bf16_linear_tile(), "widen");
  ASSERT_TRUE(kern::select_bf16_linear_tile("vdpbf16ps"));
  EXPECT_STREQ(kern::bf16_linear_tile(), "vdpbf16ps");
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(kern::select_bf16_linear_tile("auto"));  // measured again
  const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  const std::string again = kern::bf16_linear_tile();
  std::printf("[ bf16 ] measuring the two rates took %.1f us; chose %s\n", us, again.c_str());
  EXPECT_TRUE(again == "vdpbf16ps" || again == "widen") << again;
}

TEST(GemmBf16, OddShapesAndTails) {
  SplitMix64 r{131};
  VARIANTS_OR_SKIP(vs);
  const int64_t Ms[] = {1, 2, 15, 16, 17, 31, 33, 47, 48, 63, 64, 65, 100, 127, 128, 129, 193};
  const int64_t Ks[] = {1, 2, 3, 15, 16, 17, 31, 32, 33, 63, 64, 65, 97};
  const int64_t Ns[] = {1, 5, 6, 7, 11, 12, 13, 23, 25, 37};
  for (const Variant& v : vs) {
    int i = 0;
    for (int64_t M : Ms)
      for (int64_t K : Ks) {
        const int64_t N = Ns[i++ % (sizeof Ns / sizeof Ns[0])];
        const ref::Act act = i % 2 ? ref::Act::kRelu : ref::Act::kNone;
        check_random(v, &r, {M, K, N, 0, 0, 0}, 1.0f, act, true, "dense");
        check_random(v, &r, {M, K, N, 3, 2, 1}, 1.0f, act, i % 3 != 0, "strided+misaligned");
      }
  }
}

TEST(GemmBf16, ZeroSizes) {
  SplitMix64 r{132};
  VARIANTS_OR_SKIP(vs);
  for (const Variant& v : vs) {
    check_random(v, &r, {0, 16, 12, 0, 0, 0}, 1.0f, ref::Act::kNone, true, "M=0");
    check_random(v, &r, {17, 16, 0, 0, 3, 0}, 1.0f, ref::Act::kNone, true, "N=0");
    check_random(v, &r, {17, 0, 13, 1, 1, 0}, 1.0f, ref::Act::kRelu, true, "K=0 (y = act(bias))");
    check_random(v, &r, {17, 0, 13, 1, 1, 0}, 1.0f, ref::Act::kNone, false, "K=0, no bias");
  }
}

// The ecu ViT fc1 Linear (K = 384, N = 1536) on 130 of its 4224 rows (two full 64-row
// chunks and a 2-row tail), and fc2's K = 1536 on 70 rows.
TEST(GemmBf16, EcuShapes) {
  SplitMix64 r{133};
  VARIANTS_OR_SKIP(vs);
  for (const Variant& v : vs) {
    check_random(v, &r, {130, 384, 1536, 0, 0, 0}, 3.0f, ref::Act::kNone, true, "fc1");
    check_random(v, &r, {70, 1536, 384, 0, 0, 0}, 3.0f, ref::Act::kNone, true, "fc2");
  }
}

// Large magnitudes (|x| up to 1e30, sums near 1e32: no overflow) and tiny ones:
// products that underflow to denormals (1e-20·1e-20) and denormal inputs (1e-39: bf16
// keeps them, vdpbf16ps reads them as 0), beside normal values so the sums are not all tiny.
TEST(GemmBf16, MagnitudesAndDenormals) {
  SplitMix64 r{134};
  VARIANTS_OR_SKIP(vs);
  const Case c{67, 95, 29, 1, 1, 0};
  for (const Variant& v : vs) {
    check_random(v, &r, c, 1e30f, ref::Act::kNone, true, "|x| ~ 1e30");
    auto w = rnd(&r, static_cast<size_t>(c.N * c.K), -1.0f, 1.0f);
    auto x = rnd(&r, static_cast<size_t>(c.M * (c.K + 1)) + 1, -1.0f, 1.0f);
    for (size_t i = 0; i < x.size(); ++i) {
      if (i % 3 == 0) x[i] *= 1e-39f;  // denormal (fp32 and bf16)
      if (i % 3 == 1) x[i] *= 1e-20f;  // products ~1e-20·w underflow when w is small too
    }
    for (size_t i = 0; i < w.size(); i += 5) w[i] *= 1e-20f;
    for (size_t i = 2; i < w.size(); i += 7) w[i] = 1e-39f;  // denormal weights
    check_case(v, c, x, w, nullptr, ref::Act::kNone, "denormals");
    for (float& e : x) e *= 1e-19f;  // every input tiny or denormal: the outputs are ≤ 1e-19
    check_case(v, c, x, w, nullptr, ref::Act::kNone, "all tiny");
  }
}

// NaN and ±Inf in the input: the same NaN rows and infinities as the reference; a zero
// weight against Inf gives NaN in both.
TEST(GemmBf16, NanAndInf) {
  SplitMix64 r{135};
  VARIANTS_OR_SKIP(vs);
  const Case c{40, 33, 14, 0, 0, 0};
  for (const Variant& v : vs) {
    auto x = rnd(&r, static_cast<size_t>(c.M * c.K) + 1, -1.0f, 1.0f);
    auto w = rnd(&r, static_cast<size_t>(c.N * c.K), 0.5f, 1.0f);  // positive: one Inf stays Inf
    x[3 * c.K + 5] = INFINITY;
    x[7 * c.K + 32] = -INFINITY;  // the odd K's last element: the half pair
    x[20 * c.K + 0] = NAN;
    x[33 * c.K + 1] = 3.4e38f;   // finite fp32, rounds to bf16 +Inf (as the reference)
    w[5 * c.K + 5] = 0.0f;      // channel 5 of row 3: Inf·0 = NaN
    check_case(v, c, x, w, nullptr, ref::Act::kNone, "nan/inf");
  }
}

}  // namespace
}  // namespace dtrt
