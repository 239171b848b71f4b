// AVX-512 kernels of the decoder's heads. Reference: runtime/graph/heads.h; the graph
// calls them through heads::depthwise_conv3x3_rows (runtime/graph/heads.cc) when the
// active set is x86-avx512, and tests/unit/heads_test.cc requires bit-identical results.
//   depthwise3x3_rows_f32  the deblocking's depthwise 3×3 conv: 16 channels per vector,
//                          four pixels of a row at a time (independent sums), with
//                          the same operations in the same order as the reference (bias,
//                          then per tap in (dy, dx) order a multiply and a separate add,
//                          skipped where the tap is outside the map), so it is exact;
//                          depthwise3x3_gelu_rows_f32 also applies GELU before the store
//                          (gelu_ps: gelu_f32's bits).
//   im2col3x3_f32          the 3×3 convs' Linear input, 16 channels at a time (below); it
//                          moves values, so it is exact too.
//   bilinear_blend_row_f32 the bilinear resize's blend of four source pixels: the
//                          reference's products and adds in its order, no FMA.
//   conv3x3_s8_rows        an int8 3×3 conv (stride 1) of a narrow map (C divides 64)
//                          without im2col: the band quantised once, 64 / C pixels per
//                          vpdpbusd; integer sums, so exact against im2col + linear_s8.
//   trilinear_column_f32   the occupancy resampling's blend of eight corners for a column
//                          of voxels, 16 classes per vector; the same, so exact.
#include "runtime/kernels/x86/avx512_common.h"

#include <cstring>

#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

