// The task heads' reference kernels (runtime/graph/heads.h) against direct formulas, and
// the heads themselves (runtime/graph/heads_exec.h): running them in row bands must not
// change what they compute, on every band size and kernel set; the weight walk lists
// every quantisable Linear exactly once.
#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "host/config_json.h"
#include "host/seeded_init.h"
#include "host/thread_pool.h"
#include "runtime/graph/decoder_weights.h"
#include "runtime/graph/heads.h"
#include "runtime/graph/heads_exec.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {
namespace {

using heads::MapRows;

std::vector<float> random_floats(size_t n, uint64_t seed) {
  SplitMix64 rng{seed};
  std::vector<float> v(n);
  for (float& x : v) x = rng.uniform(-1.0f, 1.0f);
  return v;
}

TEST(Heads, DepthwiseConvOnABandEqualsTheWholeMap) {
  const int64_t H = 9, W = 7, C = 5;
  const std::vector<float> map = random_floats(H * W * C, 1), w = random_floats(C * 9, 2), b = random_floats(C, 3);
  std::vector<float> whole(H * W * C);
  heads::depthwise_conv3x3_rows_f32(heads::whole_map(map.data(), H, W, C), w.data(), b.data(), 0, H, whole.data());
  // A direct formula for one interior and one corner pixel.
  for (auto [y, x] : {std::pair<int64_t, int64_t>{4, 3}, {0, 0}, {H - 1, W - 1}})
    for (int64_t c = 0; c < C; ++c) {
      double want = b[c];
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
          if (y + dy >= 0 && y + dy < H && x + dx >= 0 && x + dx < W)
            want += w[c * 9 + (dy + 1) * 3 + dx + 1] * map[((y + dy) * W + x + dx) * C + c];
      EXPECT_NEAR(whole[(y * W + x) * C + c], want, 1e-5) << y << "," << x;
    }
  // Rows [3, 6) from a band holding rows [2, 7) only.
  const MapRows band{map.data() + 2 * W * C, 2, 5, H, W, C};
  std::vector<float> part(3 * W * C);
  heads::depthwise_conv3x3_rows_f32(band, w.data(), b.data(), 3, 6, part.data());
  EXPECT_EQ(std::memcmp(part.data(), whole.data() + 3 * W * C, part.size() * sizeof(float)), 0);
}

// The depthwise conv on every kernel set this CPU runs (x86-avx512: a vector kernel) is
// the reference bit for bit: random maps with channel counts around the vector width and
// the 64-channel block, one-pixel-wide and one-row maps, rows wide enough for runs of four
// inner pixels (with every remainder), bands whose rows start inside a taller map, no bias,
// an empty row range, and maps and outputs at odd float offsets (misaligned), with NaN in
// the output beforehand (every element must be written) and NaN/Inf in the input
// (propagated the same way).
// Every kernel set's output, run(ks, out) writing n floats at `misalign` floats into a buffer,
// against the reference's want (same offset), bit for bit; one NaN past the n floats must stay
// (nothing written past the output; it also keeps the pointer non-null for memcmp when n = 0).
template <typename Run>
void expect_every_set_bit_identical(const std::vector<float>& want, size_t misalign, size_t n,
                                    const std::string& what, Run run) {
  const kern::KernelSet* sets[8];
  const int n_sets = kern::available_kernels(sets, 8);
  std::vector<float> got(misalign + n + 1);
  for (int s = 0; s < n_sets; ++s) {
    std::fill(got.begin(), got.end(), NAN);
    run(*sets[s], got.data() + misalign);
    EXPECT_EQ(0, std::memcmp(got.data() + misalign, want.data() + misalign, n * sizeof(float)))
        << sets[s]->name << " " << what;
    EXPECT_TRUE(std::isnan(got[misalign + n])) << sets[s]->name << ": wrote past the output, " << what;
  }
}

struct DepthwiseCase {
  int64_t H, W, C, y0, y1, row0;
  bool bias;
};
const DepthwiseCase kDepthwiseCases[] = {
    {5, 7, 1, 0, 5, 0, true},   {4, 3, 15, 0, 4, 0, true},  {6, 5, 16, 1, 5, 0, true},   {3, 9, 17, 0, 3, 0, false},
    {7, 4, 63, 2, 6, 1, true},  {2, 6, 64, 0, 2, 0, true},  {5, 5, 65, 0, 5, 0, true},   {1, 11, 130, 0, 1, 0, true},
    {9, 1, 33, 0, 9, 0, true},  {8, 6, 128, 3, 7, 2, true}, {4, 4, 20, 2, 2, 0, true},   {1, 1, 48, 0, 1, 0, false},
    // rows wide enough for runs of whole inner pixels, with every remainder
    {4, 37, 16, 0, 4, 0, true}, {3, 23, 32, 1, 3, 0, true}, {2, 10, 16, 0, 2, 0, true},  {5, 11, 48, 2, 5, 1, false},
    {3, 12, 8, 0, 3, 0, true},  {2, 2, 16, 0, 2, 0, true}};

// Each case's map (the band holds rows [row0, H)) at `misalign` floats, with a NaN and an
// Inf in it, and its weights and bias.
struct DepthwiseInput {
  std::vector<float> map, w, b;
  MapRows in;
  size_t n_out;
  std::string what;
  DepthwiseInput(const DepthwiseCase& k, int64_t misalign, uint64_t seed) {
    const int64_t band_rows = k.H - k.row0;
    map = random_floats(misalign + band_rows * k.W * k.C, seed);
    if (k.C > 2 && map.size() > 10) map[misalign + 1] = NAN, map[misalign + 2] = INFINITY;
    w = random_floats(k.C * 9, seed + 1), b = random_floats(k.C, seed + 2);
    in = MapRows{map.data() + misalign, k.row0, band_rows, k.H, k.W, k.C};
    n_out = static_cast<size_t>((k.y1 - k.y0) * k.W * k.C);
    what = "H " + std::to_string(k.H) + " W " + std::to_string(k.W) + " C " + std::to_string(k.C) + " rows " +
           std::to_string(k.y0) + "-" + std::to_string(k.y1) + " misalign " + std::to_string(misalign);
  }
  const float* bias(const DepthwiseCase& k) const { return k.bias ? b.data() : nullptr; }
};

TEST(Heads, DepthwiseConvEveryKernelSetIsBitIdenticalToTheReference) {
  uint64_t seed = 40;
  for (const DepthwiseCase& k : kDepthwiseCases)
    for (int64_t misalign : {0, 3}) {
      const DepthwiseInput d(k, misalign, seed += 3);
      std::vector<float> want(d.n_out + misalign + 1, NAN);
      heads::depthwise_conv3x3_rows_f32(d.in, d.w.data(), d.bias(k), k.y0, k.y1, want.data() + misalign);
      expect_every_set_bit_identical(want, misalign, d.n_out, d.what, [&](const kern::KernelSet& ks, float* out) {
        heads::depthwise_conv3x3_rows(ks, d.in, d.w.data(), d.bias(k), k.y0, k.y1, out);
      });
    }
}

// The deblocking's fused DW3×3 + GELU is, on every set, that set's conv and then its
// gelu_f32 over the output, bit for bit (x86-avx512 applies GELU before the store); the
// same cases, so the NaN and Inf inputs go through GELU too.
TEST(Heads, DepthwiseConvWithGeluIsTheConvThenGeluOnEverySet) {
  const kern::KernelSet* sets[8];
  const int n_sets = kern::available_kernels(sets, 8);
  uint64_t seed = 140;
  for (const DepthwiseCase& k : kDepthwiseCases)
    for (int64_t misalign : {0, 3}) {
      const DepthwiseInput d(k, misalign, seed += 3);
      for (int s = 0; s < n_sets; ++s) {
        std::vector<float> want(d.n_out + misalign + 1, NAN), got(d.n_out + misalign + 1, NAN);
        heads::depthwise_conv3x3_rows(*sets[s], d.in, d.w.data(), d.bias(k), k.y0, k.y1, want.data() + misalign);
        sets[s]->gelu_f32(want.data() + misalign, static_cast<int64_t>(d.n_out));
        heads::depthwise_conv3x3_gelu_rows(*sets[s], d.in, d.w.data(), d.bias(k), k.y0, k.y1, got.data() + misalign);
        EXPECT_EQ(0, std::memcmp(got.data() + misalign, want.data() + misalign, d.n_out * sizeof(float)))
            << sets[s]->name << " " << d.what;
        EXPECT_TRUE(std::isnan(got[misalign + d.n_out])) << sets[s]->name << ": wrote past the output, " << d.what;
      }
    }
}

// The depth head's a·softplus(x) + b on every set against softplus in double (PyTorch's:
// x past the threshold 20 as it is, else log1p(exp(x))): within 3e-7 of |a·softplus(x)|
// plus an ulp of the sum (and 1e-37: exp(x) below float's normal range is not resolved);
// NaN stays NaN, ±Inf give Inf and b, a product past float's range Inf. Values across the threshold, where exp underflows,
// around 0, and every tail length at odd offsets; nothing written past n.
TEST(Heads, SoftplusAffineIsPyTorchsSoftplusOnEverySet) {
  std::vector<float> x = {0.0f,   -0.0f,  1e-8f,   -1e-8f, 0.5f,  -0.5f, 1.0f,     -1.0f,     19.999f,   20.0f,
                          20.001f, 25.0f, 88.0f,   100.0f, -20.0f, -30.0f, -80.0f, -87.0f,    -88.5f,    -100.0f,
                          -104.0f, 3e38f, -3e38f,  1e-40f, 5.0f,   -5.0f, 10.0f,    -10.0f,    INFINITY,  -INFINITY};
  SplitMix64 rng{77};
  for (int i = 0; i < 300; ++i) x.push_back(rng.uniform(-40.0f, 40.0f));
  const float ab[][2] = {{1.0f, 0.0f}, {0.37f, 1.25f}, {2.5f, -3.0f}};
  const kern::KernelSet* sets[8];
  const int n_sets = kern::available_kernels(sets, 8);
  for (const auto& p : ab)
    for (size_t n : {x.size(), size_t{0}, size_t{1}, size_t{15}, size_t{17}, size_t{31}})
      for (size_t misalign : {size_t{0}, size_t{5}})
        for (int s = 0; s < n_sets; ++s) {
          std::vector<float> y(misalign + n + 1, NAN);
          std::copy(x.begin(), x.begin() + static_cast<std::ptrdiff_t>(n), y.begin() + misalign);
          y[misalign + n] = 42.0f;
          heads::softplus_affine(*sets[s], y.data() + misalign, static_cast<int64_t>(n), p[0], p[1]);
          for (size_t i = 0; i < n; ++i) {
            const double v = x[i], sp = v > 20.0 ? v : std::log1p(std::exp(v));
            const double want = p[0] * sp + p[1], got = y[misalign + i];
            const std::string what = std::string(sets[s]->name) + " x " + std::to_string(v) + " a " +
                                     std::to_string(p[0]) + " b " + std::to_string(p[1]);
            if (std::isnan(v)) {
              EXPECT_TRUE(std::isnan(got)) << what;
            } else if (std::fabs(want) > FLT_MAX) {  // float's product overflows (a·3e38)
              EXPECT_EQ(std::copysign(double{INFINITY}, want), got) << what;
            } else {
              EXPECT_LE(std::fabs(got - want), 3e-7 * std::fabs(p[0] * sp) + 1.2e-7 * std::fabs(want) + 1e-37) << what;
            }
          }
          EXPECT_EQ(42.0f, y[misalign + n]) << sets[s]->name << ": wrote past n = " << n;
        }
  // NaN in, NaN out, on every set.
  for (int s = 0; s < n_sets; ++s) {
    float v[3] = {NAN, 1.0f, NAN};
    heads::softplus_affine(*sets[s], v, 3, 2.0f, 1.0f);
    EXPECT_TRUE(std::isnan(v[0]) && std::isnan(v[2])) << sets[s]->name;
  }
}

TEST(Heads, Im2colMatchesTheConvWeightOrderWithPaddingStrideAndRelu) {
  const int64_t H = 5, W = 4, C = 3;
  const std::vector<float> map = random_floats(H * W * C, 4);
  const int64_t Wo = 2;  // stride 2: 3 × 2 outputs
  std::vector<float> col(6 * 9 * C);
  heads::im2col3x3_f32(heads::whole_map(map.data(), H, W, C), 2, Wo, 0, 6, true, col.data());
  for (int64_t p = 0; p < 6; ++p)
    for (int64_t ci = 0; ci < C; ++ci)
      for (int ky = 0; ky < 3; ++ky)
        for (int kx = 0; kx < 3; ++kx) {
          const int64_t iy = p / Wo * 2 - 1 + ky, ix = p % Wo * 2 - 1 + kx;
          const float v = iy >= 0 && iy < H && ix >= 0 && ix < W ? map[(iy * W + ix) * C + ci] : 0.0f;
          EXPECT_EQ(col[p * 9 * C + ci * 9 + ky * 3 + kx], v > 0 ? v : 0.0f) << p << " " << ci;
        }
}

// Every set's im2col against the reference, bit for bit: channel counts around the vector
// width, both strides, a band whose first row is not 0, a start pixel inside the map, NaN,
// ±inf and −0 under the ReLU, misaligned pointers, and nothing written past the rows.
TEST(Heads, Im2colEveryKernelSetIsBitIdenticalToTheReference) {
  struct Case {
    int64_t H, W, C, row0;
    int stride;
  };
  const Case cases[] = {{5, 4, 1, 0, 1},   {4, 7, 3, 0, 2},   {6, 5, 15, 0, 1}, {5, 6, 16, 0, 2}, {7, 3, 17, 2, 1},
                        {3, 8, 32, 0, 1},  {9, 5, 48, 3, 2},  {4, 4, 130, 1, 1}, {1, 1, 64, 0, 1}, {2, 9, 33, 0, 2}};
  uint64_t seed = 70;
  for (const Case& k : cases) {
    const int64_t Ho = k.stride == 1 ? k.H : (k.H - 1) / 2 + 1, Wo = k.stride == 1 ? k.W : (k.W - 1) / 2 + 1;
    // Output rows whose taps all lie in the band [row0, H): from oy_first on.
    const int64_t oy_first = k.row0 == 0 ? 0 : k.stride == 1 ? k.row0 + 1 : (k.row0 + 2) / 2;
    if (oy_first >= Ho) continue;
    const int64_t p0 = oy_first * Wo + (Wo > 1 ? 1 : 0), n = Ho * Wo - p0;
    for (int64_t misalign : {0, 1}) {
      std::vector<float> map = random_floats(misalign + (k.H - k.row0) * k.W * k.C, ++seed);
      const float specials[] = {NAN, INFINITY, -INFINITY, -0.0f, 0.0f};
      for (size_t j = 0; j < 5 && misalign + 3 * j < map.size(); ++j) map[misalign + 3 * j] = specials[j];
      const MapRows in{map.data() + misalign, k.row0, k.H - k.row0, k.H, k.W, k.C};
      const size_t n_out = static_cast<size_t>(n * 9 * k.C);
      for (bool relu : {false, true}) {
        std::vector<float> want(n_out + misalign + 1, NAN);
        heads::im2col3x3_f32(in, k.stride, Wo, p0, n, relu, want.data() + misalign);
        const std::string what = "H " + std::to_string(k.H) + " W " + std::to_string(k.W) + " C " +
                                 std::to_string(k.C) + " stride " + std::to_string(k.stride) + " relu " +
                                 std::to_string(relu) + " misalign " + std::to_string(misalign);
        expect_every_set_bit_identical(want, misalign, n_out, what, [&](const kern::KernelSet& ks, float* out) {
          heads::im2col3x3(ks, in, k.stride, Wo, p0, n, relu, out);
        });
      }
    }
  }
}

TEST(Heads, Im2col3dGathersTheVolumeNeighbourhood) {
  const int64_t H = 4, W = 3, S = 5, C = 2;
  const std::vector<float> vol = random_floats(H * W * S * C, 5);
  const MapRows band{vol.data(), 0, 3, H, W, C};  // rows 0 … 2 of 4: all that row 1 reads
  const int64_t y = 1, x = W - 1, v0 = (y * W + x) * S;
  std::vector<float> col(S * 27 * C);
  heads::im2col3x3x3_f32(band, S, v0, S, col.data());  // the S voxels of cell (1, W − 1)
  for (int64_t z = 0; z < S; ++z)
    for (int64_t ci = 0; ci < C; ++ci)
      for (int kz = 0; kz < 3; ++kz)
        for (int ky = 0; ky < 3; ++ky)
          for (int kx = 0; kx < 3; ++kx) {
            const int64_t sy = y + ky - 1, sx = x + kx - 1, sz = z + kz - 1;
            const bool inside = sx < W && sz >= 0 && sz < S;
            const float want = inside ? vol[((sy * W + sx) * S + sz) * C + ci] : 0.0f;
            EXPECT_EQ(col[z * 27 * C + ci * 27 + kz * 9 + ky * 3 + kx], want) << z << " " << ci;
          }
}

TEST(Heads, BilinearResizeIsPyTorchsAlignCornersFalse) {
  // 1-D ×2: in (0, 1) → src (d + 0.5)/2 − 0.5 = −0.25 (clamped), 0.25, 0.75, 1.25 (clamped).
  const float in[2] = {0.0f, 1.0f};
  float out[4];
  heads::resize_bilinear_rows_f32(in, 1, 2, 1, 1, 4, 0, 1, out);
  const float want[4] = {0.0f, 0.25f, 0.75f, 1.0f};
  for (int i = 0; i < 4; ++i) EXPECT_FLOAT_EQ(out[i], want[i]) << i;
  // Any size: rows of a band equal the rows of the whole output.
  const int64_t h = 3, w = 5, C = 4, Ho = 7, Wo = 11;
  const std::vector<float> src = random_floats(h * w * C, 6);
  std::vector<float> whole(Ho * Wo * C), part(2 * Wo * C);
  heads::resize_bilinear_rows_f32(src.data(), h, w, C, Ho, Wo, 0, Ho, whole.data());
  heads::resize_bilinear_rows_f32(src.data(), h, w, C, Ho, Wo, 4, 6, part.data());
  EXPECT_EQ(std::memcmp(part.data(), whole.data() + 4 * Wo * C, part.size() * sizeof(float)), 0);
  // Same size: a copy.
  std::vector<float> same(h * w * C);
  heads::resize_bilinear_rows_f32(src.data(), h, w, C, h, w, 0, h, same.data());
  EXPECT_EQ(same, src);
}

// Every set's bilinear resize against the reference, bit for bit: ×2 (the heads' case), odd
// and shrinking sizes, the identity, widths past one tap chunk (64 pixels), channel counts
// around the vector width, a band of rows, NaN and inf in the source, misaligned pointers.
TEST(Heads, BilinearResizeEveryKernelSetIsBitIdenticalToTheReference) {
  struct Case {
    int64_t h, w, C, H, W, y0, y1;
  };
  const Case cases[] = {{4, 6, 16, 8, 12, 0, 8},   {3, 5, 17, 7, 11, 2, 6}, {5, 40, 32, 10, 80, 0, 10},
                        {6, 9, 1, 3, 4, 0, 3},     {4, 4, 48, 4, 4, 0, 4},  {2, 70, 15, 4, 140, 1, 3},
                        {1, 1, 64, 2, 2, 0, 2},    {3, 3, 130, 6, 6, 5, 6}, {4, 4, 8, 8, 8, 3, 3}};
  uint64_t seed = 90;
  for (const Case& k : cases)
    for (int64_t misalign : {0, 1}) {
      std::vector<float> src = random_floats(misalign + k.h * k.w * k.C, ++seed);
      src[misalign] = NAN;
      if (src.size() > static_cast<size_t>(misalign + 2)) src[misalign + 2] = INFINITY;
      const size_t n_out = static_cast<size_t>((k.y1 - k.y0) * k.W * k.C);
      std::vector<float> want(n_out + misalign + 1, NAN);
      heads::resize_bilinear_rows_f32(src.data() + misalign, k.h, k.w, k.C, k.H, k.W, k.y0, k.y1,
                                      want.data() + misalign);
      const std::string what = std::to_string(k.h) + "x" + std::to_string(k.w) + " -> " + std::to_string(k.H) + "x" +
                               std::to_string(k.W) + " C " + std::to_string(k.C) + " misalign " +
                               std::to_string(misalign);
      expect_every_set_bit_identical(want, misalign, n_out, what, [&](const kern::KernelSet& ks, float* out) {
        heads::resize_bilinear_rows(ks, src.data() + misalign, k.h, k.w, k.C, k.H, k.W, k.y0, k.y1, out);
      });
    }
}

TEST(Heads, TransposedConvScatterPutsEachLinearRowInItsTwoByTwoBlock) {
  const int64_t rows = 2, w = 3, C = 2;
  const std::vector<float> lin = random_floats(rows * w * 4 * C, 7);
  std::vector<float> out(2 * rows * 2 * w * C);
  heads::upsample2x2_scatter_f32(lin.data(), rows, w, C, out.data());
  for (int64_t i = 0; i < rows; ++i)
    for (int64_t j = 0; j < w; ++j)
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
          for (int64_t c = 0; c < C; ++c)
            EXPECT_EQ(out[((2 * i + a) * 2 * w + 2 * j + b) * C + c], lin[(i * w + j) * 4 * C + (a * 2 + b) * C + c]);
}

TEST(Heads, OccupancyAxisMapsVoxelCentresInMetres) {
  // SurroundOcc's 200 voxels over ±50 m from 256 samples over ±51.2 m: voxel 0's centre
  // −49.75 m sits at sample (−49.75 + 51.2)/102.4·256 − 0.5 = 3.125.
  int32_t i0[200], i1[200];
  float l1[200];
  heads::occupancy_axis(200, -50.0, 50.0, 256, -51.2, 51.2, i0, i1, l1);
  EXPECT_EQ(i0[0], 3);
  EXPECT_EQ(i1[0], 4);
  EXPECT_NEAR(l1[0], 0.125f, 1e-5f);
  EXPECT_EQ(i0[199], 251);  // 49.75 m → sample 251.875
  EXPECT_NEAR(l1[199], 0.875f, 1e-5f);
  // The same extent and count: the identity.
  heads::occupancy_axis(16, -5.0, 3.0, 16, -5.0, 3.0, i0, i1, l1);
  for (int d = 0; d < 16; ++d) EXPECT_TRUE(i0[d] == d && l1[d] == 0.0f) << d;
  // 8 slices over the same z range to 16 voxels: clamped at both ends, halfway steps inside.
  heads::occupancy_axis(16, -5.0, 3.0, 8, -5.0, 3.0, i0, i1, l1);
  EXPECT_TRUE(i0[0] == 0 && i1[0] == 1 && l1[0] == 0.0f);
  EXPECT_TRUE(i0[15] == 7 && i1[15] == 7 && l1[15] == 0.0f);
  EXPECT_TRUE(i0[1] == 0 && std::fabs(l1[1] - 0.25f) < 1e-6f);
  // A grid wider than the source: the edge value (clamped), never out of range.
  heads::occupancy_axis(10, -100.0, 100.0, 4, -1.0, 1.0, i0, i1, l1);
  for (int d = 0; d < 10; ++d) EXPECT_TRUE(i0[d] >= 0 && i1[d] <= 3 && l1[d] >= 0.0f && l1[d] <= 1.0f) << d;
  EXPECT_TRUE(i0[0] == 0 && l1[0] == 0.0f);
}

// The occupancy resampling on every kernel set (x86-avx512: a vector blend per column) is
// the reference bit for bit: class counts around the vector width, grids finer and coarser
// than the volume (clamped edges, λ = 0 taps), a band of output rows read from a band of
// volume rows, NaN and ±Inf logits, and nothing written outside the band's voxels.
TEST(Heads, OccupancyResampleEveryKernelSetIsBitIdenticalToTheReference) {
  struct Case {
    int64_t K, X, Y, Z, Hu, Wu, S, iy0, iy1;
  };
  const Case cases[] = {{1, 5, 6, 4, 4, 3, 2, 0, 6},     {16, 7, 9, 5, 5, 6, 4, 2, 7}, {17, 4, 4, 16, 3, 3, 8, 1, 3},
                        {33, 3, 10, 3, 12, 4, 3, 4, 10}, {18, 6, 6, 6, 6, 6, 6, 0, 6}};
  uint64_t seed = 90;
  for (const Case& k : cases) {
    std::vector<float> axes(static_cast<size_t>(3 * (k.X + k.Y + k.Z)));
    int32_t* ix = reinterpret_cast<int32_t*>(axes.data());
    float* lerp = axes.data() + 2 * (k.X + k.Y + k.Z);
    heads::occupancy_axis(k.X, -50.0, 50.0, k.Wu, -51.2, 51.2, ix, ix + k.X, lerp);
    heads::occupancy_axis(k.Y, -50.0, 50.0, k.Hu, -51.2, 51.2, ix + 2 * k.X, ix + 2 * k.X + k.Y, lerp + k.X);
    heads::occupancy_axis(k.Z, -5.0, 3.0, k.S, -5.0, 3.0, ix + 2 * (k.X + k.Y), ix + 2 * (k.X + k.Y) + k.Z,
                          lerp + k.X + k.Y);
    const heads::OccAxes ax = heads::occupancy_axes_view(axes.data(), k.X, k.Y, k.Z);
    // The volume rows the band reads, and only those.
    int64_t lo = k.Hu, hi = 0;
    for (int64_t iy = k.iy0; iy < k.iy1; ++iy) lo = std::min<int64_t>(lo, ax.y0[iy]), hi = std::max<int64_t>(hi, ax.y1[iy] + 1);
    const int64_t C = k.S * k.K;
    std::vector<float> vol = random_floats((hi - lo) * k.Wu * C, ++seed);
    vol[1] = NAN, vol[vol.size() / 2] = INFINITY, vol.back() = -INFINITY;
    const MapRows band{vol.data(), lo, hi - lo, k.Hu, k.Wu, C};
    const size_t n = static_cast<size_t>(k.X * k.Y * k.Z * k.K);
    std::vector<float> want(n + 1, NAN);
    heads::resample_occupancy_rows_f32(band, k.K, ax, k.X, k.Y, k.Z, k.iy0, k.iy1, want.data());
    const std::string what = "K " + std::to_string(k.K) + " X " + std::to_string(k.X) + " Y " + std::to_string(k.Y) +
                             " Z " + std::to_string(k.Z);
    expect_every_set_bit_identical(want, 0, n, what, [&](const kern::KernelSet& ks, float* out) {
      heads::resample_occupancy_rows(ks, band, k.K, ax, k.X, k.Y, k.Z, k.iy0, k.iy1, out);
    });
  }
}

// The direct int8 3×3 conv (x86-avx512) is im2col + the scalar int8 Linear bit for bit: every
// channel count it takes (4 … 64) and two it refuses, 1, 3 and 17 outputs, maps one pixel
// wide to wider than a vector's pixels with every remainder, one-row maps, a band inside a
// taller map, ReLU, inputs past the int8 range (clamped) and NaN (0), no bias, and a
// scratch for one output row at a time. A set without it must say so and write nothing.
TEST(Heads, DirectInt8ConvIsIm2colAndTheInt8Linear) {
  struct Case {
    int64_t C, N, H, W, oy0, oy1, row0;
  };
  const Case cases[] = {{16, 3, 6, 17, 0, 6, 0}, {16, 1, 4, 40, 1, 3, 0}, {4, 17, 3, 5, 0, 3, 0},
                        {8, 3, 5, 9, 2, 5, 1},   {32, 2, 3, 7, 0, 3, 0},  {64, 3, 2, 3, 0, 2, 0},
                        {16, 3, 1, 1, 0, 1, 0},  {8, 1, 7, 2, 3, 6, 2},   {12, 3, 3, 5, 0, 3, 0},
                        {128, 2, 3, 3, 0, 3, 0}};
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int n_sets = kern::available_kernels(sets, kern::kMaxKernelSets);
  const kern::KernelSet* scalar = kern::scalar_kernels();
  uint64_t seed = 120;
  int ran = 0;
  for (const Case& k : cases)
    for (bool relu : {false, true})
      for (bool bias : {true, false}) {
        const int64_t K = 9 * k.C, band_rows = std::min(k.H, k.oy1 + 1) - k.row0;
        std::vector<float> map = random_floats(band_rows * k.W * k.C, ++seed);
        for (float& v : map) v *= 4.0f;  // |x| up to 4 against in_scale 1/64: past ±127, clamped
        map[0] = NAN;
        const MapRows in{map.data(), k.row0, band_rows, k.H, k.W, k.C};
        std::vector<int8_t> w(static_cast<size_t>(k.N * K));
        SplitMix64 r{++seed};
        for (int8_t& q : w) q = static_cast<int8_t>(static_cast<int>(r.uniform(-127.0f, 127.99f)));
        std::vector<float> deq(k.N), b = random_floats(k.N, ++seed);
        std::vector<int32_t> wsum(k.N);
        const float in_scale = 1.0f / 64.0f;
        for (int64_t n = 0; n < k.N; ++n) deq[n] = in_scale * (0.001f + 0.0001f * static_cast<float>(n));
        ref::weight_row_sums_s8(w.data(), k.N, K, wsum.data());
        const int64_t px = (k.oy1 - k.oy0) * k.W;
        std::vector<float> col(static_cast<size_t>(px * K)), want(static_cast<size_t>(px * k.N) + 1, NAN);
        heads::im2col3x3_f32(in, 1, k.W, k.oy0 * k.W, px, false, col.data());
        std::vector<uint8_t> pack(kern::linear_pack_bytes(K) + 64);
        void* pk = pack.data() + (64 - reinterpret_cast<uintptr_t>(pack.data()) % 64) % 64;
        scalar->linear_s8(col.data(), px, K, K, in_scale, w.data(), deq.data(), wsum.data(), bias ? b.data() : nullptr,
                          k.N, want.data(), k.N, relu ? kern::Act::kRelu : kern::Act::kNone, nullptr, 0.0f, pk);
        for (int s = 0; s < n_sets; ++s) {
          const size_t bytes = heads::conv3x3_s8_direct_bytes(*sets[s], k.W, k.C, k.N, 1);
          const bool takes = k.C >= 4 && k.C <= 64 && 64 % k.C == 0 && sets[s] == kern::avx512_kernels();
          EXPECT_EQ(bytes > 0, takes) << sets[s]->name << " C " << k.C;
          for (size_t have : {bytes, bytes + 100000, bytes > 0 ? bytes - 1 : 100000}) {
            std::vector<uint8_t> scratch(have + 1);
            std::vector<float> got(want.size(), NAN);
            const bool ran_here = heads::conv3x3_s8_direct(*sets[s], in, w.data(), deq.data(), wsum.data(),
                                                            bias ? b.data() : nullptr, k.N, in_scale, relu, k.oy0,
                                                            k.oy1, scratch.data() + 1, have, got.data());
            const std::string what = std::string(sets[s]->name) + " C " + std::to_string(k.C) + " N " +
                                     std::to_string(k.N) + " W " + std::to_string(k.W) + " scratch " +
                                     std::to_string(have);
            ASSERT_EQ(ran_here, takes && have >= bytes) << what;
            if (!ran_here) {
              for (float v : got) ASSERT_TRUE(std::isnan(v)) << "wrote although it did not run, " << what;
              continue;
            }
            ++ran;
            ASSERT_EQ(0, std::memcmp(got.data(), want.data(), want.size() * sizeof(float))) << what;
          }
        }
      }
  bool has_avx512 = false;  // where the set runs, the fast path must have run
  for (int s = 0; s < n_sets; ++s) has_avx512 = has_avx512 || sets[s] == kern::avx512_kernels();
  if (has_avx512) {
    EXPECT_GT(ran, 0);
  }
}

// Seeded weights of a config, bound by name without a model file.
class SeededBinder final : public WeightBinder {
 public:
  explicit SeededBinder(const ModelConfig& c) {
    for (NamedTensor& t : make_seeded_weights(c, 3)) tensors_[t.name] = std::move(t.data);
  }
  const float* bind(const char* name, int, const int64_t*) override {
    auto it = tensors_.find(name);
    return it == tensors_.end() ? nullptr : it->second.data();
  }
  void bind_linear(const char* name, int ndim, const int64_t* shape, LinearW* out) override {
    WeightBinder::bind_linear(name, ndim, shape, out);
    out->name = name_copy(name);
  }

