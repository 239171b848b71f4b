// The ViewTokenDecoder (DPT-style) and the DepthAdaptor, one camera at a time
// (docs/model.md §7 "View heads"; the PyTorch reference is tools/reference/decoder_ref.py).
// Scratch layout: ViewDecoderPlan. Low-resolution maps (the pyramid, the fusion path) are
// whole. Each ×2 upsampling stage keeps only its 1×1 projection whole (at its input
// resolution, with its narrow output width) and runs the bilinear ×2 and the deblocking in
// bands of output rows: a band's deblocked rows go straight into the next stage's
// projection, or, at full resolution, through the final 3×3 conv into the output. Halo:
// one row for the deblocking's depthwise conv, one more before the final conv.
#include <algorithm>
#include <cmath>
#include <initializer_list>

#include "runtime/graph/heads.h"
#include "runtime/graph/heads_exec.h"
#include "runtime/graph/linear.h"

namespace dtrt {

using heads::MapRows;
using heads::whole_map;

void HeadCtx::linear(const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y, int64_t ldy,
                     kern::Act act, const int8_t* packed) const {
  if (M <= 0) return;
  if (observer) observer(observer_ctx, l.name, x, M, l.in, ldx);
  run_linear(*ks, l, x, M, ldx, y, ldy, act, pack, packed);
}

namespace {
constexpr float kLnEps = 1e-5f;

// Output rows [oy0, oy1) of a 3×3 conv (padding 1) of `in`, Wo wide, into out (rows from oy0).
void conv3x3_rows(const HeadCtx& ctx, const LinearW& l, const MapRows& in, int stride, int64_t Wo, int64_t oy0,
                  int64_t oy1, bool relu_first, kern::Act act, float* col, float* out) {
  const int64_t K = 9 * in.C, n = (oy1 - oy0) * Wo;
  for (int64_t p = 0; p < n; p += kHeadRows) {
    const int64_t m = std::min(kHeadRows, n - p);
    heads::im2col3x3(*ctx.ks, in, stride, Wo, oy0 * Wo + p, m, relu_first, col);
    ctx.linear(l, col, m, K, out + p * l.out, l.out, act);
  }
}

// The full-resolution output conv straight from the band, without im2col rows (int8 on
// x86-avx512, heads::conv3x3_s8_direct); false: the caller runs conv3x3_rows. The observer
// sees the Linear's shape and no rows (x null: they are never made).
bool direct_conv3x3(const HeadCtx& ctx, const LinearW& l, const MapRows& in, int64_t oy0, int64_t oy1, float* col,
                    int64_t col_floats, float* out) {
  if (l.dtype != DType::kI8 || l.in != 9 * in.C) return false;
  const size_t bytes = static_cast<size_t>(col_floats) * sizeof(float);
  if (!heads::conv3x3_s8_direct(*ctx.ks, in, static_cast<const int8_t*>(l.data), l.deq, l.wsum, l.b, l.out,
                                l.in_scale, false, oy0, oy1, col, bytes, out))
    return false;
  if (ctx.observer) ctx.observer(ctx.observer_ctx, l.name, nullptr, (oy1 - oy0) * in.W, l.in, l.in);
  return true;
}

int64_t down_size(int64_t n) { return (n - 1) / 2 + 1; }  // 3×3, stride 2, padding 1

void conv3x3(const HeadCtx& ctx, const LinearW& l, const float* in, int64_t h, int64_t w, int64_t C, int stride,
             float* col, float* out, bool relu_first = false, kern::Act act = kern::Act::kNone) {
  const int64_t ho = stride == 1 ? h : down_size(h), wo = stride == 1 ? w : down_size(w);
  conv3x3_rows(ctx, l, whole_map(in, h, w, C), stride, wo, 0, ho, relu_first, act, col, out);
}

// Deblocking, x + PW(GELU(DW3×3(x))), in place on rows [y0, y1) of the band `m` whose rows
// live at `data`; t: (y1 − y0)·W·C floats, chunk: kHeadRows·C.
void deblock_rows(const HeadCtx& ctx, const DeblockW& d, float* data, const MapRows& m, int64_t y0, int64_t y1,
                  float* t, float* chunk) {
  const int64_t C = m.C, n = (y1 - y0) * m.W;
  heads::depthwise_conv3x3_gelu_rows(*ctx.ks, m, d.dw.w, d.dw.b, y0, y1, t);
  float* x = data + (y0 - m.row0) * m.W * C;
  for (int64_t p = 0; p < n; p += kHeadRows) {
    const int64_t k = std::min(kHeadRows, n - p);
    ctx.linear(d.pw, t + p * C, k, C, chunk, C);
    ctx.ks->add_f32(x + p * C, chunk, x + p * C, k * C);
  }
}

// DPT's ResidualConvUnit: out = x + conv2(ReLU(conv1(ReLU(x)))); tmp: h·w·F floats.
void rcu(const HeadCtx& ctx, const RcuW& u, const float* x, int64_t h, int64_t w, int64_t F, float* tmp, float* col,
         float* out) {
  conv3x3(ctx, u.conv1, x, h, w, F, 1, col, tmp, /*relu_first=*/true, kern::Act::kRelu);
  conv3x3(ctx, u.conv2, tmp, h, w, F, 1, col, out);
  ctx.ks->add_f32(out, x, out, h * w * F);
}

int64_t max_of(std::initializer_list<int64_t> v) { return *std::max_element(v.begin(), v.end()); }

}  // namespace

ViewDecoderPlan plan_view_decoder(const ModelConfig& c, int64_t ch, int64_t band_rows) {
  ViewDecoderPlan p{};
  const int64_t F = c.head_fuse, U2 = c.head_up[2];
  const uint32_t* L = c.head_levels;
  const uint32_t* U = c.head_up;
  p.h[0] = cfg_hp(c), p.w[0] = cfg_wp(c);
  for (int l = 1; l < 4; ++l) p.h[l] = down_size(p.h[l - 1]), p.w[l] = down_size(p.w[l - 1]);
  p.H = c.img_h, p.W = c.img_w;
  p.band = band_rows < 1 ? 1 : band_rows;
  const int64_t a0 = p.h[0] * p.w[0], s8 = 4 * a0;  // the patch grid and the stride-8 map
  ScratchCarve k;
  p.x0 = k.take(a0 * L[0]);
  p.f[0] = p.x0;
  for (int l = 1; l < 4; ++l) p.f[l] = k.take(p.h[l] * p.w[l] * L[l]);
  for (int l = 0; l < 4; ++l) p.r[l] = k.take(p.h[l] * p.w[l] * F);
  p.pa = k.take(s8 * F), p.pb = k.take(s8 * F), p.pc = k.take(s8 * F);
  p.tmp = k.take(a0 * std::max<int64_t>(F, L[0]));
  p.col_floats = kHeadRows * 9 * max_of({L[0], L[1], L[2], L[3], F, U2});
  p.col = k.take(p.col_floats);
  p.chunk = k.take(kHeadRows * max_of({L[0], U[0], U[1], U2}));
  int64_t band = 0;
  for (int j = 0; j < 3; ++j) {
    p.proj[j] = k.take((s8 << (2 * j)) * U[j]);  // stage j's projection, at its input resolution
    band = std::max(band, (p.band + 4) * (4 * p.w[0] << j) * U[j]);
  }
  p.band_u = k.take(band);
  p.band_t = k.take(band);
  p.total = k.total;
  (void)ch;  // the output goes to the caller's buffer
  return p;
}

namespace {
// Upsampling stage j of a view decoder: its projection `proj` [h][w][C] (whole) → bilinear
// ×2 and deblocking in bands of output rows → the next stage's projection `next` [2h][2w][·]
// or, after the last stage (next_w null), the final 3×3 conv into out [2h][2w][ch].
void upsample_stage(const HeadCtx& ctx, const DeblockW& deblock, const LinearW* next_w, const LinearW& final_w,
                    const ViewDecoderPlan& P, const float* proj, int64_t h, int64_t w, int64_t C, float* s, float* next,
                    float* out) {
  const int64_t H = 2 * h, W = 2 * w, halo = next_w ? 1 : 2;
  float *bu = s + P.band_u, *bt = s + P.band_t;
  for (int64_t r0 = 0; r0 < H; r0 += P.band) {
    const int64_t r1 = std::min(H, r0 + P.band);
    const int64_t a = std::max<int64_t>(0, r0 - halo), b = std::min(H, r1 + halo);
    heads::resize_bilinear_rows(*ctx.ks, proj, h, w, C, H, W, a, b, bu);
    const MapRows band{bu, a, b - a, H, W, C};
    const int64_t d0 = std::max<int64_t>(0, r0 - halo + 1), d1 = std::min(H, r1 + halo - 1);
    deblock_rows(ctx, deblock, bu, band, d0, d1, bt, s + P.chunk);
    if (next_w)
      ctx.linear(*next_w, bu + (r0 - a) * W * C, (r1 - r0) * W, C, next + r0 * W * next_w->out, next_w->out);
    else if (!direct_conv3x3(ctx, final_w, band, r0, r1, s + P.col, P.col_floats, out + r0 * W * final_w.out))
      conv3x3_rows(ctx, final_w, band, 1, W, r0, r1, false, kern::Act::kNone, s + P.col, out + r0 * W * final_w.out);
  }
}
}  // namespace

void run_view_decoder(const HeadCtx& ctx, const ModelConfig& c, const ViewDecoderW& w, const ViewDecoderPlan& P,
                      const float* tokens, int64_t ch, float* s, float* out) {
  const int64_t D = c.dec_dim, F = c.head_fuse;
  const uint32_t* L = c.head_levels;
  const uint32_t* U = c.head_up;
  const int64_t* h = P.h;
  const int64_t* wd = P.w;
  float* col = s + P.col;
  float* tmp = s + P.tmp;
  float* chunk = s + P.chunk;
  // Patch grid: projection to L0 channels and deblocking.
  float* x0 = s + P.x0;
  ctx.linear(w.proj, tokens, h[0] * wd[0], D, x0, L[0]);
  deblock_rows(ctx, w.deblock, x0, whole_map(x0, h[0], wd[0], L[0]), 0, h[0], tmp, chunk);
  // Single-scale pyramid by stride-2 convs, and each level's 3×3 projection to F.
  for (int l = 0; l < 3; ++l) conv3x3(ctx, w.down[l], s + P.f[l], h[l], wd[l], L[l], 2, col, s + P.f[l + 1]);
  for (int l = 0; l < 4; ++l) conv3x3(ctx, w.rn[l], s + P.f[l], h[l], wd[l], L[l], 1, col, s + P.r[l]);
  // Top-down fusion (DPT FeatureFusionBlocks); the path p lives in pa.
  float *pa = s + P.pa, *pb = s + P.pb, *pc = s + P.pc;
  rcu(ctx, w.fuse[3].rcu2, s + P.r[3], h[3], wd[3], F, tmp, col, pb);
  ctx.linear(w.fuse[3].out, pb, h[3] * wd[3], F, pc, F);
  heads::resize_bilinear_rows(*ctx.ks, pc, h[3], wd[3], F, h[2], wd[2], 0, h[2], pa);
  for (int l = 2; l >= 0; --l) {
    const int64_t n = h[l] * wd[l];
    rcu(ctx, w.fuse[l].rcu1, s + P.r[l], h[l], wd[l], F, tmp, col, pb);
    ctx.ks->add_f32(pa, pb, pa, n * F);
    rcu(ctx, w.fuse[l].rcu2, pa, h[l], wd[l], F, tmp, col, pb);
    ctx.linear(w.fuse[l].out, pb, n, F, pc, F);
    const int64_t ht = l > 0 ? h[l - 1] : 2 * h[0], wt = l > 0 ? wd[l - 1] : 2 * wd[0];
    heads::resize_bilinear_rows(*ctx.ks, pc, h[l], wd[l], F, ht, wt, 0, ht, pa);
  }
  // Progressive ×2 upsampling from stride 8: a 1×1 projection, bilinear ×2, deblocking.
  int64_t hc = 2 * h[0], wc = 2 * wd[0];
  ctx.linear(w.up_proj[0], pa, hc * wc, F, s + P.proj[0], U[0]);
  for (int j = 0; j < 3; ++j, hc *= 2, wc *= 2)
    upsample_stage(ctx, w.up_deblock[j], j < 2 ? &w.up_proj[j + 1] : nullptr, w.out, P, s + P.proj[j], hc, wc, U[j], s,
                   j < 2 ? s + P.proj[j + 1] : nullptr, out);
  (void)ch;
}

int64_t depth_adaptor_floats(const ModelConfig& c) {
  ScratchCarve k;
  k.take(kHeadRows * c.dec_dim);  // LN rows
  k.take(kHeadRows * c.dec_dim);  // hidden rows
  k.take(c.dec_dim);              // mean token
  return k.total;
}

void run_depth_adaptor(const HeadCtx& ctx, const ModelConfig& c, const DepthAdaptorW& w, const float* tokens,
                       float* z, float* ab, float* scratch) {
  const int64_t D = c.dec_dim, np = cfg_np(c);
  ScratchCarve k;
  float* ln = scratch + k.take(kHeadRows * D);
  float* hid = scratch + k.take(kHeadRows * D);
  float* mean = scratch + k.take(D);
  for (int64_t r = 0; r < np; r += kHeadRows) {
    const int64_t m = std::min(kHeadRows, np - r);
    ctx.ks->layernorm_f32(tokens + r * D, m, D, w.norm.g, w.norm.b, kLnEps, ln);
    ctx.linear(w.fc1, ln, m, D, hid, D);
    ctx.ks->gelu_f32(hid, m * D);
    ctx.linear(w.fc2, hid, m, D, z + r * D, D);
    ctx.ks->add_f32(z + r * D, tokens + r * D, z + r * D, m * D);
  }
  for (int64_t d = 0; d < D; ++d) {  // mean over the camera's tokens, summed in double
    double acc = 0.0;
    for (int64_t t = 0; t < np; ++t) acc += static_cast<double>(z[t * D + d]);
    mean[d] = static_cast<float>(acc / static_cast<double>(np));
  }
  ctx.linear(w.affine, mean, 1, D, ab, 2);
  heads::softplus_f32(ab, 1);  // a = softplus(α), b = β
}

}  // namespace dtrt