namespace {
// One 16-channel slab of the weights (by tap, from PyTorch's [C][1][3][3]) and the bias;
// m masks the channels past C.
struct Slab {
  __m512 w[9];
  __m512 b;
  __mmask16 m;
};

Slab load_slab(const float* w, const float* bias, int64_t c0, int64_t n) {
  Slab s;
  s.m = mask16(n);
  alignas(64) float t[9][16];
  for (int64_t c = 0; c < 16; ++c)
    for (int k = 0; k < 9; ++k) t[k][c] = c < n ? w[(c0 + c) * 9 + k] : 0.0f;
  for (int k = 0; k < 9; ++k) s.w[k] = _mm512_load_ps(t[k]);
  s.b = bias ? _mm512_maskz_loadu_ps(s.m, bias + c0) : _mm512_setzero_ps();
  return s;
}

// The input rows of output row y that are inside the map, in dy order (y itself always is).
struct TapRows {
  const float* row[3];
  int dy[3];
  int n = 0;
};

TapRows tap_rows(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, int64_t y, int64_t c0) {
  TapRows t;
  for (int dy = 0; dy < 3; ++dy) {
    const int64_t yy = y + dy - 1;
    if (yy < 0 || yy >= H) continue;
    t.row[t.n] = in + (yy - row0) * W * C + c0;
    t.dy[t.n++] = dy;
  }
  return t;
}

// Output pixel x with its taps checked against the row's ends (skipped outside the map).
__m512 checked_pixel(const Slab& s, const TapRows& r, int64_t W, int64_t C, int64_t x) {
  __m512 acc = s.b;
  for (int i = 0; i < r.n; ++i)
    for (int dx = 0; dx < 3; ++dx) {
      const int64_t xx = x + dx - 1;
      if (xx < 0 || xx >= W) continue;
      acc = _mm512_add_ps(acc, product(s.w[r.dy[i] * 3 + dx], _mm512_maskz_loadu_ps(s.m, r.row[i] + xx * C)));
    }
  return acc;
}

// kPixels neighbouring output pixels from x on, none at a row's end: their sums are
// independent chains, so the adds' latency is hidden (one pixel's nine adds are a chain).
// Four named accumulators, not an array: GCC kept an array's in memory, and each add then
// waited on the store before it.
constexpr int64_t kPixels = 4;

// The value a pixel's sums leave as: the conv's output, or GELU of it (gelu_ps, the bits
// gelu_f32 would give it in a pass of its own over the output).
template <bool kGelu>
inline __m512 finish(__m512 acc) {
  return kGelu ? gelu_ps(acc) : acc;
}

template <bool kGelu>
void inner_pixels(const Slab& s, const TapRows& r, int64_t C, int64_t x, float* o) {
  __m512 a0 = s.b, a1 = s.b, a2 = s.b, a3 = s.b;
  for (int i = 0; i < r.n; ++i) {
    const float* src = r.row[i] + (x - 1) * C;
    const __m512* w = s.w + r.dy[i] * 3;
    for (int dx = 0; dx < 3; ++dx, src += C) {
      const __m512 wv = w[dx];
      a0 = _mm512_add_ps(a0, product(wv, _mm512_maskz_loadu_ps(s.m, src)));
      a1 = _mm512_add_ps(a1, product(wv, _mm512_maskz_loadu_ps(s.m, src + C)));
      a2 = _mm512_add_ps(a2, product(wv, _mm512_maskz_loadu_ps(s.m, src + 2 * C)));
      a3 = _mm512_add_ps(a3, product(wv, _mm512_maskz_loadu_ps(s.m, src + 3 * C)));
    }
  }
  _mm512_mask_storeu_ps(o, s.m, finish<kGelu>(a0));
  _mm512_mask_storeu_ps(o + C, s.m, finish<kGelu>(a1));
  _mm512_mask_storeu_ps(o + 2 * C, s.m, finish<kGelu>(a2));
  _mm512_mask_storeu_ps(o + 3 * C, s.m, finish<kGelu>(a3));
}

// Output row y of one slab; o: the row's output at the slab's first channel.
template <bool kGelu>
void slab_row(const Slab& s, const TapRows& r, int64_t W, int64_t C, float* o) {
  _mm512_mask_storeu_ps(o, s.m, finish<kGelu>(checked_pixel(s, r, W, C, 0)));
  int64_t x = 1;
  for (; x + kPixels <= W - 1; x += kPixels) inner_pixels<kGelu>(s, r, C, x, o + x * C);
  for (; x < W; ++x) _mm512_mask_storeu_ps(o + x * C, s.m, finish<kGelu>(checked_pixel(s, r, W, C, x)));
}

template <bool kGelu>
void depthwise_rows(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, const float* w,
                    const float* bias, int64_t y0, int64_t y1, float* out) {
  if (y1 <= y0 || W <= 0 || C <= 0) return;
  for (int64_t c0 = 0; c0 < C; c0 += 16) {
    const Slab s = load_slab(w, bias, c0, C - c0 < 16 ? C - c0 : 16);
    for (int64_t y = y0; y < y1; ++y)
      slab_row<kGelu>(s, tap_rows(in, row0, H, W, C, y, c0), W, C, out + (y - y0) * W * C + c0);
  }
}
}  // namespace

// Per element the reference's operations in its order: the bias, then per tap in (dy, dx)
// order a product and a separate add (product() keeps GCC from contracting them).
void depthwise3x3_rows_f32(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, const float* w,
                           const float* bias, int64_t y0, int64_t y1, float* out) {
  depthwise_rows<false>(in, row0, H, W, C, w, bias, y0, y1, out);
}

// The same, each output through GELU before it is stored: the deblocking's depthwise conv
// and GELU in one pass over the band instead of two.
void depthwise3x3_gelu_rows_f32(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, const float* w,
                                const float* bias, int64_t y0, int64_t y1, float* out) {
  depthwise_rows<true>(in, row0, H, W, C, w, bias, y0, y1, out);
}

