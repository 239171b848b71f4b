// The scalar reference kernels (runtime/kernels/ref/*.h) against naive formulas written
// here in double precision.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <tuple>
#include <utility>
#include <vector>

#include "runtime/kernels/ref/attention.h"
#include "runtime/kernels/ref/conv2d.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/msda.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {
namespace {

std::vector<float> randv(std::mt19937& rng, size_t n, float lo = -1.0f, float hi = 1.0f) {
  std::uniform_real_distribution<float> d(lo, hi);
  std::vector<float> v(n);
  for (float& x : v) x = d(rng);
  return v;
}

const float kSentinel = -12345.5f;

// ---- GEMM --------------------------------------------------------------------------

void check_linear(int64_t M, int64_t K, int64_t N, int64_t ldx, int64_t ldy, bool with_bias, uint32_t seed) {
  std::mt19937 rng(seed);
  const std::vector<float> x = randv(rng, static_cast<size_t>(M * ldx + 1));
  const std::vector<float> w = randv(rng, static_cast<size_t>(N * K + 1));
  const std::vector<float> b = randv(rng, static_cast<size_t>(N));
  std::vector<float> y(static_cast<size_t>(M * ldy), kSentinel);
  ref::linear_f32(x.data(), M, K, ldx, w.data(), with_bias ? b.data() : nullptr, N, y.data(), ldy);
  for (int64_t m = 0; m < M; ++m)
    for (int64_t n = 0; n < ldy; ++n) {
      const float got = y[static_cast<size_t>(m * ldy + n)];
      if (n >= N) {
        ASSERT_EQ(got, kSentinel) << "wrote past N at " << m << "," << n;
        continue;
      }
      double acc = with_bias ? b[static_cast<size_t>(n)] : 0.0, mag = std::fabs(acc);
      for (int64_t k = 0; k < K; ++k) {
        const double t = static_cast<double>(x[static_cast<size_t>(m * ldx + k)]) * w[static_cast<size_t>(n * K + k)];
        acc += t;
        mag += std::fabs(t);
      }
      ASSERT_NEAR(got, acc, 2e-6 * mag + 1e-7) << "M " << M << " K " << K << " N " << N << " at " << m << "," << n;
    }
}

TEST(KernelsRef, LinearRandomOddSizes) {
  check_linear(7, 13, 5, 13, 5, true, 1);
  check_linear(1, 1, 1, 1, 1, true, 2);
  check_linear(3, 64, 9, 64, 9, false, 3);
  check_linear(5, 257, 3, 257, 3, true, 4);  // K not a multiple of 8: the dot product's tail
  check_linear(2, 8, 17, 8, 17, true, 5);
}

TEST(KernelsRef, LinearStrided) {
  check_linear(6, 11, 7, 11 + 5, 7 + 3, true, 6);  // x rows and y rows wider than K, N
  check_linear(4, 9, 4, 20, 40, false, 7);
}

TEST(KernelsRef, LinearKZeroGivesBias) {
  const float b[3] = {1.5f, -2.0f, 0.25f};
  float y[6];
  ref::linear_f32(nullptr, 2, 0, 0, nullptr, b, 3, y, 3);
  for (int m = 0; m < 2; ++m)
    for (int n = 0; n < 3; ++n) EXPECT_EQ(y[m * 3 + n], b[n]);
  std::fill(y, y + 6, kSentinel);
  ref::linear_f32(nullptr, 2, 0, 0, nullptr, nullptr, 3, y, 3);
  for (float v : y) EXPECT_EQ(v, 0.0f);
}

TEST(KernelsRef, GemmRandomOddSizesAndKZero) {
  const std::vector<std::tuple<int64_t, int64_t, int64_t>> sizes = {{5, 7, 3}, {1, 1, 1}, {9, 33, 11}, {4, 0, 6}};
  for (auto [M, K, N] : sizes) {
    std::mt19937 rng(static_cast<uint32_t>(M * 100 + K * 10 + N));
    const std::vector<float> a = randv(rng, static_cast<size_t>(M * K + 1));
    const std::vector<float> b = randv(rng, static_cast<size_t>(K * N + 1));
    const std::vector<float> bias = randv(rng, static_cast<size_t>(N));
    for (bool with_bias : {true, false}) {
      std::vector<float> c(static_cast<size_t>(M * N), kSentinel);
      ref::gemm_f32(a.data(), b.data(), with_bias ? bias.data() : nullptr, M, K, N, c.data());
      for (int64_t m = 0; m < M; ++m)
        for (int64_t n = 0; n < N; ++n) {
          double acc = with_bias ? bias[static_cast<size_t>(n)] : 0.0, mag = std::fabs(acc);
          for (int64_t k = 0; k < K; ++k) {
            const double t = static_cast<double>(a[static_cast<size_t>(m * K + k)]) * b[static_cast<size_t>(k * N + n)];
            acc += t;
            mag += std::fabs(t);
          }
          ASSERT_NEAR(c[static_cast<size_t>(m * N + n)], acc, 2e-6 * mag + 1e-7) << M << "x" << K << "x" << N;
        }
    }
  }
}

TEST(KernelsRef, DotHasEightPartialSumsAndTail) {
  // Exact small integers: any order gives the exact sum.
  std::vector<float> a(19), b(19);
  double want = 0;
  for (int i = 0; i < 19; ++i) a[i] = static_cast<float>(i - 9), b[i] = static_cast<float>(2 * i + 1), want += a[i] * b[i];
  EXPECT_EQ(ref::dot_f32(a.data(), b.data(), 19), static_cast<float>(want));
  EXPECT_EQ(ref::dot_f32(a.data(), b.data(), 0), 0.0f);
}

// ---- LayerNorm, GELU, softmax --------------------------------------------------------

void check_layernorm(int64_t rows, int64_t C, float offset, float scale, bool in_place, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<float> x = randv(rng, static_cast<size_t>(rows * C));
  for (float& v : x) v = offset + scale * v;
  const std::vector<float> g = randv(rng, static_cast<size_t>(C), 0.5f, 1.5f);
  const std::vector<float> b = randv(rng, static_cast<size_t>(C));
  std::vector<float> y(x.size(), kSentinel);
  const std::vector<float> x0 = x;
  ref::layernorm_f32(x.data(), rows, C, g.data(), b.data(), 1e-5f, in_place ? x.data() : y.data());
  const std::vector<float>& out = in_place ? x : y;
  for (int64_t r = 0; r < rows; ++r) {
    double mean = 0, var = 0;
    for (int64_t c = 0; c < C; ++c) mean += x0[static_cast<size_t>(r * C + c)];
    mean /= static_cast<double>(C);
    for (int64_t c = 0; c < C; ++c) {
      const double d = x0[static_cast<size_t>(r * C + c)] - mean;
      var += d * d;
    }
    var /= static_cast<double>(C);
    for (int64_t c = 0; c < C; ++c) {
      const double want = (x0[static_cast<size_t>(r * C + c)] - mean) / std::sqrt(var + 1e-5) * g[static_cast<size_t>(c)] +
                          b[static_cast<size_t>(c)];
      ASSERT_NEAR(out[static_cast<size_t>(r * C + c)], want, 2e-5 * (1 + std::fabs(want)))
          << "rows " << rows << " C " << C << " at " << r << "," << c;
    }
  }
}

TEST(KernelsRef, LayerNormMatchesFormula) {
  check_layernorm(3, 1000, 0.0f, 1.0f, false, 11);
  check_layernorm(2, 1000, 100.0f, 1.0f, false, 12);  // mean far from zero
  check_layernorm(5, 37, 0.0f, 3.0f, true, 13);        // in place
  check_layernorm(4, 64, -2.0f, 1.0f, false, 14);
}

TEST(KernelsRef, LayerNormC1AndConstantRowsGiveBeta) {
  const float x[3] = {5.0f, -7.0f, 1e6f};
  const float g[1] = {2.0f}, b[1] = {0.375f};
  float y[3];
  ref::layernorm_f32(x, 3, 1, g, b, 1e-5f, y);
  for (float v : y) EXPECT_EQ(v, 0.375f);
  std::vector<float> row(1000, 3.25f), gg(1000, 1.5f), bb(1000), out(1000, kSentinel);
  for (int i = 0; i < 1000; ++i) bb[i] = 0.001f * static_cast<float>(i);
  ref::layernorm_f32(row.data(), 1, 1000, gg.data(), bb.data(), 1e-5f, out.data());
  for (int i = 0; i < 1000; ++i) {
    ASSERT_TRUE(std::isfinite(out[i]));
    ASSERT_EQ(out[i], bb[i]) << i;
  }
}

TEST(KernelsRef, GeluIsExactErfForm) {
  std::vector<float> x;
  for (int i = -400; i <= 400; ++i) x.push_back(0.025f * static_cast<float>(i));  // [-10, 10]
  for (float v : {-1e4f, -30.0f, -5.5f, 1e-7f, -1e-7f, 30.0f, 1e4f}) x.push_back(v);
  std::vector<float> y = x;
  ref::gelu_f32(y.data(), static_cast<int64_t>(y.size()));
  for (size_t i = 0; i < x.size(); ++i) {
    const double v = x[i];
    const double want = 0.5 * v * (1.0 + std::erf(v / std::sqrt(2.0)));
    ASSERT_NEAR(y[i], want, 1e-6 + 2e-6 * std::fabs(want)) << "x = " << v;
  }
  // Distinguishes the exact form from the tanh approximation (they differ by ~1e-3 near |x|=2).
  float t = -2.0f;
  ref::gelu_f32(&t, 1);
  EXPECT_NEAR(t, -0.0455002638, 1e-6);
}

TEST(KernelsRef, ReluAndAdd) {
  float x[5] = {-1.0f, 0.0f, 2.5f, -0.0f, 1e-30f};
  ref::relu_f32(x, 5);
  EXPECT_EQ(x[0], 0.0f);
  EXPECT_EQ(x[2], 2.5f);
  EXPECT_EQ(x[4], 1e-30f);
  const float a[3] = {1, 2, 3}, b[3] = {0.5f, -2, 10};
  float y[3];
  ref::add_f32(a, b, y, 3);
  EXPECT_EQ(y[0], 1.5f);
  EXPECT_EQ(y[1], 0.0f);
  EXPECT_EQ(y[2], 13.0f);
}

void check_softmax_row(const std::vector<float>& in) {
  std::vector<float> y = in;
  ref::softmax_f32(y.data(), 1, static_cast<int64_t>(y.size()));
  double mx = -std::numeric_limits<double>::infinity();
  for (float v : in) mx = std::max(mx, static_cast<double>(v));
  double sum = 0;
  for (float v : in) sum += std::exp(static_cast<double>(v) - mx);
  double got_sum = 0;
  for (size_t i = 0; i < in.size(); ++i) {
    ASSERT_TRUE(std::isfinite(y[i])) << i;
    const double want = std::exp(static_cast<double>(in[i]) - mx) / sum;
    ASSERT_NEAR(y[i], want, 1e-6 + 1e-5 * want) << i;
    got_sum += y[i];
  }
  EXPECT_NEAR(got_sum, 1.0, 1e-5);
}

TEST(KernelsRef, SoftmaxLargeMagnitudesAndSums) {
  check_softmax_row({1e4f, -1e4f, 1e4f - 1.0f, 0.0f});
  check_softmax_row({-1e4f, -1e4f + 0.5f, -1e4f - 3.0f});  // all very negative
  check_softmax_row({88.0f, 89.0f, 200.0f});                // exp would overflow without the max
  check_softmax_row({42.0f});
  std::mt19937 rng(3);
  check_softmax_row(randv(rng, 1000, -20.0f, 20.0f));
  // Several rows at once, each normalised on its own.
  std::vector<float> rows = {1, 2, 3, -1e4f, 1e4f, 0};
  ref::softmax_f32(rows.data(), 2, 3);
  EXPECT_NEAR(rows[0] + rows[1] + rows[2], 1.0, 1e-6);
  EXPECT_NEAR(rows[2], std::exp(3.0) / (std::exp(1.0) + std::exp(2.0) + std::exp(3.0)), 1e-6);
  EXPECT_EQ(rows[3], 0.0f);
  EXPECT_EQ(rows[4], 1.0f);
  EXPECT_EQ(rows[5], 0.0f);
}

// ---- attention -----------------------------------------------------------------------

void check_attention(int64_t nq, int64_t nk, int64_t hd, int64_t ldq, int64_t ldk, int64_t ldv, int64_t ldo,
                     uint32_t seed) {
  std::mt19937 rng(seed);
  const std::vector<float> q = randv(rng, static_cast<size_t>(nq * ldq + hd), -2, 2);
  const std::vector<float> k = randv(rng, static_cast<size_t>(nk * ldk + hd), -2, 2);
  const std::vector<float> v = randv(rng, static_cast<size_t>(nk * ldv + hd));
  std::vector<float> scores(static_cast<size_t>(nk) + 1);
  std::vector<float> out(static_cast<size_t>(nq * ldo), kSentinel);
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  ref::attention_head_f32(q.data(), ldq, k.data(), ldk, v.data(), ldv, nq, nk, hd, scale, scores.data(), out.data(),
                          ldo);
  for (int64_t i = 0; i < nq; ++i) {
    std::vector<double> s(static_cast<size_t>(nk));
    double mx = -1e300;
    for (int64_t j = 0; j < nk; ++j) {
      double dot = 0;
      for (int64_t d = 0; d < hd; ++d) dot += static_cast<double>(q[i * ldq + d]) * k[j * ldk + d];
      s[j] = dot * scale;
      mx = std::max(mx, s[j]);
    }
    double sum = 0;
    for (double& x : s) sum += (x = std::exp(x - mx));
    for (int64_t d = 0; d < ldo; ++d) {
      const float got = out[static_cast<size_t>(i * ldo + d)];
      if (d >= hd) {
        ASSERT_EQ(got, kSentinel) << "wrote past hd";
        continue;
      }
      double want = 0;
      for (int64_t j = 0; j < nk; ++j) want += s[j] / sum * v[j * ldv + d];
      ASSERT_NEAR(got, want, 2e-6) << "nq " << nq << " nk " << nk << " hd " << hd << " at " << i << "," << d;
    }
  }
}

TEST(KernelsRef, AttentionMatchesExplicitSoftmax) {
  check_attention(5, 7, 8, 8, 8, 8, 8, 1);
  check_attention(13, 3, 5, 5, 5, 5, 5, 2);  // nq > nk, odd head dim
  check_attention(1, 40, 32, 32, 32, 32, 32, 3);
}

TEST(KernelsRef, AttentionStridedFromPackedQkv) {
  // One head of a packed [n, 3*heads*hd] qkv buffer, written into a wider output.
  const int64_t heads = 3, hd = 6, n = 9, row = 3 * heads * hd;
  check_attention(n, n, hd, row, row, row, heads * hd, 4);
  check_attention(11, 4, 7, 19, 23, 9, 12, 5);
}

TEST(KernelsRef, AttentionSingleKeyCopiesValue) {
  const float q[2 * 4] = {1, 2, 3, 4, -5, 6, -7, 8};
  const float k[4] = {0.5f, -1, 2, 0};
  const float v[4] = {0.1f, -0.2f, 0.3f, 9.0f};
  float scores[1], out[2 * 4];
  ref::attention_head_f32(q, 4, k, 4, v, 4, 2, 1, 4, 0.5f, scores, out, 4);
  for (int i = 0; i < 2; ++i)
    for (int d = 0; d < 4; ++d) EXPECT_EQ(out[i * 4 + d], v[d]);
  // nk == 0: zero rows.
  float o2[4] = {kSentinel, kSentinel, kSentinel, kSentinel};
  ref::attention_head_f32(q, 4, k, 4, v, 4, 1, 0, 4, 0.5f, scores, o2, 4);
  for (float x : o2) EXPECT_EQ(x, 0.0f);
}

TEST(KernelsRef, AttentionLargeScoresNoNaN) {
  const float q[2] = {100, 100}, k[3 * 2] = {100, 100, -100, -100, 99, 100};
  const float v[3 * 2] = {1, 2, 3, 4, 5, 6};
  float scores[3], out[2];
  ref::attention_head_f32(q, 2, k, 2, v, 2, 1, 3, 2, 1.0f, scores, out, 2);  // scores 2e4, -2e4, 19900
  EXPECT_TRUE(std::isfinite(out[0]) && std::isfinite(out[1]));
  EXPECT_NEAR(out[0], 1.0, 1e-6);
  EXPECT_NEAR(out[1], 2.0, 1e-6);
}

// ---- convolution and resampling ------------------------------------------------------

void check_conv(int64_t H, int64_t W, int64_t Ci, int64_t Co, int kh, int kw, int stride, int pad, bool with_bias,
                uint32_t seed) {
  std::mt19937 rng(seed);
  const std::vector<float> in = randv(rng, static_cast<size_t>(H * W * Ci));
  const std::vector<float> w_oihw = randv(rng, static_cast<size_t>(Co * Ci * kh * kw));
  const std::vector<float> bias = randv(rng, static_cast<size_t>(Co));
  std::vector<float> packed(w_oihw.size());
  ref::pack_conv_weight(w_oihw.data(), Co, Ci, kh, kw, packed.data());
  const int64_t Ho = (H + 2 * pad - kh) / stride + 1, Wo = (W + 2 * pad - kw) / stride + 1;
  ASSERT_EQ(ref::conv_out_size(H, kh, stride, pad), Ho);
  ASSERT_EQ(ref::conv_out_size(W, kw, stride, pad), Wo);
  std::vector<float> out(static_cast<size_t>(Ho * Wo * Co) + 1, kSentinel);
  ref::conv2d_nhwc_f32(in.data(), H, W, Ci, packed.data(), with_bias ? bias.data() : nullptr, Co, kh, kw, stride, pad,
                       out.data());
  EXPECT_EQ(out.back(), kSentinel) << "wrote past Ho*Wo*Co";
  for (int64_t oy = 0; oy < Ho; ++oy)
    for (int64_t ox = 0; ox < Wo; ++ox)
      for (int64_t o = 0; o < Co; ++o) {
        double acc = with_bias ? bias[o] : 0.0, mag = std::fabs(acc);
        for (int64_t i = 0; i < Ci; ++i)
          for (int ky = 0; ky < kh; ++ky)
            for (int kx = 0; kx < kw; ++kx) {
              const int64_t iy = oy * stride - pad + ky, ix = ox * stride - pad + kx;
              if (iy < 0 || iy >= H || ix < 0 || ix >= W) continue;
              const double t = static_cast<double>(w_oihw[((o * Ci + i) * kh + ky) * kw + kx]) * in[(iy * W + ix) * Ci + i];
              acc += t;
              mag += std::fabs(t);
            }
        ASSERT_NEAR(out[(oy * Wo + ox) * Co + o], acc, 2e-6 * mag + 1e-7)
            << H << "x" << W << "x" << Ci << " -> " << Co << " k" << kh << " s" << stride << " p" << pad << " at " << oy
            << "," << ox << "," << o;
      }
}

TEST(KernelsRef, Conv3x3Stride1Pad1) {
  check_conv(7, 9, 5, 6, 3, 3, 1, 1, true, 1);
  check_conv(1, 1, 3, 2, 3, 3, 1, 1, true, 2);  // only the centre tap is inside
  check_conv(4, 11, 16, 8, 3, 3, 1, 1, false, 3);
}

TEST(KernelsRef, Conv3x3Stride2Pad1) {
  check_conv(7, 10, 4, 3, 3, 3, 2, 1, true, 4);  // -> 4 x 5
  check_conv(2, 5, 8, 8, 3, 3, 2, 1, true, 5);   // the tiny FPN level 3: -> 1 x 3
  check_conv(8, 22, 3, 5, 3, 3, 2, 1, true, 6);
}

TEST(KernelsRef, Conv1x1AndPatchConvs) {
  check_conv(5, 3, 7, 9, 1, 1, 1, 0, true, 7);
  check_conv(6, 8, 3, 4, 2, 2, 2, 0, true, 8);    // patchify-like: kernel = stride
  check_conv(32, 48, 3, 2, 16, 16, 16, 0, true, 9);  // patch embedding: 2 x 3 outputs
  check_conv(9, 7, 2, 3, 3, 5, 1, 2, true, 10);   // non-square kernel
}

TEST(KernelsRef, PackConvWeightLayout) {
  // [Co=2][Ci=3][kh=2][kw=2] with value = 1000 o + 100 i + 10 y + x.
  float w[2 * 3 * 2 * 2], p[2 * 3 * 2 * 2];
  for (int o = 0; o < 2; ++o)
    for (int i = 0; i < 3; ++i)
      for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 2; ++x) w[((o * 3 + i) * 2 + y) * 2 + x] = static_cast<float>(1000 * o + 100 * i + 10 * y + x);
  ref::pack_conv_weight(w, 2, 3, 2, 2, p);
  for (int o = 0; o < 2; ++o)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x)
        for (int i = 0; i < 3; ++i)
          EXPECT_EQ(p[((o * 2 + y) * 2 + x) * 3 + i], static_cast<float>(1000 * o + 100 * i + 10 * y + x));
}

