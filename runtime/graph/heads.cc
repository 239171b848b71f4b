#include "runtime/graph/heads.h"

#include <cmath>
#include <cstring>

namespace dtrt {
namespace heads {

void depthwise_conv3x3_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t C, const float* w, const float* bias,
                                float* out) {
  for (int64_t y = 0; y < H; ++y)
    for (int64_t x = 0; x < W; ++x) {
      float* o = out + (y * W + x) * C;
      for (int64_t c = 0; c < C; ++c) o[c] = bias ? bias[c] : 0.0f;
      for (int64_t dy = 0; dy < 3; ++dy) {
        const int64_t sy = y + dy - 1;
        if (sy < 0 || sy >= H) continue;
        for (int64_t dx = 0; dx < 3; ++dx) {
          const int64_t sx = x + dx - 1;
          if (sx < 0 || sx >= W) continue;
          const float* s = in + (sy * W + sx) * C;
          for (int64_t c = 0; c < C; ++c) o[c] += w[c * 9 + dy * 3 + dx] * s[c];
        }
      }
    }
}

void unpatchify_f32(const float* rows, int64_t gh, int64_t gw, int64_t p, int64_t C, float* map) {
  const int64_t W = gw * p;
  for (int64_t i = 0; i < gh; ++i)
    for (int64_t j = 0; j < gw; ++j) {
      const float* r = rows + (i * gw + j) * p * p * C;
      for (int64_t dy = 0; dy < p; ++dy)
        std::memcpy(map + ((p * i + dy) * W + p * j) * C, r + dy * p * C, static_cast<size_t>(p * C) * sizeof(float));
    }
}

// PyTorch's area_pixel_compute_source_index / guard_index_and_lambda in float32.
void linear_axis(int64_t in, int64_t out, int32_t* i0, int32_t* i1, float* l0, float* l1) {
  const float scale = static_cast<float>(in) / static_cast<float>(out);
  for (int64_t d = 0; d < out; ++d) {
    if (in == out) {
      i0[d] = i1[d] = static_cast<int32_t>(d);
      l0[d] = 1.0f, l1[d] = 0.0f;
      continue;
    }
    float src = scale * (static_cast<float>(d) + 0.5f) - 0.5f;
    if (src < 0.0f) src = 0.0f;
    int64_t a = static_cast<int64_t>(std::floor(src));
    if (a > in - 1) a = in - 1;
    float lam = src - static_cast<float>(a);
    lam = lam < 0.0f ? 0.0f : lam > 1.0f ? 1.0f : lam;
    i0[d] = static_cast<int32_t>(a);
    i1[d] = static_cast<int32_t>(a < in - 1 ? a + 1 : a);
    l0[d] = 1.0f - lam;
    l1[d] = lam;
  }
}

void resample_occupancy_f32(const float* vol, int64_t H, int64_t W, int64_t S, int64_t K, int64_t X, int64_t Y,
                            int64_t Z, float* scratch, float* occ) {
  int32_t* xi = reinterpret_cast<int32_t*>(scratch);  // [2X] (i0, i1) along W
  int32_t* yi = xi + 2 * X;                           // [2Y] along H
  int32_t* zi = yi + 2 * Y;                           // [2Z] along S
  float* xl = reinterpret_cast<float*>(zi + 2 * Z);   // [2X] (l0, l1)
  float* yl = xl + 2 * X;
  float* zl = yl + 2 * Y;
  linear_axis(W, X, xi, xi + X, xl, xl + X);
  linear_axis(H, Y, yi, yi + Y, yl, yl + Y);
  linear_axis(S, Z, zi, zi + Z, zl, zl + Z);
  for (int64_t ix = 0; ix < X; ++ix)
    for (int64_t iy = 0; iy < Y; ++iy)
      for (int64_t iz = 0; iz < Z; ++iz) {
        float* o = occ + ((ix * Y + iy) * Z + iz) * K;
        for (int64_t k = 0; k < K; ++k) o[k] = 0.0f;
        for (int a = 0; a < 2; ++a) {      // h (y) corner
          const int64_t h = yi[a * Y + iy];
          const float wy = yl[a * Y + iy];
          for (int b = 0; b < 2; ++b) {    // w (x) corner
            const int64_t w = xi[b * X + ix];
            const float wxy = wy * xl[b * X + ix];
            for (int c = 0; c < 2; ++c) {  // slice (z) corner
              const int64_t s = zi[c * Z + iz];
              const float wt = wxy * zl[c * Z + iz];
              const float* v = vol + ((h * W + w) * S + s) * K;
              for (int64_t k = 0; k < K; ++k) o[k] += wt * v[k];
            }
          }
        }
      }
}

void softplus_f32(float* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) x[i] = x[i] > 20.0f ? x[i] : std::log1p(std::exp(x[i]));
}

}  // namespace heads
}  // namespace dtrt
