// The tokenizer's image-side ops (docs/model.md §1, §2): patch embedding, the ViT blocks
// and the feature pyramid. Each takes its scratch parts from the op's own layout in
// runtime/graph/tokenizer_ops.h, the same one the planner sized the buffer with.
#include <cmath>
#include <cstring>

#include "runtime/graph/heads.h"
#include "runtime/graph/linear.h"
#include "runtime/graph/tokenizer.h"
#include "runtime/graph/tokenizer_ops.h"
#include "runtime/kernels/ref/conv2d.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {

using ref::Act;
using tok::chunks;
using tok::kLnEps;
using tok::kRows;
using tok::min64;

// Conv2d(3→d, 16×16, stride 16) as a gather of each patch in (c, ky, kx) order — the
// weight's own order — followed by one Linear, into the patch rows of the token sequence
// [CLS, registers, patches] of each camera; CLS and the registers are copied in. The
// learned-position encoder then adds its table to every token. Tasks: (camera, 64 patches).
void Tokenizer::exec_patch_embed(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t H = c.img_h, W = c.img_w, wp = cfg_wp(c), np = cfg_np(c), d = c.vit_dim;
  const int64_t prefix = cfg_vit_prefix(c), tokens = cfg_vit_tokens(c);
  const int64_t per_cam = chunks(np, kRows);
  const tok::PatchEmbedScratch s = tok::patch_embed_scratch(c, workers());
  float* x = f(n.out);  // [n_cams][tokens][d]
  for (uint32_t cam = 0; cam < c.n_cams; ++cam) {
    float* seq = x + cam * tokens * d;
    std::memcpy(seq, w_.cls_token, static_cast<size_t>(d) * sizeof(float));
    if (c.vit_registers > 0)
      std::memcpy(seq + d, w_.register_tokens, static_cast<size_t>(c.vit_registers * d) * sizeof(float));
    if (w_.pos_embed) ks_->add_f32(seq, w_.pos_embed, seq, prefix * d);
  }
  parallel(static_cast<int>(c.n_cams * per_cam), [&](int t, int wk) {
    const int64_t cam = t / per_cam, t0 = (t % per_cam) * kRows, m = min64(np - t0, kRows);
    float* g = s.s.worker_part(f(n.scratch), wk, s.patches);  // [kRows][768]
    const float* img = f(n.in[0]) + cam * 3 * H * W;
    for (int64_t i = 0; i < m; ++i) {
      const int64_t py = (t0 + i) / wp, px = (t0 + i) % wp;
      float* row = g + i * 768;
      for (int ch = 0; ch < 3; ++ch)
        for (int ky = 0; ky < 16; ++ky)
          std::memcpy(row + (ch * 16 + ky) * 16, img + (ch * H + py * 16 + ky) * W + px * 16, 16 * sizeof(float));
    }
    float* out = x + (cam * tokens + prefix + t0) * d;
    linear(w_.patch_embed, g, m, 768, out, d, Act::kNone, wk);
    if (w_.pos_embed) ks_->add_f32(out, w_.pos_embed + (prefix + t0) * d, out, m * d);
  });
}

// DINOv3's RoPE on the q and k of the patch tokens among qkv rows [r, r + m) (the CLS and
// register tokens keep theirs): q and k are adjacent in a row, so they rotate as 2·heads
// heads. Rows run over cameras; each camera's patch tokens are one contiguous run.
void Tokenizer::vit_rope(float* qkv, int64_t r, int64_t m) const {
  const ModelConfig& c = cfg_;
  const int64_t d = c.vit_dim, hd = d / c.vit_heads, half = hd / 2;
  const int64_t prefix = cfg_vit_prefix(c), tokens = cfg_vit_tokens(c);
  for (int64_t i = 0; i < m;) {
    const int64_t row = r + i, t = row % tokens;
    if (t < prefix) {
      ++i;
      continue;
    }
    const int64_t run = min64(m - i, tokens - t), p = t - prefix;
    ks_->rope_rotate_half_f32(qkv + row * 3 * d, run, 3 * d, 2 * c.vit_heads, hd, rope_cos_ + p * half,
                              rope_sin_ + p * half, half);
    i += run;
  }
}