namespace {
// The interleave of a 16-channel block of a row: its 144 floats, ci·9 + t, are 9 vectors;
// lane l of vector k is tap (16k + l) % 9 of channel (16k + l) / 9. Compile-time tables, so
// that the fully unrolled loops below get immediate masks and keep the taps in registers.
struct Im2colLanes {
  int32_t channel[9][16];   // permute index per output vector
  uint16_t from_tap[9][9];  // [vector][tap]: the lanes that take that tap
};
constexpr Im2colLanes im2col_lanes() {
  Im2colLanes t{};
  for (int k = 0; k < 9; ++k)
    for (int l = 0; l < 16; ++l) {
      const int pos = 16 * k + l;
      t.channel[k][l] = pos / 9;
      t.from_tap[k][pos % 9] = static_cast<uint16_t>(t.from_tap[k][pos % 9] | (1u << l));
    }
  return t;
}
constexpr Im2colLanes kLanes = im2col_lanes();

// One 16-channel block: taps v[9] → 144 floats at r.
inline void interleave_block(const __m512 v[9], const __m512i idx[9], float* r) {
  const __m512 zero = _mm512_setzero_ps();
#pragma GCC unroll 9
  for (int k = 0; k < 9; ++k) {
    __m512 o = zero;
#pragma GCC unroll 9
    for (int t = 0; t < 9; ++t)
      if (kLanes.from_tap[k][t]) o = _mm512_mask_permutexvar_ps(o, kLanes.from_tap[k][t], idx[k], v[t]);
    _mm512_storeu_ps(r + 16 * k, o);
  }
}
}  // namespace

// Per output pixel: the nine taps' source pixels (null outside the map), then per block of 16
// channels the nine tap vectors (zero outside; the ReLU as max(v, 0), which maps NaN and −0
// to +0 as the reference's !(v > 0) does) are interleaved by masked permutes into the row's
// order. The channels after the last full block are copied as the reference does.
void im2col3x3_f32(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, int stride, int64_t Wo,
                   int64_t p0, int64_t n, bool relu_first, float* col) {
  __m512i idx[9];
  for (int k = 0; k < 9; ++k) idx[k] = _mm512_loadu_si512(kLanes.channel[k]);
  const __m512 zero = _mm512_setzero_ps();
  const int64_t full = C / 16 * 16;
  int64_t oy = Wo > 0 ? p0 / Wo : 0, ox = Wo > 0 ? p0 % Wo : 0;
  for (int64_t i = 0; i < n; ++i) {
    const float* src[9];
    for (int ky = 0; ky < 3; ++ky)
      for (int kx = 0; kx < 3; ++kx) {
        const int64_t y = oy * stride - 1 + ky, x = ox * stride - 1 + kx;
        src[ky * 3 + kx] = y < 0 || y >= H || x < 0 || x >= W ? nullptr : in + ((y - row0) * W + x) * C;
      }
    float* row = col + i * 9 * C;
    for (int64_t c0 = 0; c0 < full; c0 += 16) {
      __m512 v[9];
      for (int t = 0; t < 9; ++t) {
        v[t] = src[t] ? _mm512_loadu_ps(src[t] + c0) : zero;
        if (relu_first) v[t] = _mm512_max_ps(v[t], zero);
      }
      interleave_block(v, idx, row + c0 * 9);
    }
    for (int64_t ch = full; ch < C; ++ch)
      for (int t = 0; t < 9; ++t) {
        const float x = src[t] ? src[t][ch] : 0.0f;
        row[ch * 9 + t] = relu_first && !(x > 0.0f) ? 0.0f : x;
      }
    if (++ox == Wo) ox = 0, ++oy;
  }
}

void bilinear_blend_row_f32(const float* r0, const float* r1, int64_t C, const int64_t* x0, const int64_t* x1,
                            const float* w00, const float* w01, const float* w10, const float* w11, int64_t n,
                            float* out) {
  for (int64_t i = 0; i < n; ++i) {
    const float *s00 = r0 + x0[i] * C, *s01 = r0 + x1[i] * C, *s10 = r1 + x0[i] * C, *s11 = r1 + x1[i] * C;
    const __m512 a = _mm512_set1_ps(w00[i]), b = _mm512_set1_ps(w01[i]), c = _mm512_set1_ps(w10[i]),
                 d = _mm512_set1_ps(w11[i]);
    float* o = out + i * C;
    for (int64_t ch = 0; ch < C; ch += 16) {
      const __mmask16 m = mask16(C - ch);
      __m512 v = product(a, _mm512_maskz_loadu_ps(m, s00 + ch));
      v = _mm512_add_ps(v, product(b, _mm512_maskz_loadu_ps(m, s01 + ch)));
      v = _mm512_add_ps(v, product(c, _mm512_maskz_loadu_ps(m, s10 + ch)));
      v = _mm512_add_ps(v, product(d, _mm512_maskz_loadu_ps(m, s11 + ch)));
      _mm512_mask_storeu_ps(o + ch, m, v);
    }
  }
}