TEST(KernelsRef, UpsampleNearestIntegerRule) {
  const int64_t H = 5, W = 3, C = 2, Ho = 11, Wo = 7;
  std::vector<float> in(H * W * C);
  for (int64_t i = 0; i < H * W * C; ++i) in[i] = static_cast<float>(i);
  std::vector<float> out(Ho * Wo * C, kSentinel);
  ref::upsample_nearest_nhwc_f32(in.data(), H, W, C, Ho, Wo, out.data(), false);
  // The integer rule src = dst * in / out: for 5 -> 11 rows that is 0,0,0,1,1,2,2,3,3,4,4
  // (a float "round(dst * 5/11)" or align_corners rule gives other rows).
  const int64_t rows[11] = {0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4};
  const int64_t cols[7] = {0, 0, 0, 1, 1, 2, 2};
  for (int64_t y = 0; y < Ho; ++y)
    for (int64_t x = 0; x < Wo; ++x)
      for (int64_t c = 0; c < C; ++c) {
        ASSERT_EQ(y * H / Ho, rows[y]);
        ASSERT_EQ(out[(y * Wo + x) * C + c], in[(rows[y] * W + cols[x]) * C + c]) << y << "," << x << "," << c;
      }
  // add = true accumulates onto out; 2x upsampling as in the FPN.
  std::vector<float> acc(2 * H * 2 * W * C, 0.5f);
  ref::upsample_nearest_nhwc_f32(in.data(), H, W, C, 2 * H, 2 * W, acc.data(), true);
  for (int64_t y = 0; y < 2 * H; ++y)
    for (int64_t x = 0; x < 2 * W; ++x)
      for (int64_t c = 0; c < C; ++c)
        ASSERT_EQ(acc[(y * 2 * W + x) * C + c], 0.5f + in[((y / 2) * W + x / 2) * C + c]);
}

