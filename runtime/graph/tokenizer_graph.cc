// The tokenizer's graph: the fixed list of coarse nodes a config implies, one buffer per
// tensor and one scratch buffer per node that needs one (sized by the op's own scratch
// function, runtime/graph/tokenizer_ops.h). Lifetimes and the plan: Tokenizer::plan.
#include <cstdio>

#include "runtime/graph/tokenizer.h"
#include "runtime/graph/tokenizer_ops.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {

using tok::kRows;

const char* Tokenizer::node_kind(int i) const {
  switch (nodes_[i].op) {
    case Op::kPatchEmbed: return "patch_embed";
    case Op::kVitBlock: return "vit_block";
    case Op::kVitTap: return "vit_tap";
    case Op::kUpsample2x: return "upsample";
    case Op::kMaxPool: return "maxpool";
    case Op::kConv: return "conv";
    case Op::kUpsampleAdd: return "upsample_add";
    case Op::kValueInput: return "value_input";
    case Op::kValueProj: return "value_proj";
    case Op::kSelfAttn: return "self_attn";
    case Op::kCrossAttn: return "cross_attn";
    case Op::kFfn: return "ffn";
    case Op::kPatchify: return "patchify";
    case Op::kQueryInit: return "query_init";
  }
  return "?";
}

int Tokenizer::add_node(Op op, int in0, int in1, int out, int64_t scratch_floats, int index) {
  if (n_nodes_ >= kMaxNodes || out < 0 || mem_.full()) return -1;
  const int step = n_nodes_;
  Node& n = nodes_[n_nodes_++];
  n.op = op;
  n.in[0] = static_cast<int16_t>(in0);
  n.in[1] = static_cast<int16_t>(in1);
  n.in[2] = n.in[3] = -1;
  n.out = static_cast<int16_t>(out);
  n.index = static_cast<int16_t>(index);
  n.scratch = -1;
  if (scratch_floats > 0) {
    char name[40];
    std::snprintf(name, sizeof name, "scratch.%d", step);
    n.scratch = static_cast<int16_t>(mem_.add(name, scratch_floats));
  }
  return step;
}

void Tokenizer::add_stage(const char* name, int buffer) {
  if (n_stages_ >= kMaxStages || buffer < 0) return;
  std::snprintf(stages_[n_stages_].name, sizeof stages_[n_stages_].name, "%s", name);
  stages_[n_stages_].buffer = buffer;
  if (opts_.keep_stages) mem_.keep(buffer);
  ++n_stages_;
}

// Image encoder (docs/model.md §1): patch embedding, the ViT blocks over all tokens
// [n_cams][prefix + Np][d], and the three taps (final LayerNorm of the patch tokens after
// block vit_out_idx[k], [n_cams][Hp][Wp][d]) the FPN reads.
void Tokenizer::build_encoder(int feats[3]) {
  const ModelConfig& c = cfg_;
  const int64_t cams = c.n_cams, hp = cfg_hp(c), wp = cfg_wp(c), d = c.vit_dim, W = workers();
  const int64_t tokens = cfg_vit_tokens(c);
  char name[40];
  in_images_ = mem_.add("input.images", cams, 3, c.img_h, c.img_w);
  int x = mem_.add("vit.patch_embed", cams, tokens, d);
  add_node(Op::kPatchEmbed, in_images_, -1, x, tok::patch_embed_scratch(c, W).s.floats(), 0);
  for (int k = 0; k < 3; ++k) feats[k] = -1;
  for (uint32_t i = 0; i < c.vit_depth; ++i) {
    std::snprintf(name, sizeof name, "vit.block%u", i);
    const int y = mem_.add(name, cams, tokens, d);
    add_node(Op::kVitBlock, x, -1, y, tok::vit_block_scratch(c, W).s.floats(), static_cast<int>(i));
    for (int k = 0; k < 3; ++k) {
      if (c.vit_out_idx[k] != i) continue;
      std::snprintf(name, sizeof name, "image_features.%d", k);
      feats[k] = mem_.add(name, cams, hp, wp, d);
      add_node(Op::kVitTap, y, -1, feats[k], 0, k);
    }
    x = y;
  }
  for (int k = 0; k < 3; ++k) {
    std::snprintf(name, sizeof name, "image_features.%d", k);
    add_stage(name, feats[k]);
  }
}