 private:
  const char* name_copy(const char* n) { return names_.emplace(n, n).first->first.c_str(); }
  std::map<std::string, std::vector<float>> tensors_;
  std::map<std::string, std::string> names_;
};

struct Heads {
  ModelConfig cfg;
  std::unique_ptr<SeededBinder> binder;
  std::unique_ptr<DecoderWeights> w = std::make_unique<DecoderWeights>();
  std::vector<float> pack = std::vector<float>(1 << 20);
  HeadCtx ctx(const kern::KernelSet* ks) {
    HeadCtx h;
    h.ks = ks;
    h.pack = pack.data() + (16 - reinterpret_cast<uintptr_t>(pack.data()) / 4 % 16) % 16;
    return h;
  }
};

std::unique_ptr<Heads> seeded_heads(const char* preset, const std::vector<std::string>& sets = {}) {
  auto h = std::make_unique<Heads>();
  EXPECT_TRUE(preset_config(preset, &h->cfg));
  for (const std::string& s : sets) EXPECT_TRUE(config_set(s, &h->cfg).ok()) << s;
  h->binder = std::make_unique<SeededBinder>(h->cfg);
  bind_decoder_weights(h->cfg, h->binder.get(), h->w.get());
  return h;
}

float* aligned(std::vector<float>* v) {
  return v->data() + (16 - reinterpret_cast<uintptr_t>(v->data()) / 4 % 16) % 16;
}

std::vector<float> view_decoder(Heads& h, const kern::KernelSet* ks, int64_t band, const std::vector<float>& tok,
                                int64_t ch) {
  const ViewDecoderPlan plan = plan_view_decoder(h.cfg, ch, band);
  std::vector<float> scratch(static_cast<size_t>(plan.total) + 16, std::nanf("")), out(plan.H * plan.W * ch, -1.0f);
  run_view_decoder(h.ctx(ks), h.cfg, h.w->sem, plan, tok.data(), ch, aligned(&scratch), out.data());
  return out;
}

double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  double m = 0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, static_cast<double>(std::fabs(a[i] - b[i])));
  return m;
}

