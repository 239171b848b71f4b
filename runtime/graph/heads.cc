#include "runtime/graph/heads.h"

#include <cmath>
#include <cstring>

#if defined(__x86_64__)
#include "runtime/kernels/x86/kernels_x86.h"
#endif

namespace dtrt {
namespace heads {

void depthwise_conv3x3_rows_f32(const MapRows& in, const float* w, const float* bias, int64_t y0, int64_t y1,
                                float* out) {
  const int64_t W = in.W, C = in.C;
  for (int64_t y = y0; y < y1; ++y)
    for (int64_t x = 0; x < W; ++x) {
      float* o = out + ((y - y0) * W + x) * C;
      for (int64_t c = 0; c < C; ++c) o[c] = bias ? bias[c] : 0.0f;
      for (int64_t dy = 0; dy < 3; ++dy)
        for (int64_t dx = 0; dx < 3; ++dx) {
          const float* s = in.at(y + dy - 1, x + dx - 1);
          if (s == nullptr) continue;
          for (int64_t c = 0; c < C; ++c) o[c] += w[c * 9 + dy * 3 + dx] * s[c];
        }
    }
}

// Not a KernelSet entry: every set would have to fill it, and only x86-avx512 has a fast one.
void depthwise_conv3x3_rows(const kern::KernelSet& ks, const MapRows& in, const float* w, const float* bias,
                            int64_t y0, int64_t y1, float* out) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels())
    return kern::avx512::depthwise3x3_rows_f32(in.data, in.row0, in.H, in.W, in.C, w, bias, y0, y1, out);
#endif
  (void)ks;
  depthwise_conv3x3_rows_f32(in, w, bias, y0, y1, out);
}

void depthwise_conv3x3_gelu_rows(const kern::KernelSet& ks, const MapRows& in, const float* w, const float* bias,
                                 int64_t y0, int64_t y1, float* out) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels())
    return kern::avx512::depthwise3x3_gelu_rows_f32(in.data, in.row0, in.H, in.W, in.C, w, bias, y0, y1, out);
#endif
  depthwise_conv3x3_rows(ks, in, w, bias, y0, y1, out);
  ks.gelu_f32(out, (y1 - y0) * in.W * in.C);
}

// Per output pixel the nine taps' source pixels (null outside the map) are found once, then
// the row is written in its own order, ci·9 + ky·3 + kx, front to back: sequential stores
// instead of nine passes with a stride of 9 floats.
void im2col3x3_f32(const MapRows& in, int stride, int64_t Wo, int64_t p0, int64_t n, bool relu_first, float* col) {
  const int64_t Ci = in.C;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t oy = (p0 + i) / Wo, ox = (p0 + i) % Wo;
    const float* src[9];
    for (int ky = 0; ky < 3; ++ky)
      for (int kx = 0; kx < 3; ++kx) src[ky * 3 + kx] = in.at(oy * stride - 1 + ky, ox * stride - 1 + kx);
    float* row = col + i * 9 * Ci;
    for (int64_t ch = 0; ch < Ci; ++ch, row += 9)
      for (int t = 0; t < 9; ++t) {
        const float v = src[t] ? src[t][ch] : 0.0f;
        row[t] = relu_first && !(v > 0.0f) ? 0.0f : v;
      }
  }
}

void im2col3x3(const kern::KernelSet& ks, const MapRows& in, int stride, int64_t Wo, int64_t p0, int64_t n,
               bool relu_first, float* col) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels())
    return kern::avx512::im2col3x3_f32(in.data, in.row0, in.H, in.W, in.C, stride, Wo, p0, n, relu_first, col);
#endif
  (void)ks;
  im2col3x3_f32(in, stride, Wo, p0, n, relu_first, col);
}