TEST(KernelsRef, MaxPool2x2OddSizes) {
  const int64_t H = 5, W = 7, C = 3;
  std::mt19937 rng(9);
  const std::vector<float> in = randv(rng, H * W * C, -10.0f, -1.0f);  // all negative: no 0 init
  std::vector<float> out(2 * 3 * C + 1, kSentinel);
  ref::maxpool2x2_nhwc_f32(in.data(), H, W, C, out.data());
  EXPECT_EQ(out.back(), kSentinel) << "output is floor(5/2) x floor(7/2)";
  for (int64_t y = 0; y < 2; ++y)
    for (int64_t x = 0; x < 3; ++x)
      for (int64_t c = 0; c < C; ++c) {
        float m = -std::numeric_limits<float>::infinity();
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) m = std::max(m, in[((2 * y + dy) * W + 2 * x + dx) * C + c]);
        ASSERT_EQ(out[(y * 3 + x) * C + c], m);
      }
}

// ---- multi-scale deformable attention ------------------------------------------------

struct Levels {
  std::vector<int32_t> hw;
  std::vector<int64_t> start;
  int64_t keys = 0;
  explicit Levels(std::vector<std::pair<int, int>> shapes) {
    for (auto [h, w] : shapes) {
      hw.push_back(h), hw.push_back(w);
      start.push_back(keys);
      keys += static_cast<int64_t>(h) * w;
    }
  }
  ref::MsdaLevels view() const { return ref::MsdaLevels{static_cast<int>(start.size()), hw.data(), start.data()}; }
};