// The last stage runs in bands; a band's halo rows must make it equal the unbanded result
// (scratch is filled with NaN first, so a row read before it is written shows).
TEST(Heads, ViewDecoderDoesNotDependOnItsBandSize) {
  auto h = seeded_heads("tiny");
  const std::vector<float> tok = random_floats(cfg_np(h->cfg) * h->cfg.dec_dim, 8);
  const kern::KernelSet* scalar = kern::scalar_kernels();
  const std::vector<float> whole = view_decoder(*h, scalar, h->cfg.img_h, tok, kSemClasses);
  for (float v : whole) ASSERT_TRUE(std::isfinite(v));
  for (int64_t band : {1, 3, 32}) {
    const std::vector<float> banded = view_decoder(*h, scalar, band, tok, kSemClasses);
    EXPECT_EQ(max_abs_diff(banded, whole), 0.0) << "band " << band;
  }
  // Every kernel set this CPU runs gives the reference's numbers, to float rounding.
  const kern::KernelSet* sets[4];
  const int n = kern::available_kernels(sets, 4);
  double mx = 0;
  for (float v : whole) mx = std::max(mx, static_cast<double>(std::fabs(v)));
  for (int i = 0; i < n; ++i) {
    const std::vector<float> fast = view_decoder(*h, sets[i], 32, tok, kSemClasses);
    EXPECT_LE(max_abs_diff(fast, whole), 1e-5 * mx + 1e-6) << sets[i]->name;
  }
}