void trilinear_column_f32(const float* const cell[4], const float wxy[4], const int32_t* z0, const int32_t* z1,
                          const float* zl, int64_t Z, int64_t K, float* out) {
  for (int64_t iz = 0; iz < Z; ++iz) {
    const float lz = zl[iz];
    const int64_t off[2] = {static_cast<int64_t>(z0[iz]) * K, static_cast<int64_t>(z1[iz]) * K};
    __m512 wt[8];  // wt[2i + c]: (y, x) corner i's weight times z corner c's, in the reference's order
    for (int i = 0; i < 4; ++i)
      for (int c = 0; c < 2; ++c) wt[2 * i + c] = _mm512_set1_ps(wxy[i] * (c ? lz : 1.0f - lz));
    float* o = out + iz * K;
    for (int64_t k = 0; k < K; k += 16) {
      const __mmask16 m = mask16(K - k);
      __m512 acc = _mm512_setzero_ps();
      for (int i = 0; i < 4; ++i)
        for (int c = 0; c < 2; ++c)
          acc = _mm512_add_ps(acc, product(wt[2 * i + c], _mm512_maskz_loadu_ps(m, cell[i] + off[c] + k)));
      _mm512_mask_storeu_ps(o + k, m, acc);
    }
  }
}

namespace {
// After it, every dword lane of a pixel's group of `lanes` (1, 2, 4, 8 or 16) holds the
// group's sum: butterfly steps over adjacent dwords, 64-bit pairs, 128- and 256-bit halves.
__m512i sum_pixel_lanes(__m512i v, int64_t lanes) {
  if (lanes >= 2) v = _mm512_add_epi32(v, _mm512_shuffle_epi32(v, _MM_PERM_CDAB));
  if (lanes >= 4) v = _mm512_add_epi32(v, _mm512_shuffle_epi32(v, _MM_PERM_BADC));
  if (lanes >= 8) v = _mm512_add_epi32(v, _mm512_shuffle_i32x4(v, v, _MM_SHUFFLE(2, 3, 0, 1)));
  if (lanes >= 16) v = _mm512_add_epi32(v, _mm512_shuffle_i32x4(v, v, _MM_SHUFFLE(1, 0, 3, 2)));
  return v;
}

// The first lane of each group of `lanes`.
__mmask16 group_heads(int64_t lanes) {
  uint32_t m = 0;
  for (int64_t l = 0; l < 16; l += lanes) m |= 1u << l;
  return static_cast<__mmask16>(m);
}

// Weights as vpdpbusd's signed operand: wv[(n·9 + t)·64 + p·C + c] = w[n][c·9 + t] for each
// of the vector's 64 / C pixel slots p.
void pack_conv_taps(const int8_t* w, int64_t N, int64_t C, int8_t* wv) {
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < 9; ++t)
      for (int64_t b = 0; b < 64; ++b) wv[(n * 9 + t) * 64 + b] = w[n * 9 * C + (b % C) * 9 + t];
}

// Input rows y0 − 1 … y0 + rows of the band, as u8 (q + 128) with a border of 128 (q = 0):
// u[r][1 + x] is pixel x of row y0 − 1 + r, rows outside the map all 128.
void quantize_band_u8(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, float inv, int64_t y0,
                      int64_t rows, int64_t row_bytes, uint8_t* u) {
  for (int64_t r = 0; r < rows + 2; ++r) {
    const int64_t y = y0 - 1 + r;
    uint8_t* dst = u + r * row_bytes;
    std::memset(dst, 128, static_cast<size_t>(row_bytes));
    if (y >= 0 && y < H) pack_rows_s8(in + (y - row0) * W * C, 1, W * C, W * C, 0, inv, dst + C);
  }
}