// mmcv's multi_scale_deformable_attn_pytorch in double: grid_sample, bilinear, zeros
// padding, align_corners=False.
std::vector<double> naive_msda(const std::vector<float>& value, const Levels& lv, int64_t heads, int64_t hd,
                               const std::vector<float>& loc, const std::vector<float>& aw, int64_t nq, int64_t P) {
  const int64_t C = heads * hd, L = static_cast<int64_t>(lv.start.size());
  std::vector<double> out(static_cast<size_t>(nq * C), 0.0);
  for (int64_t q = 0; q < nq; ++q)
    for (int64_t h = 0; h < heads; ++h)
      for (int64_t l = 0; l < L; ++l) {
        const int64_t H = lv.hw[2 * l], W = lv.hw[2 * l + 1];
        for (int64_t p = 0; p < P; ++p) {
          const int64_t i = ((q * heads + h) * L + l) * P + p;
          const double x = loc[2 * i], y = loc[2 * i + 1];
          if (!std::isfinite(x) || !std::isfinite(y) || std::fabs(x) > 1e6 || std::fabs(y) > 1e6) continue;
          const double px = x * W - 0.5, py = y * H - 0.5;
          const double x0 = std::floor(px), y0 = std::floor(py);
          for (int cy = 0; cy < 2; ++cy)
            for (int cx = 0; cx < 2; ++cx) {
              const double xi = x0 + cx, yi = y0 + cy;
              if (xi < 0 || xi >= W || yi < 0 || yi >= H) continue;
              const double wx = cx ? px - x0 : 1 - (px - x0), wy = cy ? py - y0 : 1 - (py - y0);
              const int64_t key = lv.start[l] + static_cast<int64_t>(yi) * W + static_cast<int64_t>(xi);
              for (int64_t d = 0; d < hd; ++d)
                out[q * C + h * hd + d] += static_cast<double>(aw[i]) * wx * wy * value[key * C + h * hd + d];
            }
        }
      }
  return out;
}