std::vector<float> occ_head(Heads& h, const kern::KernelSet* ks, int64_t band, const std::vector<float>& scene) {
  const OccHeadPlan plan = plan_occ_head(h.cfg, band);
  std::vector<float> film(occ_film_floats(h.cfg)), axes(occ_axes_floats(h.cfg));
  init_occ_tables(h.cfg, h.w->occ, film.data(), axes.data());
  std::vector<float> scratch(static_cast<size_t>(plan.total) + 16, std::nanf(""));
  std::vector<float> out(static_cast<size_t>(plan.X * plan.Y * plan.Z) * kOccClasses, -1.0f);
  HeadPool pool;
  pool.ctx0 = h.ctx(ks);
  run_occ_head(pool, h.cfg, h.w->occ, plan, film.data(), axes.data(), scene.data(), aligned(&scratch), out.data());
  return out;
}

TEST(Heads, OccupancyHeadDoesNotDependOnItsBandSize) {
  // With a 3D refinement block (its two-row halo per band) and two transposed-conv stages.
  auto h = seeded_heads("tiny", {"occ_refine=1", "occ_up=2", "occ_vol_dim=4", "occ_grid=[40,36,6]"});
  const std::vector<float> scene = random_floats(kTokGrid * kTokGrid * h->cfg.c_tok, 9);
  const kern::KernelSet* scalar = kern::scalar_kernels();
  const std::vector<float> whole = occ_head(*h, scalar, h->cfg.occ_grid[1], scene);
  for (float v : whole) ASSERT_TRUE(std::isfinite(v));
  for (int64_t band : {1, 7}) EXPECT_EQ(max_abs_diff(occ_head(*h, scalar, band, scene), whole), 0.0) << band;
  const kern::KernelSet* sets[4];
  const int n = kern::available_kernels(sets, 4);
  double mx = 0;
  for (float v : whole) mx = std::max(mx, static_cast<double>(std::fabs(v)));
  for (int i = 0; i < n; ++i)
    EXPECT_LE(max_abs_diff(occ_head(*h, sets[i], 16, scene), whole), 1e-5 * mx + 1e-6) << sets[i]->name;
}

