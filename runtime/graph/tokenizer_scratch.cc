// The scratch layout of every tokenizer op, stated once (runtime/graph/tokenizer_ops.h):
// tokenizer_graph.cc sizes each node's scratch buffer from these, and the ops read their
// parts at these offsets.
#include "runtime/graph/tokenizer_ops.h"

#include "runtime/graph/linear.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {
namespace tok {

namespace {

ScratchShape shape(const Carver& shared, const Carver& slice, int64_t workers) {
  ScratchShape s;
  s.shared = shared.used();
  s.slice = slice.used();
  s.workers = workers;
  return s;
}

// Per-worker floats of one ViT attention head: fp32 or int8 (a block whose qkv projection
// is int8 runs its attention in int8, runtime/kernels/ref/attention.h), whichever is larger,
// plus room to align the start up to 64 bytes.
// Floats of a shared part that holds a weight of (in, out) packed ahead (S8Prepack).
int64_t packed_floats(int64_t in, int64_t out) { return static_cast<int64_t>(S8Prepack::bytes(in, out) / sizeof(float)); }

int64_t vit_attention_floats(int64_t n_tokens, int64_t hd) {
  const size_t f = kern::attention_scratch_bytes(n_tokens, hd), q = kern::attention_s8_scratch_bytes(n_tokens, hd);
  return static_cast<int64_t>((f > q ? f : q) / sizeof(float)) + 16;
}

}  // namespace

PatchEmbedScratch patch_embed_scratch(const ModelConfig&, int64_t workers) {
  PatchEmbedScratch r;
  Carver shared, slice;
  r.patches = slice.take(kRows * 3 * 16 * 16);
  r.s = shape(shared, slice, workers);
  return r;
}

VitBlockScratch vit_block_scratch(const ModelConfig& c, int64_t workers) {
  const int64_t d = c.vit_dim, T = static_cast<int64_t>(c.n_cams) * cfg_vit_tokens(c);
  VitBlockScratch r;
  Carver shared, slice;
  r.qkv = shared.take(T * 3 * d);
  r.attn_out = shared.take(T * d);
  const int64_t qkv_floats = packed_floats(d, 3 * d);
  r.packed[0] = qkv_floats <= T * d ? r.attn_out : shared.take(qkv_floats);
  Carver mlp;
  r.packed[1] = mlp.take(packed_floats(d, d));
  r.packed[2] = mlp.take(packed_floats(d, c.vit_mlp));
  r.packed[3] = mlp.take(packed_floats(c.vit_mlp, d));
  const int64_t mlp_at = mlp.used() <= T * 3 * d ? r.qkv : shared.take(mlp.used());
  for (int i = 1; i < 4; ++i) r.packed[i] += mlp_at;
  r.ln = slice.take(kRows * d);
  r.hidden = slice.take(kRows * c.vit_mlp);
  r.tmp = slice.take(kRows * d);
  r.attn = slice.take(vit_attention_floats(cfg_vit_tokens(c), d / c.vit_heads));
  r.s = shape(shared, slice, workers);
  return r;
}

ConvScratch conv3x3_scratch(const ModelConfig& c, int64_t workers) {
  ConvScratch r;
  Carver shared, slice;
  r.packed = shared.take(packed_floats(9 * c.c_bev, c.c_bev));
  r.cols = slice.take(kRows * 9 * c.c_bev);
  r.s = shape(shared, slice, workers);
  return r;
}

ValueProjScratch value_proj_scratch(const ModelConfig& c, int64_t workers) {
  ValueProjScratch r;
  Carver shared, slice;
  r.rows = slice.take(2 * kern::kLinearChunkM * c.c_bev);
  r.s = shape(shared, slice, workers);
  return r;
}

SelfAttnScratch self_attn_scratch(const ModelConfig& c, int64_t workers) {
  const int64_t C = c.c_bev, HP = static_cast<int64_t>(c.sa_heads) * c.sa_points;
  SelfAttnScratch r;
  Carver shared, slice;
  r.values = shared.take(static_cast<int64_t>(cfg_bev_cells(c)) * C);
  r.qpos = slice.take(kRows * C);
  r.samp = slice.take(kRows * C);
  r.off = slice.take(kRows * HP * 2);
  r.aw = slice.take(kRows * HP);
  r.loc = slice.take(kRows * HP * 2);
  r.proj = slice.take(2 * kern::kLinearChunkM * C);
  r.s = shape(shared, slice, workers);
  return r;
}

CrossAttnScratch cross_attn_scratch(const ModelConfig& c, int64_t workers) {
  const int64_t C = c.c_bev, HLP = static_cast<int64_t>(c.ca_heads) * c.ca_levels * c.ca_points;
  CrossAttnScratch r;
  Carver shared, slice;
  r.qpos = slice.take(kRows * C);
  r.slots = slice.take(kRows * C);
  r.samp = slice.take(kRows * C);
  r.off = slice.take(kRows * HLP * 2);
  r.aw = slice.take(kRows * HLP);
  r.loc = slice.take(kRows * HLP * 2);
  r.awc = slice.take(kRows * HLP);
  r.idx = slice.take(kRows);  // int32, one per float slot
  r.s = shape(shared, slice, workers);
  return r;
}

FfnScratch ffn_scratch(const ModelConfig& c, int64_t workers) {
  FfnScratch r;
  Carver shared, slice;
  r.packed[0] = shared.take(packed_floats(c.c_bev, c.ffn_dim));
  r.packed[1] = shared.take(packed_floats(c.ffn_dim, c.c_bev));
  r.hidden = slice.take(kRows * c.ffn_dim);
  r.s = shape(shared, slice, workers);
  return r;
}

PatchifyScratch patchify_scratch(const ModelConfig& c, int64_t workers) {
  PatchifyScratch r;
  Carver shared, slice;
  const int64_t K = static_cast<int64_t>(c.c_bev) * c.tok_patch * c.tok_patch;
  r.packed = shared.take(packed_floats(K, c.c_tok));
  r.patches = slice.take(static_cast<int64_t>(kTokGrid) * K);
  r.s = shape(shared, slice, workers);
  return r;
}

}  // namespace tok
}  // namespace dtrt