// Feature pyramid (docs/model.md §2) and the cross-attention's value input: FPN levels with
// the camera and level embeddings. Returns the value-input buffer and its key count.
int Tokenizer::build_fpn(const int feats[3], int64_t* keys_out) {
  const ModelConfig& c = cfg_;
  const int64_t cams = c.n_cams, d = c.vit_dim, C = c.c_bev, W = workers();
  char name[40];
  uint32_t lh[4], lw[4];
  for (uint32_t l = 0; l < 4; ++l) fpn_level_shape(c, l, &lh[l], &lw[l]);
  // P0 = L0 + up(P1) with L0 = Conv1x1(c0), c0 = up(f_0): a 1×1 conv commutes with the ×2
  // nearest upsampling (each output pixel is the conv of one replicated input pixel, bit for
  // bit), and P1 has f_0's size, so P0 = up(Conv1x1(f_0) + P1) — the lateral runs on a
  // quarter of the pixels, and neither c0 (d channels at stride 8) nor L0 there is made.
  const int c2 = mem_.add("fpn.c2", cams, lh[2], lw[2], d);
  add_node(Op::kMaxPool, feats[2], -1, c2, 0, 0);
  const int cin[3] = {feats[0], feats[1], c2};
  int lat[3];
  for (int l = 0; l < 3; ++l) {
    const int li = l == 0 ? 1 : l;  // lateral 0 at f_0's size (that of level 1)
    std::snprintf(name, sizeof name, "fpn.lateral%d", l);
    lat[l] = mem_.add(name, cams, lh[li], lw[li], C);
    add_node(Op::kConv, cin[l], -1, lat[l], 0, l);  // conv 0..2: laterals
  }
  const int p1 = mem_.add("fpn.p1", cams, lh[1], lw[1], C);
  add_node(Op::kUpsampleAdd, lat[1], lat[2], p1, 0, 0);
  const int p0_half = mem_.add("fpn.p0_half", cams, lh[1], lw[1], C);
  add_node(Op::kUpsampleAdd, lat[0], p1, p0_half, 0, 0);  // same size: L0 + P1
  const int p0 = mem_.add("fpn.p0", cams, lh[0], lw[0], C);
  add_node(Op::kUpsample2x, p0_half, -1, p0, 0, 0);
  const int pin[3] = {p0, p1, lat[2]};
  int outs[4];
  for (int l = 0; l < 4; ++l) {
    std::snprintf(name, sizeof name, "fpn.%d", l);
    outs[l] = mem_.add(name, cams, lh[l], lw[l], C);
    add_node(Op::kConv, l < 3 ? pin[l] : outs[2], -1, outs[l], tok::conv3x3_scratch(c, W).s.floats(),
             3 + l);  // conv 3..6: fpn_convs, as im2col rows + Linear
    add_stage(name, outs[l]);
  }
  int64_t keys = 0;
  for (int l = 0; l < 4; ++l) keys += static_cast<int64_t>(lh[l]) * lw[l];
  const int vin = mem_.add("bev.value_input", cams, keys, C);
  add_node(Op::kValueInput, outs[0], outs[1], vin, 0, 0);
  nodes_[n_nodes_ - 1].in[2] = static_cast<int16_t>(outs[2]);
  nodes_[n_nodes_ - 1].in[3] = static_cast<int16_t>(outs[3]);
  *keys_out = keys;
  return vin;
}

// BEV encoder layers (docs/model.md §4); returns the final BEV buffer.
int Tokenizer::build_bev(int vin, int64_t keys) {
  const ModelConfig& c = cfg_;
  const int64_t cams = c.n_cams, C = c.c_bev, N = cfg_bev_cells(c), W = workers();
  char name[40];
  const int64_t query_shape[2] = {N, C};
  bev_query0_ = mem_.add("bev.query0", 2, query_shape);  // bev_embedding, widened to fp32 per frame
  add_node(Op::kQueryInit, -1, -1, bev_query0_, 0, 0);
  int q = bev_query0_;
  for (uint32_t i = 0; i < c.enc_layers; ++i) {
    std::snprintf(name, sizeof name, "bev.layer%u.value", i);
    const int v = mem_.add(name, cams, keys, C);
    add_node(Op::kValueProj, vin, -1, v, tok::value_proj_scratch(c, W).s.floats(), static_cast<int>(i));

    std::snprintf(name, sizeof name, "bev.layer%u.sa", i);
    const int sa = mem_.add(name, c.bev_h, c.bev_w, C);
    add_node(Op::kSelfAttn, q, -1, sa, tok::self_attn_scratch(c, W).s.floats(), static_cast<int>(i));
    add_stage(name, sa);

    std::snprintf(name, sizeof name, "bev.layer%u.ca", i);
    const int ca = mem_.add(name, c.bev_h, c.bev_w, C);
    add_node(Op::kCrossAttn, sa, v, ca, tok::cross_attn_scratch(c, W).s.floats(), static_cast<int>(i));
    add_stage(name, ca);

    std::snprintf(name, sizeof name, "bev.layer%u", i);
    const int ffn = mem_.add(name, c.bev_h, c.bev_w, C);
    add_node(Op::kFfn, ca, -1, ffn, tok::ffn_scratch(c, W).s.floats(), static_cast<int>(i));
    add_stage(name, ffn);
    q = ffn;
  }
  return q;
}

Status Tokenizer::build_graph() {
  int feats[3];
  build_encoder(feats);
  int64_t keys = 0;
  const int vin = build_fpn(feats, &keys);
  const int bev = build_bev(vin, keys);
  // Patchify to scene tokens (docs/model.md §5).
  out_tokens_ = mem_.add("scene_tokens", kTokGrid, kTokGrid, cfg_.c_tok);
  add_node(Op::kPatchify, bev, -1, out_tokens_, tok::patchify_scratch(cfg_, workers()).s.floats(), 0);
  mem_.keep(out_tokens_);
  add_stage("scene_tokens", out_tokens_);

  if (mem_.full() || n_nodes_ >= kMaxNodes)
    return make_status(StatusCode::kUnsupported, "graph too large for this build (%d buffers, %d nodes)", mem_.count(),
                       n_nodes_);
  return Status::Ok();
}

}  // namespace dtrt