// The bands are the occupancy head's tasks (run_occ_head on a HeadPool): on two workers, each
// in its own scratch slice, the result is the one worker's bit for bit, on every set.
TEST(Heads, OccupancyHeadOnTwoWorkersEqualsOne) {
  auto h = seeded_heads("tiny", {"occ_refine=1", "occ_up=2", "occ_vol_dim=4", "occ_grid=[40,36,6]"});
  const std::vector<float> scene = random_floats(kTokGrid * kTokGrid * h->cfg.c_tok, 10);
  ThreadPool threads(2);
  std::vector<float> pack1(1 << 20);
  struct Two {
    ThreadPool* threads;
    HeadCtx ctx[2];
  };
  const kern::KernelSet* sets[4];
  const int n = kern::available_kernels(sets, 4);
  for (int i = 0; i < n; ++i) {
    const std::vector<float> one = occ_head(*h, sets[i], 5, scene);
    Two two{&threads, {h->ctx(sets[i]), h->ctx(sets[i])}};
    two.ctx[1].pack = pack1.data() + (16 - reinterpret_cast<uintptr_t>(pack1.data()) / 4 % 16) % 16;
    HeadPool pool;
    pool.self = &two;
    pool.run = [](void* self, int tasks, HeadPool::Task fn, void* arg) {
      struct Call {
        Two* two;
        HeadPool::Task fn;
        void* arg;
      } call{static_cast<Two*>(self), fn, arg};
      static_cast<Two*>(self)->threads->run(tasks, [](void* c, int t, int wk) {
        Call* k = static_cast<Call*>(c);
        k->fn(k->arg, t, wk, k->two->ctx[wk]);
      }, &call);
    };
    const OccHeadPlan plan = plan_occ_head(h->cfg, 5, 2);
    std::vector<float> film(occ_film_floats(h->cfg)), axes(occ_axes_floats(h->cfg));
    init_occ_tables(h->cfg, h->w->occ, film.data(), axes.data());
    std::vector<float> scratch(static_cast<size_t>(plan.total) + 16, std::nanf(""));
    std::vector<float> out(one.size(), -1.0f);
    run_occ_head(pool, h->cfg, h->w->occ, plan, film.data(), axes.data(), scene.data(), aligned(&scratch), out.data());
    EXPECT_EQ(0, std::memcmp(out.data(), one.data(), one.size() * sizeof(float))) << sets[i]->name;
  }
}

