// DINOv3's RoPE (runtime/kernels/ref/rope.h) and LayerScale (ref::layerscale_add_f32)
// against formulas written here in double precision, and the property RoPE exists for:
// after rotation, q·k depends only on the offset between the two patches. Then every kernel
// set's versions against the references, bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/ref/norm_act.h"
#include "runtime/kernels/ref/rope.h"

namespace dtrt {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<float> randv(std::mt19937& rng, size_t n) {
  std::uniform_real_distribution<float> d(-1.0f, 1.0f);
  std::vector<float> v(n);
  for (float& x : v) x = d(rng);
  return v;
}

struct Tables {
  int64_t hp, wp, hd;
  std::vector<float> cos, sin;
  Tables(int64_t h, int64_t w, int64_t d, double theta)
      : hp(h), wp(w), hd(d), cos(static_cast<size_t>(h * w * d / 2)), sin(cos.size()) {
    ref::rope_tables_dinov3(hp, wp, hd, theta, cos.data(), sin.data());
  }
};

TEST(Rope, TablesAreTheDinov3Angles) {
  // A non-square grid, so that exchanging the axes would show.
  const Tables t(4, 11, 32, 100.0);
  for (int64_t py = 0; py < 4; ++py)
    for (int64_t px = 0; px < 11; ++px)
      for (int64_t i = 0; i < 16; ++i) {
        const bool y_axis = i < 8;  // first hd/4 entries: y frequencies
        const int64_t j = y_axis ? i : i - 8;
        const double coord = y_axis ? (2.0 * (py + 0.5) / 4 - 1.0) : (2.0 * (px + 0.5) / 11 - 1.0);
        const double angle = 2.0 * kPi * coord * std::pow(100.0, -4.0 * j / 32.0);
        const size_t at = static_cast<size_t>((py * 11 + px) * 16 + i);
        EXPECT_NEAR(t.cos[at], std::cos(angle), 1e-7) << py << " " << px << " " << i;
        EXPECT_NEAR(t.sin[at], std::sin(angle), 1e-7) << py << " " << px << " " << i;
      }
  // The first frequency is 1: the corner patch of a 4-row grid sits at y = -0.75.
  EXPECT_NEAR(t.cos[0], std::cos(2.0 * kPi * -0.75), 1e-7);
}

TEST(Rope, RotateHalfMatchesTheFormulaAndLeavesPaddingAlone) {
  std::mt19937 rng(3);
  const int64_t rows = 5, heads = 3, hd = 8, half = 4, ldx = heads * hd + 7, ldcs = half + 2;
  const std::vector<float> x0 = randv(rng, static_cast<size_t>(rows * ldx));
  const std::vector<float> c = randv(rng, static_cast<size_t>(rows * ldcs)), s = randv(rng, c.size());
  std::vector<float> x = x0;
  ref::rope_rotate_half_f32(x.data(), rows, ldx, heads, hd, c.data(), s.data(), ldcs);
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t h = 0; h < heads; ++h)
      for (int64_t i = 0; i < half; ++i) {
        const size_t a = static_cast<size_t>(r * ldx + h * hd + i), b = a + half;
        const double cc = c[static_cast<size_t>(r * ldcs + i)], ss = s[static_cast<size_t>(r * ldcs + i)];
        EXPECT_NEAR(x[a], x0[a] * cc - x0[b] * ss, 1e-6);
        EXPECT_NEAR(x[b], x0[b] * cc + x0[a] * ss, 1e-6);
      }
    for (int64_t p = heads * hd; p < ldx; ++p)
      EXPECT_EQ(x[static_cast<size_t>(r * ldx + p)], x0[static_cast<size_t>(r * ldx + p)]) << "padding written";
  }
  ref::rope_rotate_half_f32(x.data(), 0, ldx, heads, hd, c.data(), s.data(), ldcs);  // zero rows: no-op
}

// q at patch a and k at patch b, rotated with the real tables: their dot product.
double rotated_dot(const Tables& t, const std::vector<float>& q, const std::vector<float>& k, int64_t a, int64_t b) {
  std::vector<float> qa = q, kb = k;
  const int64_t half = t.hd / 2;
  ref::rope_rotate_half_f32(qa.data(), 1, t.hd, 1, t.hd, t.cos.data() + a * half, t.sin.data() + a * half, half);
  ref::rope_rotate_half_f32(kb.data(), 1, t.hd, 1, t.hd, t.cos.data() + b * half, t.sin.data() + b * half, half);
  double dot = 0.0;
  for (int64_t i = 0; i < t.hd; ++i) dot += static_cast<double>(qa[static_cast<size_t>(i)]) * kb[static_cast<size_t>(i)];
  return dot;
}