bool conv3x3_s8_direct(const kern::KernelSet& ks, const MapRows& in, const int8_t* w, const float* deq,
                       const int32_t* wsum, const float* bias, int64_t N, float in_scale, bool relu, int64_t oy0,
                       int64_t oy1, void* scratch, size_t bytes, float* out) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels())
    return kern::avx512::conv3x3_s8_rows(in.data, in.row0, in.H, in.W, in.C, w, deq, wsum, bias, N, in_scale, relu, oy0,
                                         oy1, scratch, bytes, out);
#endif
  (void)ks, (void)in, (void)w, (void)deq, (void)wsum, (void)bias, (void)N, (void)in_scale, (void)relu, (void)oy0;
  (void)oy1, (void)scratch, (void)bytes, (void)out;
  return false;
}

size_t conv3x3_s8_direct_bytes(const kern::KernelSet& ks, int64_t W, int64_t C, int64_t N, int64_t out_rows) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels()) return kern::avx512::conv3x3_s8_scratch_bytes(W, C, N, out_rows);
#endif
  (void)ks, (void)W, (void)C, (void)N, (void)out_rows;
  return 0;
}

void im2col3x3x3_f32(const MapRows& vol, int64_t S, int64_t v0, int64_t n, float* col) {
  const int64_t Ci = vol.C, W = vol.W;
  const MapRows cells{vol.data, vol.row0, vol.rows, vol.H, vol.W, S * Ci};  // one "pixel" = S slices of C
  for (int64_t i = 0; i < n; ++i) {
    const int64_t z = (v0 + i) % S, cell = (v0 + i) / S, y = cell / W, x = cell % W;
    float* row = col + i * 27 * Ci;
    for (int kz = 0; kz < 3; ++kz)
      for (int ky = 0; ky < 3; ++ky)
        for (int kx = 0; kx < 3; ++kx) {
          const int64_t sz = z + kz - 1;
          const float* s = sz >= 0 && sz < S ? cells.at(y + ky - 1, x + kx - 1) : nullptr;
          float* r = row + kz * 9 + ky * 3 + kx;
          for (int64_t ch = 0; ch < Ci; ++ch) r[ch * 27] = s ? s[sz * Ci + ch] : 0.0f;
        }
  }
}

namespace {
// PyTorch's area_pixel_compute_source_index (align_corners=False) and its index guard,
// in float32 as upsample_bilinear2d computes them on the CPU.
void linear_tap(int64_t in, int64_t out, int64_t d, int64_t* i0, int64_t* i1, float* l1) {
  if (in == out) {
    *i0 = *i1 = d, *l1 = 0.0f;
    return;
  }
  const float scale = static_cast<float>(in) / static_cast<float>(out);
  float src = scale * (static_cast<float>(d) + 0.5f) - 0.5f;
  if (src < 0.0f) src = 0.0f;
  int64_t a = static_cast<int64_t>(src);  // src ≥ 0: truncation is floor
  if (a > in - 1) a = in - 1;
  float lam = src - static_cast<float>(a);
  *i0 = a;
  *i1 = a < in - 1 ? a + 1 : a;
  *l1 = lam < 0.0f ? 0.0f : lam > 1.0f ? 1.0f : lam;
}
}  // namespace

void resize_bilinear_rows_f32(const float* in, int64_t h, int64_t w, int64_t C, int64_t H, int64_t W, int64_t y0,
                              int64_t y1, float* out) {
  for (int64_t y = y0; y < y1; ++y) {
    int64_t a0, a1;
    float ly;
    linear_tap(h, H, y, &a0, &a1, &ly);
    for (int64_t x = 0; x < W; ++x) {
      int64_t b0, b1;
      float lx;
      linear_tap(w, W, x, &b0, &b1, &lx);
      const float* s00 = in + (a0 * w + b0) * C;
      const float* s01 = in + (a0 * w + b1) * C;
      const float* s10 = in + (a1 * w + b0) * C;
      const float* s11 = in + (a1 * w + b1) * C;
      const float w00 = (1.0f - ly) * (1.0f - lx), w01 = (1.0f - ly) * lx, w10 = ly * (1.0f - lx), w11 = ly * lx;
      float* o = out + ((y - y0) * W + x) * C;
      for (int64_t c = 0; c < C; ++c) o[c] = w00 * s00[c] + w01 * s01[c] + w10 * s10[c] + w11 * s11[c];
    }
  }
}

