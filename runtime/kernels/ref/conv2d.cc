#include "runtime/kernels/ref/conv2d.h"

#include "runtime/kernels/ref/gemm.h"

namespace dtrt {
namespace ref {

int64_t conv_out_size(int64_t in, int k, int stride, int pad) { return (in + 2 * pad - k) / stride + 1; }

void pack_conv_weight(const float* w, int64_t Co, int64_t Ci, int kh, int kw, float* out) {
  for (int64_t o = 0; o < Co; ++o)
    for (int y = 0; y < kh; ++y)
      for (int x = 0; x < kw; ++x)
        for (int64_t i = 0; i < Ci; ++i)
          out[((o * kh + y) * kw + x) * Ci + i] = w[((o * Ci + i) * kh + y) * kw + x];
}

void conv2d_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t Ci, const float* w, const float* bias,
                     int64_t Co, int kh, int kw, int stride, int pad, float* out) {
  const int64_t Ho = conv_out_size(H, kh, stride, pad), Wo = conv_out_size(W, kw, stride, pad);
  for (int64_t oy = 0; oy < Ho; ++oy)
    for (int64_t ox = 0; ox < Wo; ++ox) {
      float* o = out + (oy * Wo + ox) * Co;
      for (int64_t co = 0; co < Co; ++co) {
        float acc = bias ? bias[co] : 0.0f;
        for (int ky = 0; ky < kh; ++ky) {
          const int64_t iy = oy * stride - pad + ky;
          if (iy < 0 || iy >= H) continue;
          for (int kx = 0; kx < kw; ++kx) {
            const int64_t ix = ox * stride - pad + kx;
            if (ix < 0 || ix >= W) continue;
            acc += dot_f32(in + (iy * W + ix) * Ci, w + ((co * kh + ky) * kw + kx) * Ci, Ci);
          }
        }
        o[co] = acc;
      }
    }
}

void upsample_nearest_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t C, int64_t Ho, int64_t Wo, float* out,
                               bool add) {
  for (int64_t y = 0; y < Ho; ++y) {
    const int64_t sy = y * H / Ho;
    for (int64_t x = 0; x < Wo; ++x) {
      const int64_t sx = x * W / Wo;
      const float* s = in + (sy * W + sx) * C;
      float* d = out + (y * Wo + x) * C;
      for (int64_t c = 0; c < C; ++c) d[c] = add ? d[c] + s[c] : s[c];
    }
  }
}

void maxpool2x2_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t C, float* out) {
  const int64_t Ho = H / 2, Wo = W / 2;
  for (int64_t y = 0; y < Ho; ++y)
    for (int64_t x = 0; x < Wo; ++x)
      for (int64_t c = 0; c < C; ++c) {
        float m = in[((2 * y) * W + 2 * x) * C + c];
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) {
            const float v = in[((2 * y + dy) * W + 2 * x + dx) * C + c];
            m = v > m ? v : m;
          }
        out[(y * Wo + x) * C + c] = m;
      }
}

}  // namespace ref
}  // namespace dtrt