TEST(KernelsRef, MsdaMatchesNaiveBilinearNonSquareLevels) {
  const Levels lv({{3, 5}, {4, 2}, {1, 7}, {6, 6}});
  const int64_t heads = 2, hd = 3, nq = 9, P = 3, L = 4;
  std::mt19937 rng(21);
  const std::vector<float> value = randv(rng, static_cast<size_t>(lv.keys * heads * hd));
  const std::vector<float> loc = randv(rng, static_cast<size_t>(nq * heads * L * P * 2), -0.3f, 1.3f);
  const std::vector<float> aw = randv(rng, static_cast<size_t>(nq * heads * L * P), 0.0f, 1.0f);
  std::vector<float> out(static_cast<size_t>(nq * heads * hd), std::numeric_limits<float>::quiet_NaN());
  ref::msda_f32(value.data(), lv.view(), heads, hd, loc.data(), aw.data(), nq, P, out.data(), false);
  const std::vector<double> want = naive_msda(value, lv, heads, hd, loc, aw, nq, P);
  int nonzero = 0;
  for (size_t i = 0; i < out.size(); ++i) {
    ASSERT_NEAR(out[i], want[i], 1e-5) << i;
    nonzero += want[i] != 0.0;
  }
  EXPECT_GT(nonzero, static_cast<int>(out.size()) / 2);

  // accumulate adds to what is there.
  std::vector<float> acc(out.size(), 0.75f);
  ref::msda_f32(value.data(), lv.view(), heads, hd, loc.data(), aw.data(), nq, P, acc.data(), true);
  for (size_t i = 0; i < acc.size(); ++i) ASSERT_NEAR(acc[i], 0.75 + want[i], 1e-5) << i;
}