// The taps and weights are computed here, in the baseline build, exactly as the reference
// computes them (a vector file would contract them into FMAs); the x86-avx512 kernel blends
// the four source pixels of a chunk of output pixels per row.
void resize_bilinear_rows(const kern::KernelSet& ks, const float* in, int64_t h, int64_t w, int64_t C, int64_t H,
                          int64_t W, int64_t y0, int64_t y1, float* out) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels()) {
    constexpr int64_t kChunk = 64;  // output pixels of a row whose taps are computed at once
    int64_t x0s[kChunk], x1s[kChunk];
    float lxs[kChunk], wt[4][kChunk];
    for (int64_t xc = 0; xc < W; xc += kChunk) {
      const int64_t n = W - xc < kChunk ? W - xc : kChunk;
      for (int64_t i = 0; i < n; ++i) linear_tap(w, W, xc + i, &x0s[i], &x1s[i], &lxs[i]);
      for (int64_t y = y0; y < y1; ++y) {
        int64_t a0, a1;
        float ly;
        linear_tap(h, H, y, &a0, &a1, &ly);
        for (int64_t i = 0; i < n; ++i) {
          const float lx = lxs[i];
          wt[0][i] = (1.0f - ly) * (1.0f - lx), wt[1][i] = (1.0f - ly) * lx;
          wt[2][i] = ly * (1.0f - lx), wt[3][i] = ly * lx;
        }
        kern::avx512::bilinear_blend_row_f32(in + a0 * w * C, in + a1 * w * C, C, x0s, x1s, wt[0], wt[1], wt[2], wt[3],
                                             n, out + ((y - y0) * W + xc) * C);
      }
    }
    return;
  }
#endif
  (void)ks;
  resize_bilinear_rows_f32(in, h, w, C, H, W, y0, y1, out);
}