// Outputs n0 … n0 + NB − 1 of a step's pixels: NB independent sums over the nine taps (one
// output's nine vpdpbusd are a chain), then the int8 Linear's epilogue for each.
template <int NB>
void conv_outputs_s8(const __m512i d[9], const int8_t* wv, const float* deq, const int32_t* wsum, const float* bias,
                     int64_t N, int64_t n0, int64_t lanes, __mmask16 heads, bool relu, int64_t np, float* o) {
  __m512i acc[NB];
#pragma GCC unroll 4
  for (int j = 0; j < NB; ++j) acc[j] = _mm512_setzero_si512();
#pragma GCC unroll 9
  for (int t = 0; t < 9; ++t)
#pragma GCC unroll 4
    for (int j = 0; j < NB; ++j)
      acc[j] = _mm512_dpbusd_epi32(acc[j], d[t], _mm512_load_si512(wv + ((n0 + j) * 9 + t) * 64));
  alignas(64) float y[16];
  for (int j = 0; j < NB; ++j) {
    const int64_t n = n0 + j;
    __m512i sum = _mm512_maskz_compress_epi32(heads, sum_pixel_lanes(acc[j], lanes));
    sum = _mm512_sub_epi32(sum, _mm512_set1_epi32(128 * wsum[n]));  // undo the +128 of the inputs
    __m512 v = _mm512_fmadd_ps(_mm512_cvtepi32_ps(sum), _mm512_set1_ps(deq[n]), _mm512_set1_ps(bias ? bias[n] : 0.0f));
    if (relu) v = _mm512_max_ps(v, _mm512_setzero_ps());  // NaN → 0, as v > 0 ? v : 0
    _mm512_store_ps(y, v);
    for (int64_t p = 0; p < np; ++p) o[p * N + n] = y[p];
  }
}

// One output row: 64 / C pixels per step, their nine taps' bytes loaded once for every output.
void conv_row_s8(const uint8_t* const r[3], int64_t W, int64_t C, const int8_t* wv, const float* deq,
                 const int32_t* wsum, const float* bias, int64_t N, bool relu, float* o) {
  const int64_t ppv = 64 / C, lanes = C / 4;
  const __mmask16 heads = group_heads(lanes);
  for (int64_t x0 = 0; x0 < W; x0 += ppv) {
    __m512i d[9];
    for (int64_t ky = 0; ky < 3; ++ky)
      for (int64_t kx = 0; kx < 3; ++kx) d[ky * 3 + kx] = _mm512_loadu_si512(r[ky] + (x0 + kx) * C);
    const int64_t np = W - x0 < ppv ? W - x0 : ppv;
    float* op = o + x0 * N;
    int64_t n = 0;
    for (; n + 4 <= N; n += 4) conv_outputs_s8<4>(d, wv, deq, wsum, bias, N, n, lanes, heads, relu, np, op);
    if (N - n == 3) conv_outputs_s8<3>(d, wv, deq, wsum, bias, N, n, lanes, heads, relu, np, op);
    if (N - n == 2) conv_outputs_s8<2>(d, wv, deq, wsum, bias, N, n, lanes, heads, relu, np, op);
    if (N - n == 1) conv_outputs_s8<1>(d, wv, deq, wsum, bias, N, n, lanes, heads, relu, np, op);
  }
}
}  // namespace

namespace {
bool takes_channels(int64_t C) { return C >= 4 && C <= 64 && 64 % C == 0; }
// A u8 band row: the pixels rounded up to whole vectors, and the border pixel on each side.
int64_t band_row_bytes(int64_t W, int64_t C) { return ((W + 64 / C - 1) / (64 / C) * (64 / C) + 2) * C; }
// The alignment slack and the packed taps, before the band.
size_t taps_bytes(int64_t N) { return static_cast<size_t>(64 + N * 9 * 64); }
}  // namespace

size_t conv3x3_s8_scratch_bytes(int64_t W, int64_t C, int64_t N, int64_t out_rows) {
  if (!takes_channels(C) || N <= 0) return 0;
  return taps_bytes(N) + static_cast<size_t>((out_rows + 2) * band_row_bytes(W, C));
}