// One level H x W, one head, hd 2, one query with the given taps (weight 1 each).
std::vector<float> msda_taps(int H, int W, const std::vector<std::pair<float, float>>& taps,
                             const std::vector<float>& value) {
  const Levels lv({{H, W}});
  std::vector<float> loc, aw;
  for (auto [x, y] : taps) loc.push_back(x), loc.push_back(y), aw.push_back(1.0f);
  std::vector<float> out(2, std::numeric_limits<float>::quiet_NaN());
  ref::msda_f32(value.data(), lv.view(), 1, 2, loc.data(), aw.data(), 1, static_cast<int64_t>(taps.size()), out.data(),
                false);
  return out;
}

TEST(KernelsRef, MsdaCornersAtHalfPixelOutside) {
  const int H = 3, W = 5;
  std::vector<float> value(H * W * 2);
  for (int i = 0; i < H * W; ++i) value[2 * i] = static_cast<float>(i + 1), value[2 * i + 1] = -static_cast<float>(i + 1);
  auto v = [&](int y, int x) { return value[2 * (y * W + x)]; };
  // loc 0 -> pixel -0.5, loc 1 -> pixel W - 0.5: half the weight on the edge pixel, per axis.
  EXPECT_FLOAT_EQ(msda_taps(H, W, {{0.0f, 0.0f}}, value)[0], 0.25f * v(0, 0));
  EXPECT_FLOAT_EQ(msda_taps(H, W, {{1.0f, 1.0f}}, value)[0], 0.25f * v(H - 1, W - 1));
  EXPECT_FLOAT_EQ(msda_taps(H, W, {{1.0f, 0.0f}}, value)[0], 0.25f * v(0, W - 1));
  EXPECT_FLOAT_EQ(msda_taps(H, W, {{0.0f, 1.0f}}, value)[1], -0.25f * v(H - 1, 0));
  // On a pixel centre: exactly that pixel.
  EXPECT_FLOAT_EQ(msda_taps(H, W, {{2.5f / W, 1.5f / H}}, value)[0], v(1, 2));
  // Edge row centre: px = -0.5, py on row 1's centre.
  EXPECT_FLOAT_EQ(msda_taps(H, W, {{0.0f, 1.5f / H}}, value)[0], 0.5f * v(1, 0));
  // A whole pixel outside (pixel -1 or W): nothing.
  EXPECT_EQ(msda_taps(H, W, {{-0.5f / W, 0.5f}}, value)[0], 0.0f);
  EXPECT_EQ(msda_taps(H, W, {{(W + 0.5f) / W, 0.5f}}, value)[0], 0.0f);
  EXPECT_EQ(msda_taps(H, W, {{0.5f, -0.5f / H}}, value)[0], 0.0f);
  EXPECT_EQ(msda_taps(H, W, {{0.5f, (H + 0.5f) / H}}, value)[0], 0.0f);
  // Slightly inside that: a small contribution from the edge pixel.
  const float in = msda_taps(H, W, {{-0.4f / W, 1.5f / H}}, value)[0];
  EXPECT_NEAR(in, 0.1f * v(1, 0), 1e-5);
}