void upsample2x2_scatter_f32(const float* rows, int64_t n_rows, int64_t w, int64_t C, float* out) {
  const int64_t Wo = 2 * w;
  for (int64_t r = 0; r < n_rows; ++r)
    for (int64_t j = 0; j < w; ++j) {
      const float* src = rows + (r * w + j) * 4 * C;
      for (int64_t a = 0; a < 2; ++a)  // output row 2r + a: the b = 0, 1 pixels side by side
        std::memcpy(out + ((2 * r + a) * Wo + 2 * j) * C, src + a * 2 * C, static_cast<size_t>(2 * C) * sizeof(float));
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

void occupancy_tap(int64_t n, double lo, double hi, int64_t in, double src_lo, double src_hi, int64_t d, int32_t* i0,
                   int32_t* i1, float* l1) {
  const double v = lo + (static_cast<double>(d) + 0.5) * (hi - lo) / static_cast<double>(n);
  double s = (v - src_lo) / (src_hi - src_lo) * static_cast<double>(in) - 0.5;
  s = s < 0.0 ? 0.0 : s > static_cast<double>(in - 1) ? static_cast<double>(in - 1) : s;
  const int64_t a = static_cast<int64_t>(std::floor(s));
  *i0 = static_cast<int32_t>(a);
  *i1 = static_cast<int32_t>(a < in - 1 ? a + 1 : a);
  *l1 = static_cast<float>(s - static_cast<double>(a));
}

void occupancy_axis(int64_t n, double lo, double hi, int64_t in, double src_lo, double src_hi, int32_t* i0,
                    int32_t* i1, float* l1) {
  for (int64_t d = 0; d < n; ++d) occupancy_tap(n, lo, hi, in, src_lo, src_hi, d, i0 + d, i1 + d, l1 + d);
}

OccAxes occupancy_axes_view(const float* scratch, int64_t X, int64_t Y, int64_t Z) {
  // [x0 X][x1 X][y0 Y][y1 Y][z0 Z][z1 Z] as int32, then [xl X][yl Y][zl Z] as float.
  const int32_t* ix = reinterpret_cast<const int32_t*>(scratch);
  OccAxes a;
  a.x0 = ix, a.x1 = ix + X, a.y0 = ix + 2 * X, a.y1 = a.y0 + Y, a.z0 = a.y1 + Y, a.z1 = a.z0 + Z;
  a.xl = scratch + 2 * (X + Y + Z), a.yl = a.xl + X, a.zl = a.yl + Y;
  return a;
}

void resample_occupancy_rows_f32(const MapRows& vol, int64_t K, const OccAxes& ax, int64_t X, int64_t Y,
                                 int64_t Z, int64_t iy0, int64_t iy1, float* occ) {
  for (int64_t ix = 0; ix < X; ++ix)
    for (int64_t iy = iy0; iy < iy1; ++iy)
      for (int64_t iz = 0; iz < Z; ++iz) {
        float* o = occ + ((ix * Y + iy) * Z + iz) * K;
        for (int64_t k = 0; k < K; ++k) o[k] = 0.0f;
        for (int a = 0; a < 2; ++a) {      // h (y) corner
          const int64_t h = a ? ax.y1[iy] : ax.y0[iy];
          const float wy = a ? ax.yl[iy] : 1.0f - ax.yl[iy];
          for (int b = 0; b < 2; ++b) {    // w (x) corner
            const float* cell = vol.at(h, b ? ax.x1[ix] : ax.x0[ix]);
            const float wxy = wy * (b ? ax.xl[ix] : 1.0f - ax.xl[ix]);
            for (int c = 0; c < 2; ++c) {  // slice (z) corner
              const float* v = cell + (c ? ax.z1[iz] : ax.z0[iz]) * K;
              const float wt = wxy * (c ? ax.zl[iz] : 1.0f - ax.zl[iz]);
              for (int64_t k = 0; k < K; ++k) o[k] += wt * v[k];
            }
          }
        }
      }
}

// On x86-avx512 the (x, y) corners' cells and weights are found here, as the reference finds
// them (this file is built without FMA), and the kernel blends the column's Z voxels.
void resample_occupancy_rows(const kern::KernelSet& ks, const MapRows& vol, int64_t K, const OccAxes& ax, int64_t X,
                             int64_t Y, int64_t Z, int64_t iy0, int64_t iy1, float* occ) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels()) {
    for (int64_t ix = 0; ix < X; ++ix)
      for (int64_t iy = iy0; iy < iy1; ++iy) {
        const float* cell[4];
        float wxy[4];
        for (int a = 0; a < 2; ++a) {  // h (y) corner, then w (x) corner: the reference's order
          const int64_t h = a ? ax.y1[iy] : ax.y0[iy];
          const float wy = a ? ax.yl[iy] : 1.0f - ax.yl[iy];
          for (int b = 0; b < 2; ++b) {
            cell[2 * a + b] = vol.at(h, b ? ax.x1[ix] : ax.x0[ix]);
            wxy[2 * a + b] = wy * (b ? ax.xl[ix] : 1.0f - ax.xl[ix]);
          }
        }
        kern::avx512::trilinear_column_f32(cell, wxy, ax.z0, ax.z1, ax.zl, Z, K, occ + (ix * Y + iy) * Z * K);
      }
    return;
  }
#endif
  (void)ks;
  resample_occupancy_rows_f32(vol, K, ax, X, Y, Z, iy0, iy1, occ);
}

void softplus_f32(float* x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) x[i] = x[i] > 20.0f ? x[i] : std::log1p(std::exp(x[i]));
}

void softplus_affine(const kern::KernelSet& ks, float* x, int64_t n, float a, float b) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels()) return kern::avx512::softplus_affine_f32(x, n, a, b);
#endif
  (void)ks;
  softplus_f32(x, n);
  for (int64_t i = 0; i < n; ++i) x[i] = a * x[i] + b;
}

}  // namespace heads
}  // namespace dtrt