void collect_name(void* ctx, const char* name, int64_t, int64_t) {
  static_cast<std::vector<std::string>*>(ctx)->push_back(name);
}

// Binds every name to one dummy buffer (names and walk order only).
class NameBinder final : public WeightBinder {
 public:
  const float* bind(const char*, int, const int64_t*) override { return &dummy_; }
  void bind_linear(const char* name, int ndim, const int64_t* shape, LinearW* out) override {
    WeightBinder::bind_linear(name, ndim, shape, out);
    out->name = names_.emplace(name, name).first->first.c_str();
  }

 private:
  float dummy_ = 0.0f;
  std::map<std::string, std::string> names_;
};

TEST(Heads, EveryQuantisableDecoderLinearIsListedOnceInWalkOrder) {
  for (const char* preset : {"tiny", "ecu", "paper"}) {
    ModelConfig c;
    ASSERT_TRUE(preset_config(preset, &c));
    ASSERT_TRUE(config_set("occ_refine=2", &c).ok());
    ASSERT_TRUE(config_set("occ_up=2", &c).ok());
    NameBinder binder;
    auto w = std::make_unique<DecoderWeights>();
    bind_decoder_weights(c, &binder, w.get());
    std::vector<std::string> listed;
    list_decoder_linear_weights(c, &collect_name, &listed);
    LinearW* lins[1024];
    const int n = collect_decoder_linears(w.get(), c, lins, 1024);
    ASSERT_EQ(static_cast<size_t>(n), listed.size()) << preset;
    for (int i = 0; i < n; ++i) {
      ASSERT_NE(lins[i]->name, nullptr) << preset << " " << i;
      EXPECT_EQ(listed[i], lins[i]->name) << preset << " " << i;
    }
    // Every listed Linear is a tensor of the weight list, and no name comes twice.
    std::map<std::string, int> seen;
    for (const std::string& s : listed) EXPECT_EQ(++seen[s], 1) << s;
    std::map<std::string, bool> all;
    for (const NamedTensor& t : list_decoder_weights(c)) all[t.name] = true;
    for (const std::string& s : listed) EXPECT_TRUE(all.count(s)) << s;
    // What stays fp32: depthwise convs, the FiLM and ray MLPs (run at init), norms, embeddings.
    for (const std::string& s : listed)
      EXPECT_TRUE(s.find(".dw.") == std::string::npos && s.find("film") == std::string::npos &&
                  s.find("ray_") == std::string::npos && s.find("norm") == std::string::npos)
          << s;
  }
}

}  // namespace
}  // namespace dtrt