TEST(KernelsRef, MsdaFarOutsideAndNaNContributeNothing) {
  const int H = 4, W = 6;
  std::mt19937 rng(5);
  const std::vector<float> value = randv(rng, H * W * 2);
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<std::pair<float, float>> junk = {
      {1e30f, 0.5f}, {0.5f, 1e30f}, {-1e30f, -1e30f}, {nan, 0.5f}, {0.5f, nan}, {inf, 0.5f},
      {-inf, 0.5f},  {2.0f, 0.5f},  {-1.0f, 0.5f},    {0.5f, 3e9f}, {1e20f, -1e20f}, {nan, nan},
  };
  const std::vector<float> only_junk = msda_taps(H, W, junk, value);
  EXPECT_EQ(only_junk[0], 0.0f);
  EXPECT_EQ(only_junk[1], 0.0f);
  // Mixed with one valid tap, the result is the valid tap alone.
  std::vector<std::pair<float, float>> mixed = junk;
  mixed.insert(mixed.begin() + 5, {0.37f, 0.61f});
  const std::vector<float> a = msda_taps(H, W, mixed, value);
  const std::vector<float> b = msda_taps(H, W, {{0.37f, 0.61f}}, value);
  EXPECT_TRUE(std::isfinite(a[0]) && std::isfinite(a[1]));
  EXPECT_FLOAT_EQ(a[0], b[0]);
  EXPECT_FLOAT_EQ(a[1], b[1]);
  EXPECT_NE(b[0], 0.0f);
}