// Pre-norm ViT block over the token sequences of all cameras (docs/model.md §1):
//   y = x + γ1 ⊙ proj(attn(LN1 x));  y = y + γ2 ⊙ fc2(GELU(fc1(LN2 y)))
// with RoPE on q, k of the patch tokens and the LayerScales γ for DINOv3 (neither for the
// learned-position encoder). Tasks: row chunks for the Linears, (camera, head) for attention.
// int8 weights are packed once per frame (S8Prepack): qkv's before its rows, proj's, fc1's
// and fc2's after the attention, each into scratch that is dead at the time (VitBlockScratch).
void Tokenizer::exec_vit_block(const Node& n) {
  const ModelConfig& c = cfg_;
  const VitBlockW& bw = w_.blocks[n.index];
  const int64_t tokens = cfg_vit_tokens(c), d = c.vit_dim, T = c.n_cams * tokens, heads = c.vit_heads;
  const int64_t hd = d / heads, mlp = c.vit_mlp;
  const float eps = c.vit_ln_eps;
  const bool dinov3 = cfg_dinov3(c);
  const tok::VitBlockScratch s = tok::vit_block_scratch(c, workers());
  const float* x = f(n.in[0]);
  float* y = f(n.out);
  float* qkv = s.s.shared_part(f(n.scratch), s.qkv);     // [T][3d]
  float* ao = s.s.shared_part(f(n.scratch), s.attn_out);  // [T][d]
  const LinearW* ls[4] = {&bw.qkv, &bw.proj, &bw.fc1, &bw.fc2};
  const int8_t* packed[4];  // qkv's now, the other three's after the attention
  prepack(n, s.s, ls, s.packed, 1, packed);
  const int8_t* pq = packed[0];
  const int row_tasks = static_cast<int>(chunks(T, kRows));
  parallel(row_tasks, [&](int t, int wk) {
    const int64_t r = t * kRows, m = min64(T - r, kRows);
    float* ln = s.s.worker_part(f(n.scratch), wk, s.ln);
    ks_->layernorm_f32(x + r * d, m, d, bw.norm1.g, bw.norm1.b, eps, ln);
    linear(bw.qkv, ln, m, d, qkv + r * 3 * d, 3 * d, Act::kNone, wk, pq);
    if (dinov3) vit_rope(qkv, r, m);
  });
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  const int head_tasks = static_cast<int>(c.n_cams * heads);
  parallel(head_tasks, [&](int t, int wk) {
    const int64_t cam = t / heads, h = t % heads;
    float* sc = s.s.worker_part(f(n.scratch), wk, s.attn);
    void* scratch = reinterpret_cast<void*>((reinterpret_cast<uintptr_t>(sc) + 63) / 64 * 64);
    const float* base = qkv + cam * tokens * 3 * d + h * hd;
    auto attention = bw.qkv.dtype == DType::kI8 ? kern::attention_s8 : kern::attention_f32;
    attention(*ks_, base, 3 * d, base + d, 3 * d, base + 2 * d, 3 * d, tokens, tokens, hd, scale, scratch,
              ao + cam * tokens * d + h * hd, d);
  });
  prepack(n, s.s, ls + 1, s.packed + 1, 3, packed + 1);
  const int8_t *pp = packed[1], *p1 = packed[2], *p2 = packed[3];
  parallel(row_tasks, [&](int t, int wk) {
    const int64_t r = t * kRows, m = min64(T - r, kRows);
    float* ln = s.s.worker_part(f(n.scratch), wk, s.ln);       // [kRows][d]
    float* hid = s.s.worker_part(f(n.scratch), wk, s.hidden);  // [kRows][mlp]
    float* tmp = s.s.worker_part(f(n.scratch), wk, s.tmp);     // [kRows][d]
    float* yr = y + r * d;
    linear(bw.proj, ao + r * d, m, d, tmp, d, Act::kNone, wk, pp);
    residual(x + r * d, tmp, bw.ls1, m, yr);
    ks_->layernorm_f32(yr, m, d, bw.norm2.g, bw.norm2.b, eps, ln);
    linear(bw.fc1, ln, m, d, hid, mlp, Act::kNone, wk, p1);
    ks_->gelu_f32(hid, m * mlp);
    linear(bw.fc2, hid, m, mlp, tmp, d, Act::kNone, wk, p2);
    residual(yr, tmp, bw.ls2, m, yr);
  });
}

// y = x + γ ⊙ t (LayerScale) or y = x + t when the block has none; rows of d.
void Tokenizer::residual(const float* x, const float* t, const float* gamma, int64_t rows, float* y) const {
  const int64_t d = cfg_.vit_dim;
  if (gamma) return ks_->layerscale_add_f32(x, t, gamma, rows, d, y);
  ks_->add_f32(x, t, y, rows * d);
}