bool conv3x3_s8_rows(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, const int8_t* w,
                     const float* deq, const int32_t* wsum, const float* bias, int64_t N, float in_scale, bool relu,
                     int64_t oy0, int64_t oy1, void* scratch, size_t bytes, float* out) {
  const size_t one_row = conv3x3_s8_scratch_bytes(W, C, N, 1);
  if (one_row == 0 || bytes < one_row) return false;  // a shape it does not take, or not one row's scratch
  const int64_t row_bytes = band_row_bytes(W, C);
  const int64_t band = static_cast<int64_t>((bytes - taps_bytes(N)) / static_cast<size_t>(row_bytes)) - 2;
  int8_t* wv = reinterpret_cast<int8_t*>((reinterpret_cast<uintptr_t>(scratch) + 63) / 64 * 64);
  uint8_t* u = reinterpret_cast<uint8_t*>(wv + N * 9 * 64);
  pack_conv_taps(w, N, C, wv);
  const float inv = 1.0f / in_scale;  // as the int8 Linear quantises its input
  for (int64_t b0 = oy0; b0 < oy1; b0 += band) {
    const int64_t nb = oy1 - b0 < band ? oy1 - b0 : band;
    quantize_band_u8(in, row0, H, W, C, inv, b0, nb, row_bytes, u);
    for (int64_t oy = b0; oy < b0 + nb; ++oy) {
      const uint8_t* r[3];
      for (int64_t ky = 0; ky < 3; ++ky) r[ky] = u + (oy - b0 + ky) * row_bytes;
      conv_row_s8(r, W, C, wv, deq, wsum, bias, N, relu, out + (oy - oy0) * W * N);
    }
  }
  return true;
}

namespace {
// log1p(u) for u in [0, 1] (here u = exp(−|x|)): 2·atanh(s) with s = u / (2 + u) ≤ 1/3, by
// atanh(s)/s = Σ z^k / (2k + 1), z = s² ≤ 1/9, to k = 6 (the next term is below 1.4e-8
// relative). No cancellation: 1 + u is never formed.
inline __m512 log1p_unit_ps(__m512 u) {
  const __m512 s = _mm512_div_ps(u, _mm512_add_ps(u, _mm512_set1_ps(2.0f)));
  const __m512 z = _mm512_mul_ps(s, s);
  __m512 p = _mm512_set1_ps(1.0f / 13.0f);
  p = _mm512_fmadd_ps(p, z, _mm512_set1_ps(1.0f / 11.0f));
  p = _mm512_fmadd_ps(p, z, _mm512_set1_ps(1.0f / 9.0f));
  p = _mm512_fmadd_ps(p, z, _mm512_set1_ps(1.0f / 7.0f));
  p = _mm512_fmadd_ps(p, z, _mm512_set1_ps(1.0f / 5.0f));
  p = _mm512_fmadd_ps(p, z, _mm512_set1_ps(1.0f / 3.0f));
  p = _mm512_fmadd_ps(p, z, _mm512_set1_ps(1.0f));
  return _mm512_mul_ps(_mm512_add_ps(s, s), p);
}
}  // namespace

// softplus(x) = max(x, 0) + log1p(exp(−|x|)), which is log1p(exp(x)) for every x without
// overflow; x > 20 (PyTorch's threshold) and NaN pass through as x. Then a·sp + b as the
// reference rounds it (a product, then an add).
void softplus_affine_f32(float* x, int64_t n, float a, float b) {
  const __m512 va = _mm512_set1_ps(a), vb = _mm512_set1_ps(b), zero = _mm512_setzero_ps();
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 k = mask16(n - i);
    const __m512 v = _mm512_maskz_loadu_ps(k, x + i);
    const __m512 u = exp_ps(_mm512_sub_ps(zero, _mm512_abs_ps(v)));
    __m512 sp = _mm512_add_ps(_mm512_max_ps(v, zero), log1p_unit_ps(u));
    sp = _mm512_mask_mov_ps(sp, _mm512_cmp_ps_mask(v, _mm512_set1_ps(20.0f), _CMP_NLE_UQ), v);
    _mm512_mask_storeu_ps(x + i, k, _mm512_add_ps(product(va, sp), vb));
  }
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