TEST(KernelsRef, MsdaValueLayoutHeadsAndLevelStarts) {
  // Each head reads its own channel slice; each level its own keys.
  const Levels lv({{2, 3}, {1, 2}});
  const int64_t heads = 3, hd = 2, C = heads * hd;
  std::vector<float> value(static_cast<size_t>(lv.keys * C));
  for (int64_t k = 0; k < lv.keys; ++k)
    for (int64_t c = 0; c < C; ++c) value[k * C + c] = static_cast<float>(100 * k + c);
  // Query 0: head h samples level 1 at the centre of key (0, 1) (= key 7) with weight h+1,
  // and level 0 with zero weight.
  std::vector<float> loc(heads * 2 * 1 * 2), aw(heads * 2 * 1);
  for (int64_t h = 0; h < heads; ++h) {
    loc[((h * 2 + 0) * 1) * 2] = 0.5f, loc[((h * 2 + 0) * 1) * 2 + 1] = 0.5f, aw[h * 2 + 0] = 0.0f;
    loc[((h * 2 + 1) * 1) * 2] = 0.75f, loc[((h * 2 + 1) * 1) * 2 + 1] = 0.5f, aw[h * 2 + 1] = static_cast<float>(h + 1);
  }
  std::vector<float> out(C);
  ref::msda_f32(value.data(), lv.view(), heads, hd, loc.data(), aw.data(), 1, 1, out.data(), false);
  for (int64_t h = 0; h < heads; ++h)
    for (int64_t d = 0; d < hd; ++d)
      EXPECT_FLOAT_EQ(out[h * hd + d], static_cast<float>((h + 1) * (100 * 7 + h * hd + d))) << h << "," << d;
}

}  // namespace
}  // namespace dtrt