// Tap k of the encoder: the final LayerNorm of block vit_out_idx[k]'s patch tokens, as
// [n_cams][Hp][Wp][d] (the CLS and register tokens are not passed on). Tasks: (camera, rows).
void Tokenizer::exec_vit_tap(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t np = cfg_np(c), d = c.vit_dim, prefix = cfg_vit_prefix(c), tokens = cfg_vit_tokens(c);
  const int64_t per_cam = chunks(np, kRows);
  parallel(static_cast<int>(c.n_cams * per_cam), [&](int t, int) {
    const int64_t cam = t / per_cam, p0 = (t % per_cam) * kRows, m = min64(np - p0, kRows);
    ks_->layernorm_f32(f(n.in[0]) + (cam * tokens + prefix + p0) * d, m, d, w_.vit_norm.g, w_.vit_norm.b,
                       c.vit_ln_eps, f(n.out) + (cam * np + p0) * d);
  });
}

// FPN level 0's P0: L0 + P1 upsampled ×2 (nearest, integer index rule; build_fpn).
void Tokenizer::exec_upsample2x(const Node& n) {
  const int in = n.in[0];
  const int64_t h = mem_.dim(in, 1), w = mem_.dim(in, 2), C = mem_.dim(in, 3);
  for (uint32_t cam = 0; cam < cfg_.n_cams; ++cam)
    ref::upsample_nearest_nhwc_f32(f(in) + cam * h * w * C, h, w, C, 2 * h, 2 * w, f(n.out) + cam * 4 * h * w * C,
                                   false);
}

// FPN input c2: the third tap max-pooled 2×2.
void Tokenizer::exec_maxpool(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t hp = cfg_hp(c), wp = cfg_wp(c), d = c.vit_dim;
  for (uint32_t cam = 0; cam < c.n_cams; ++cam)
    ref::maxpool2x2_nhwc_f32(f(n.in[0]) + cam * hp * wp * d, hp, wp, d, f(n.out) + cam * (hp / 2) * (wp / 2) * d);
}

// FPN top-down step: out = big + up(small, size of big).
void Tokenizer::exec_upsample_add(const Node& n) {
  const int big = n.in[0], small = n.in[1];
  const int64_t H = mem_.dim(big, 1), W = mem_.dim(big, 2), h = mem_.dim(small, 1), w = mem_.dim(small, 2);
  const int64_t C = mem_.dim(big, 3);
  for (uint32_t cam = 0; cam < cfg_.n_cams; ++cam) {
    float* o = f(n.out) + cam * H * W * C;
    std::memcpy(o, f(big) + cam * H * W * C, static_cast<size_t>(H * W * C) * sizeof(float));
    ref::upsample_nearest_nhwc_f32(f(small) + cam * h * w * C, h, w, C, H, W, o, true);
  }
}

// Convs 0..2 are the 1×1 laterals (a Linear over pixels), 3..6 the 3×3 FPN convs (the last
// with stride 2), each as im2col rows in the weight's own (ci, ky, kx) order and a Linear
// over [Co][Ci·9], so every precision reads the model file's weight directly.
void Tokenizer::exec_conv(const Node& n) {
  const ModelConfig& c = cfg_;
  const int in = n.in[0];
  const int out = n.out;
  const int64_t H = mem_.dim(in, 1), W = mem_.dim(in, 2), Ci = mem_.dim(in, 3), C = c.c_bev;
  const int64_t Ho = mem_.dim(out, 1), Wo = mem_.dim(out, 2);
  if (n.index < 3) {
    const LinearW& l = w_.lateral[n.index];
    linear_rows(l, f(in), c.n_cams * H * W, Ci, f(out), C, Act::kNone);
    return;
  }
  const LinearW& l = w_.fpn[n.index - 3];
  const int stride = n.index == 6 ? 2 : 1;
  const int64_t per_cam = chunks(Ho * Wo, kRows);
  const tok::ConvScratch s = tok::conv3x3_scratch(c, workers());
  const LinearW* ls[1] = {&l};
  const int8_t* packed = nullptr;
  prepack(n, s.s, ls, &s.packed, 1, &packed);
  parallel(static_cast<int>(c.n_cams * per_cam), [&](int t, int wk) {
    const int64_t cam = t / per_cam, p0 = (t % per_cam) * kRows, m = min64(Ho * Wo - p0, kRows);
    float* col = s.s.worker_part(f(n.scratch), wk, s.cols);  // [kRows][Ci·9], (ci, ky, kx) order
    // The decoder heads' im2col (the same rows; a vector one on x86-avx512, bit-identical).
    heads::im2col3x3(*ks_, heads::whole_map(f(in) + cam * H * W * Ci, H, W, Ci), stride, Wo, p0, m, false, col);
    linear(l, col, m, 9 * Ci, f(out) + (cam * Ho * Wo + p0) * C, C, Act::kNone, wk, packed);
  });
}

}  // namespace dtrt