TEST(Rope, DotProductDependsOnlyOnTheOffset) {
  std::mt19937 rng(11);
  const Tables t(16, 44, 64, 100.0);  // the ecu grid and head dim
  const std::vector<float> q = randv(rng, 64), k = randv(rng, 64);
  const auto at = [](int64_t py, int64_t px) { return py * 44 + px; };
  // The same offset (+2 rows, -5 columns) at three places of the grid.
  const double d0 = rotated_dot(t, q, k, at(3, 20), at(5, 15));
  EXPECT_NEAR(rotated_dot(t, q, k, at(0, 5), at(2, 0)), d0, 1e-4);
  EXPECT_NEAR(rotated_dot(t, q, k, at(13, 43), at(15, 38)), d0, 1e-4);
  // Another offset gives another product (the rotation is not the identity).
  EXPECT_GT(std::fabs(rotated_dot(t, q, k, at(3, 20), at(3, 15)) - d0), 1e-3);
  // Rotation keeps each pair's length.
  std::vector<float> r = q;
  ref::rope_rotate_half_f32(r.data(), 1, 64, 1, 64, t.cos.data() + 100 * 32, t.sin.data() + 100 * 32, 32);
  for (int i = 0; i < 32; ++i)
    EXPECT_NEAR(std::hypot(r[i], r[i + 32]), std::hypot(q[i], q[i + 32]), 1e-6);
}

TEST(LayerScale, AddsTheScaledBranch) {
  std::mt19937 rng(5);
  const int64_t rows = 3, C = 7;
  const std::vector<float> x = randv(rng, rows * C), t = randv(rng, rows * C), g = randv(rng, C);
  std::vector<float> y(x.size());
  ref::layerscale_add_f32(x.data(), t.data(), g.data(), rows, C, y.data());
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < C; ++c) {
      const size_t i = static_cast<size_t>(r * C + c);
      EXPECT_FLOAT_EQ(y[i], x[i] + g[static_cast<size_t>(c)] * t[i]);
    }
  std::vector<float> inplace = x;  // y may alias x (the block does)
  ref::layerscale_add_f32(inplace.data(), t.data(), g.data(), rows, C, inplace.data());
  EXPECT_EQ(inplace, y);
}

std::vector<const kern::KernelSet*> every_set() {
  const kern::KernelSet* all[kern::kMaxKernelSets];
  return std::vector<const kern::KernelSet*>(all, all + kern::available_kernels(all, kern::kMaxKernelSets));
}

// Odd half-heads (tails of a vector), several heads per row, row strides past the heads,
// and values that would round differently under an FMA.
TEST(RopeKernels, EverySetIsBitExactWithTheReference) {
  std::mt19937 rng(11);
  for (const kern::KernelSet* ks : every_set())
    for (int64_t hd : {2, 6, 34, 64, 96})
      for (int64_t heads : {1, 12}) {
        const int64_t rows = 5, ldx = heads * hd + 3, half = hd / 2, ldcs = half + 1;
        const std::vector<float> x = randv(rng, rows * ldx), c = randv(rng, rows * ldcs), s = randv(rng, rows * ldcs);
        std::vector<float> want = x, got = x;
        ref::rope_rotate_half_f32(want.data(), rows, ldx, heads, hd, c.data(), s.data(), ldcs);
        ks->rope_rotate_half_f32(got.data(), rows, ldx, heads, hd, c.data(), s.data(), ldcs);
        ASSERT_EQ(std::memcmp(want.data(), got.data(), want.size() * sizeof(float)), 0)
            << ks->name << " hd " << hd << " heads " << heads;
      }
}

TEST(LayerScaleKernels, EverySetIsBitExactWithTheReference) {
  std::mt19937 rng(12);
  for (const kern::KernelSet* ks : every_set())
    for (int64_t C : {1, 7, 16, 33, 384}) {
      const int64_t rows = 4;
      const std::vector<float> x = randv(rng, rows * C), t = randv(rng, rows * C), g = randv(rng, C);
      std::vector<float> want(x.size()), got(x.size()), inplace = x;
      ref::layerscale_add_f32(x.data(), t.data(), g.data(), rows, C, want.data());
      ks->layerscale_add_f32(x.data(), t.data(), g.data(), rows, C, got.data());
      ks->layerscale_add_f32(inplace.data(), t.data(), g.data(), rows, C, inplace.data());
      ASSERT_EQ(std::memcmp(want.data(), got.data(), want.size() * sizeof(float)), 0) << ks->name << " C " << C;
      ASSERT_EQ(std::memcmp(want.data(), inplace.data(), want.size() * sizeof(float)), 0) << ks->name << " in place";
    }
}

}  // namespace
}  // namespace dtrt
