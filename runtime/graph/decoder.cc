#include "runtime/graph/decoder.h"

#include <cmath>
#include <cstdio>
#include <cstring>

#include "runtime/geometry/view_geometry.h"
#include "runtime/graph/decoder_attention.h"
#include "runtime/graph/heads.h"
#include "runtime/kernels/ref/conv2d.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/masked_attention.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {

namespace {
constexpr int64_t kRows = 64;  // row chunk of the LayerNorm / Linear / MLP passes: bounds their scratch
constexpr float kLnEps = 1e-5f;
constexpr int64_t kViewPatch = 16;
const int64_t kHeadCh[3] = {3, 1, kSemClasses};  // rgb, depth, sem

const char* const kOutputNames[Decoder::kNumOutputs] = {
    "decoder.cls",     "decoder.scene_tokens", "decoder.view_tokens", "heads.occupancy",
    "heads.rgb",       "heads.depth",          "heads.depth_affine",  "heads.semantics",
};
}  // namespace

const char* Decoder::output_name(int o) { return o >= 0 && o < kNumOutputs ? kOutputNames[o] : "?"; }

// ---------------------------------------------------------------------------------------
// Graph and plan

int Decoder::add_node(Op op, int in, int out0, size_t scratch_floats, int index) {
  if (n_nodes_ >= kMaxNodes || out0 < 0 || mem_.full()) return -1;
  const int step = n_nodes_;
  Node& n = nodes_[n_nodes_++];
  n.op = op;
  n.in = static_cast<int16_t>(in);
  n.out[0] = static_cast<int16_t>(out0);
  n.out[1] = n.out[2] = -1;
  n.index = static_cast<int16_t>(index);
  n.scratch = -1;
  if (scratch_floats > 0) {
    char name[40];
    std::snprintf(name, sizeof name, "decoder.scratch.%d", step);
    n.scratch = static_cast<int16_t>(mem_.add(name, static_cast<int64_t>(scratch_floats)));
  }
  return step;
}

Status Decoder::build_graph() {
  const ModelConfig& c = cfg_;
  const int64_t T = seq_, D = c.dec_dim, hd = D / c.dec_heads, mlp = 4 * D, hp = cfg_hp(c), wp = cfg_wp(c);
  const int64_t H = c.img_h, W = c.img_w, N = cfg_bev_cells(c), Co = kOccChannels, p = c.tok_patch;
  char name[40];

  const int64_t scene_shape[3] = {kTokGrid, kTokGrid, c.c_tok};
  in_scene_ = mem_.add_external("input.scene_tokens", 3, scene_shape);
  const int64_t view_shape[4] = {c.n_cams, hp, wp, D};
  in_view_ = mem_.add_external("decoder.view_init", 4, view_shape);

  int x = mem_.add("decoder.embed", T, D);
  add_node(Op::kEmbed, in_scene_, x, 0, 0);
  // The attention's scratch (decoder_attention.h), 64-byte aligned inside the node's scratch.
  const size_t attn = masked_attention_gemm_scratch_bytes(opts_.attn_tile, opts_.attn_tile, T, hd) / sizeof(float) + 16;
  for (uint32_t i = 0; i < c.dec_blocks; ++i) {
    std::snprintf(name, sizeof name, "decoder.block%u", i);
    const int y = mem_.add(name, T, D);
    add_node(Op::kBlock, x, y, static_cast<size_t>(T * 4 * D + kRows * (2 * D + mlp)) + attn, static_cast<int>(i));
    x = y;
  }
  outputs_[kOutCls] = mem_.add(kOutputNames[kOutCls], 1, D);
  outputs_[kOutScene] = mem_.add(kOutputNames[kOutScene], kTokGrid, kTokGrid, D);
  outputs_[kOutView] = mem_.add(kOutputNames[kOutView], c.n_cams, hp, wp, D);
  add_node(Op::kFinalNorm, x, outputs_[kOutCls], 0, 0);
  if (n_nodes_ > 0) {
    nodes_[n_nodes_ - 1].out[1] = static_cast<int16_t>(outputs_[kOutScene]);
    nodes_[n_nodes_ - 1].out[2] = static_cast<int16_t>(outputs_[kOutView]);
  }

  // Occupancy: LN rows and their Linear (chunked), the plane, the depthwise result, the logit volume.
  outputs_[kOutOccupancy] = mem_.add(kOutputNames[kOutOccupancy], kOccX, kOccY, kOccZ, kOccClasses);
  const size_t occ_scratch = static_cast<size_t>(kRows * (D + p * p * Co) + 2 * N * Co + N * kVisSlices * kOccClasses +
                                                 kVisSlices * Co + heads::resample_scratch_floats(kOccX, kOccY, kOccZ));
  add_node(Op::kOccHead, outputs_[kOutScene], outputs_[kOutOccupancy], occ_scratch, 0);

  // View heads, one node each; per camera: the patch rows, the unpatchified map, its GELU.
  outputs_[kOutRgb] = mem_.add(kOutputNames[kOutRgb], c.n_cams, H, W, 3);
  outputs_[kOutDepth] = mem_.add(kOutputNames[kOutDepth], c.n_cams, H, W);
  outputs_[kOutDepthAffine] = mem_.add(kOutputNames[kOutDepthAffine], c.n_cams, 2);
  outputs_[kOutSemantics] = mem_.add(kOutputNames[kOutSemantics], c.n_cams, H, W, kSemClasses);
  const int head_out[3] = {outputs_[kOutRgb], outputs_[kOutDepth], outputs_[kOutSemantics]};
  for (int h = 0; h < 3; ++h) {
    add_node(Op::kViewHead, outputs_[kOutView], head_out[h], static_cast<size_t>(3 * H * W * kHeadCh[h] + D + 2), h);
    if (h == 1 && n_nodes_ > 0) nodes_[n_nodes_ - 1].out[1] = static_cast<int16_t>(outputs_[kOutDepthAffine]);
  }
  for (int o = 0; o < kNumOutputs; ++o) mem_.keep(outputs_[o]);

  if (mem_.full() || n_nodes_ >= kMaxNodes)
    return make_status(StatusCode::kUnsupported, "decoder graph too large for this build (%d buffers, %d nodes)",
                       mem_.count(), n_nodes_);
  return Status::Ok();
}

// Persistent tensors in one fixed order; offsets from the start of the persistent block.
size_t Decoder::persistent_layout(size_t* off) const {
  const ModelConfig& c = cfg_;
  const size_t D = c.dec_dim, cams = c.n_cams;
  const size_t sizes[] = {
      kTokGrid * kTokGrid * c.c_tok * sizeof(float),         // scene input
      cams * static_cast<size_t>(np_) * 6 * sizeof(float),   // rays
      cams * kTokGrid * kTokGrid,                            // token visibility
      static_cast<size_t>(nv_) * D * sizeof(float),          // view_init
      decoder_tiles_bytes(c, opts_.attn_tile),               // tile schedule
      3 * 9 * 3 * sizeof(float), 1 * 9 * 1 * sizeof(float),  // packed refine convs: rgb, depth,
      kSemClasses * 9 * kSemClasses * sizeof(float),         // sem
      kern::linear_pack_bytes(4 * static_cast<int64_t>(D)),  // Linear pack scratch (largest K: fc2)
  };
  size_t total = 0;
  for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; ++i) {
    if (off) off[i] = total;
    total += align_up(sizes[i]);
  }
  return total;
}

Status Decoder::plan(const ModelConfig& cfg, const DecoderOptions& opts) {
  planned_ = ready_ = false;
  DTRT_RETURN_IF_ERROR(validate_config(cfg));
  if (cfg.dec_blocks == 0)
    return make_status(StatusCode::kUnsupported, "the model config has no decoder (dec_blocks = 0): full mode needs one");
  if (cfg.dec_blocks > static_cast<uint32_t>(kMaxDecBlocks))
    return make_status(StatusCode::kUnsupported, "dec_blocks %u, this build supports at most %d", cfg.dec_blocks,
                       kMaxDecBlocks);
  if (cfg.dec_dim != cfg.c_tok)
    return make_status(StatusCode::kUnsupported, "dec_dim %u must equal c_tok %u (the decoder has no input projection)",
                       cfg.dec_dim, cfg.c_tok);
  if (cfg.dec_heads == 0 || cfg.dec_dim % cfg.dec_heads != 0)
    return make_status(StatusCode::kBadModelFile, "config: dec_dim %u not divisible by dec_heads %u", cfg.dec_dim,
                       cfg.dec_heads);
  if (opts.attn_tile < 1 || opts.attn_tile > 1024)
    return make_status(StatusCode::kInvalidArgument, "attn_tile %d not in [1, 1024]", opts.attn_tile);
  cfg_ = cfg;
  opts_ = opts;
  np_ = static_cast<int32_t>(cfg_np(cfg));
  nv_ = static_cast<int32_t>(cfg.n_cams) * np_;
  seq_ = 1 + kSceneTokens + nv_;
  mem_.clear();
  n_nodes_ = 0;
  DTRT_RETURN_IF_ERROR(build_graph());
  for (int s = 0; s < n_nodes_; ++s) {
    const Node& n = nodes_[s];
    const int used[5] = {n.in, n.out[0], n.out[1], n.out[2], n.scratch};
    for (int b : used) mem_.use(b, s);
  }
  DTRT_RETURN_IF_ERROR(mem_.plan(n_nodes_));
  persistent_bytes_ = persistent_layout(nullptr);
  planned_ = true;
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------
// Init

namespace {
Status check_rig(const ModelConfig& c, const Rig& rig) {
  DTRT_RETURN_IF_ERROR(validate_rig(rig));
  if (rig.n_cams != c.n_cams)
    return make_status(StatusCode::kBadRig, "rig '%s' has %u cameras, the model expects %u", rig.name, rig.n_cams,
                       c.n_cams);
  return Status::Ok();
}
}  // namespace

Status Decoder::init(const ModelFile& model, const Rig& rig, uint8_t* arena, size_t arena_bytes,
                     const DecoderOptions& opts) {
  ready_ = false;
  if (model.header == nullptr) return make_status(StatusCode::kInvalidArgument, "model file not parsed");
  DTRT_RETURN_IF_ERROR(plan(model.config, opts));
  DTRT_RETURN_IF_ERROR(bind_decoder_from_model(model, &w_));
  DTRT_RETURN_IF_ERROR(check_rig(cfg_, rig));
  const size_t need = required_arena_bytes();
  if (arena == nullptr || arena_bytes < need)
    return make_status(StatusCode::kArenaTooSmall, "arena is %zu bytes, the decoder needs %zu", arena_bytes, need);
  arena_.reset(arena, arena_bytes);
  uint8_t* p = static_cast<uint8_t*>(arena_.alloc_persistent(persistent_bytes_));
  if (p == nullptr || !arena_.reserve_planned(planned_bytes()))
    return make_status(StatusCode::kArenaTooSmall, "arena is %zu bytes, the decoder needs %zu", arena_bytes, need);
  mem_.bind(arena_.planned_base());
  DTRT_RETURN_IF_ERROR(init_common(rig, p));
  arena_.arm_canaries();
  ready_ = true;
  return Status::Ok();
}

Status Decoder::init_shared(const ModelFile& model, const Rig& rig, uint8_t* planned, size_t planned_size,
                            uint8_t* arena, size_t arena_bytes, const DecoderOptions& opts) {
  ready_ = false;
  if (model.header == nullptr) return make_status(StatusCode::kInvalidArgument, "model file not parsed");
  DTRT_RETURN_IF_ERROR(plan(model.config, opts));
  DTRT_RETURN_IF_ERROR(bind_decoder_from_model(model, &w_));
  DTRT_RETURN_IF_ERROR(check_rig(cfg_, rig));
  if (planned == nullptr || planned_size < planned_bytes() || reinterpret_cast<uintptr_t>(planned) % kArenaAlign != 0)
    return make_status(StatusCode::kArenaTooSmall, "shared planned region is %zu bytes (64-byte aligned), the decoder needs %zu",
                       planned ? planned_size : 0, planned_bytes());
  const size_t need = Arena::bytes_needed(0, persistent_bytes_);
  if (arena == nullptr || arena_bytes < need)
    return make_status(StatusCode::kArenaTooSmall, "decoder persistent arena is %zu bytes, it needs %zu", arena_bytes, need);
  arena_.reset(arena, arena_bytes);
  uint8_t* p = static_cast<uint8_t*>(arena_.alloc_persistent(persistent_bytes_));
  if (p == nullptr)
    return make_status(StatusCode::kArenaTooSmall, "decoder persistent arena is %zu bytes, it needs %zu", arena_bytes, need);
  mem_.bind(planned);
  DTRT_RETURN_IF_ERROR(init_common(rig, p));
  arena_.arm_canaries();
  ready_ = true;
  return Status::Ok();
}

Status Decoder::init_common(const Rig& rig, uint8_t* p) {
  if (opts_.kernels != nullptr && !kern::select_kernels(opts_.kernels))
    return make_status(StatusCode::kUnsupported, "kernel set '%s' is not available on this build and CPU",
                       opts_.kernels);
  ks_ = &kern::kernels();
  const ModelConfig& c = cfg_;
  const int64_t D = c.dec_dim, R = kRayHidden;
  size_t off[9];
  persistent_layout(off);
  scene_in_ = reinterpret_cast<float*>(p + off[0]);
  rays_ = reinterpret_cast<float*>(p + off[1]);
  vis_ = p + off[2];
  view_init_ = reinterpret_cast<float*>(p + off[3]);
  tiles_mem_ = p + off[4];
  for (int h = 0; h < 3; ++h) refine_packed_[h] = reinterpret_cast<float*>(p + off[5 + h]);
  pack_ = p + off[8];
  std::memset(scene_in_, 0, kTokGrid * kTokGrid * c.c_tok * sizeof(float));
  mem_.set_external(in_scene_, scene_in_);
  mem_.set_external(in_view_, view_init_);

  compute_plucker_rays(c, rig, rays_);
  compute_token_visibility(c, rig, vis_);
  build_decoder_tiles(c, vis_, opts_.attn_tile, tiles_mem_, &tiles_);
  if (tiles_.n_tiles > decoder_tiles_capacity(c, opts_.attn_tile) || tiles_.tiles[ref::kTileMixed] != 0)
    return make_status(StatusCode::kInternal, "decoder tile schedule out of bounds or not clean");

  // View tokens (docs/model.md §6): they depend on the rig and the weights only.
  for (int32_t v = 0; v < nv_; ++v) {
    const int32_t cam = v / np_, patch = v % np_;
    float h1[kRayHidden], h2[kRayHidden];
    ref::linear_f32(rays_ + static_cast<size_t>(v) * 6, 1, 6, 6, w_.ray_fc1.w, w_.ray_fc1.b, R, h1, R);
    ref::gelu_f32(h1, R);
    ref::linear_f32(h1, 1, R, R, w_.ray_fc2.w, w_.ray_fc2.b, R, h2, R);
    float* o = view_init_ + static_cast<size_t>(v) * D;
    ref::linear_f32(h2, 1, R, R, w_.ray_proj.w, w_.ray_proj.b, D, o, D);
    for (int64_t d = 0; d < D; ++d)
      o[d] += w_.mask_token[d] + w_.view_pos_embed[patch * D + d] + w_.cams_embeds[cam * D + d];
  }
  const ViewHeadW* hw[3] = {&w_.rgb, &w_.depth, &w_.sem};
  for (int h = 0; h < 3; ++h) ref::pack_conv_weight(hw[h]->refine.w, kHeadCh[h], kHeadCh[h], 3, 3, refine_packed_[h]);
  return Status::Ok();
}

void Decoder::linear(const LinearW& l, const float* x, int64_t M, int64_t K, int64_t ldx, int64_t N, float* y,
                     int64_t ldy) const {
  ks_->linear_f32(x, M, K, ldx, l.w, K, l.b, N, y, ldy, kern::Act::kNone, pack_);
}

TensorView Decoder::scene_input() const { return mem_.view(in_scene_); }
TensorView Decoder::output(int o) const { return mem_.view(outputs_[o]); }

const char* Decoder::stage_name(int i) const {
  if (i < kNumOutputs) return kOutputNames[i];
  return i == kNumOutputs ? "decoder.view_init" : "decoder.rays";
}

TensorView Decoder::stage(int i) const {
  if (i < kNumOutputs) return output(i);
  const int64_t cams = cfg_.n_cams, hp = cfg_hp(cfg_), wp = cfg_wp(cfg_);
  if (i == kNumOutputs) return make_view_f32(view_init_, cams, hp, wp, cfg_.dec_dim);
  return make_view_f32(rays_, cams, hp, wp, 6);
}

Status Decoder::run() {
  if (!ready_) return make_status(StatusCode::kInvalidArgument, "decoder run() before a successful init()");
  for (int s = 0; s < n_nodes_; ++s) {
    const Node& n = nodes_[s];
    switch (n.op) {
      case Op::kEmbed: exec_embed(n); break;
      case Op::kBlock: exec_block(n); break;
      case Op::kFinalNorm: exec_final_norm(n); break;
      case Op::kOccHead: exec_occ_head(n); break;
      case Op::kViewHead: exec_view_head(n); break;
    }
  }
  if (!arena_.canaries_intact())
    return make_status(StatusCode::kInternal, "decoder arena guard bytes overwritten: a kernel wrote outside its region");
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------
// Nodes. The sequence lives in the internal order of decoder_tiles.h:
// [CLS | scene tokens by visibility group (tiles_.scene_order) | view tokens].

void Decoder::exec_embed(const Node& n) {
  const int64_t D = cfg_.dec_dim;
  float* x = f(n.out[0]);
  std::memcpy(x, w_.cls_token, static_cast<size_t>(D) * sizeof(float));
  for (int32_t k = 0; k < kSceneTokens; ++k) {
    const int32_t s = tiles_.scene_order[k];
    ref::add_f32(scene_in_ + static_cast<int64_t>(s) * D, w_.scene_pos_embed + static_cast<int64_t>(s) * D,
                 x + (1 + k) * D, D);
  }
  std::memcpy(x + (1 + kSceneTokens) * D, view_init_, static_cast<size_t>(nv_) * D * sizeof(float));
}

// Pre-norm ViT block over the whole sequence; the attention is the tiled masked kernel.
void Decoder::exec_block(const Node& n) {
  const VitBlockW& bw = w_.blocks[n.index];
  const int64_t T = seq_, D = cfg_.dec_dim, heads = cfg_.dec_heads, hd = D / heads, mlp = 4 * D;
  const float* x = f(n.in);
  float* y = f(n.out[0]);
  float* qkv = f(n.scratch);        // [T][3D]
  float* ao = qkv + T * 3 * D;      // [T][D]
  float* ln = ao + T * D;           // [kRows][D]
  float* hid = ln + kRows * D;      // [kRows][mlp]
  float* tmp = hid + kRows * mlp;   // [kRows][D]
  float* attn = tmp + kRows * D;    // masked-attention scratch (aligned up to 64 bytes below)
  attn += (16 - reinterpret_cast<uintptr_t>(attn) / sizeof(float) % 16) % 16;
  for (int64_t r = 0; r < T; r += kRows) {
    const int64_t m = T - r < kRows ? T - r : kRows;
    ref::layernorm_f32(x + r * D, m, D, bw.norm1.g, bw.norm1.b, kLnEps, ln);
    linear(bw.qkv, ln, m, D, D, 3 * D, qkv + r * 3 * D, 3 * D);
  }
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  const ref::MaskTiles tiles = tiles_.mask_tiles();
  for (int64_t h = 0; h < heads; ++h) {
    const float* base = qkv + h * hd;
    masked_attention_gemm_f32(*ks_, base, 3 * D, base + D, 3 * D, base + 2 * D, 3 * D, hd, scale, tiles, 0, tiles.n_qt,
                              attn, ao + h * hd, D);
  }
  linear(bw.proj, ao, T, D, D, D, y, D);
  ref::add_f32(y, x, y, T * D);
  for (int64_t r = 0; r < T; r += kRows) {
    const int64_t m = T - r < kRows ? T - r : kRows;
    ref::layernorm_f32(y + r * D, m, D, bw.norm2.g, bw.norm2.b, kLnEps, ln);
    linear(bw.fc1, ln, m, D, D, mlp, hid, mlp);
    ref::gelu_f32(hid, m * mlp);
    linear(bw.fc2, hid, m, mlp, mlp, D, tmp, D);
    ref::add_f32(y + r * D, tmp, y + r * D, m * D);
  }
}

// Final LayerNorm; the scene rows go back to raster order.
void Decoder::exec_final_norm(const Node& n) {
  const int64_t D = cfg_.dec_dim;
  const float* x = f(n.in);
  float* cls = f(n.out[0]);
  float* scene = f(n.out[1]);
  float* view = f(n.out[2]);
  ref::layernorm_f32(x, 1, D, w_.norm.g, w_.norm.b, kLnEps, cls);
  for (int32_t k = 0; k < kSceneTokens; ++k)
    ref::layernorm_f32(x + (1 + k) * D, 1, D, w_.norm.g, w_.norm.b, kLnEps,
                       scene + static_cast<int64_t>(tiles_.scene_order[k]) * D);
  ref::layernorm_f32(x + (1 + kSceneTokens) * D, nv_, D, w_.norm.g, w_.norm.b, kLnEps, view);
}

// Occupancy head (docs/model.md §7): LN + Linear to the BEV plane, depthwise + pointwise
// convs, height FiLM and the classifier per slice, trilinear resampling to 200×200×16.
void Decoder::exec_occ_head(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t D = c.dec_dim, p = c.tok_patch, Co = kOccChannels, S = kVisSlices, K = kOccClasses;
  const int64_t Hb = c.bev_h, Wb = c.bev_w, N = Hb * Wb, E = p * p * Co;
  const float* tok = f(n.in);  // [1024][D], raster
  float* ln = f(n.scratch);            // [kRows][D]
  float* e = ln + kRows * D;           // [kRows][p·p·Co]
  float* plane = e + kRows * E;        // [N][Co]  P0, then P1
  float* dw = plane + N * Co;          // [N][Co]
  float* vol = dw + N * Co;            // [N][S][K] logits
  float* g = vol + N * S * K;          // [S][Co]
  float* rs = g + S * Co;              // resampling indices and weights
  for (int64_t r = 0; r < kSceneTokens; r += kRows) {
    const int64_t m = kSceneTokens - r < kRows ? kSceneTokens - r : kRows;
    ref::layernorm_f32(tok + r * D, m, D, w_.occ_norm.g, w_.occ_norm.b, kLnEps, ln);
    linear(w_.occ_proj, ln, m, D, D, E, e, E);
    for (int64_t i = 0; i < m; ++i) {  // unpatchify token r+i into its p×p cells
      const int64_t ti = (r + i) / kTokGrid, tj = (r + i) % kTokGrid;
      for (int64_t dy = 0; dy < p; ++dy)
        std::memcpy(plane + ((p * ti + dy) * Wb + p * tj) * Co, e + i * E + dy * p * Co,
                    static_cast<size_t>(p * Co) * sizeof(float));
    }
  }
  heads::depthwise_conv3x3_nhwc_f32(plane, Hb, Wb, Co, w_.occ_dw.w, w_.occ_dw.b, dw);
  linear(w_.occ_pw, dw, N, Co, Co, Co, plane, Co);  // [Co, Co, 1, 1] is a Linear
  ref::gelu_f32(plane, N * Co);
  for (int64_t cell = 0; cell < N; ++cell) {
    const float* pc = plane + cell * Co;
    for (int64_t k = 0; k < S; ++k)
      for (int64_t ch = 0; ch < Co; ++ch)
        g[k * Co + ch] = pc[ch] * (1.0f + w_.occ_film_scale[k * Co + ch]) + w_.occ_film_shift[k * Co + ch];
    ref::gelu_f32(g, S * Co);
    ref::linear_f32(g, S, Co, Co, w_.occ_cls.w, w_.occ_cls.b, K, vol + cell * S * K, K);
  }
  heads::resample_occupancy_f32(vol, Hb, Wb, S, K, kOccX, kOccY, kOccZ, rs, f(n.out[0]));
}

// View head n.index (0 rgb, 1 depth, 2 sem), camera by camera: per-patch Linear,
// unpatchify, r = u + Conv3×3(GELU(u)); depth adds softplus and the per-camera affine.
void Decoder::exec_view_head(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t D = c.dec_dim, H = c.img_h, W = c.img_w, hp = cfg_hp(c), wp = cfg_wp(c), Ch = kHeadCh[n.index];
  const int64_t HW = H * W, E = kViewPatch * kViewPatch * Ch;
  const ViewHeadW& hw = n.index == 0 ? w_.rgb : n.index == 1 ? w_.depth : w_.sem;
  const float* vt = f(n.in);  // [n_cams][Np][D]
  float* rows = f(n.scratch);  // [Np][256·Ch]
  float* u = rows + HW * Ch;   // [H][W][Ch]
  float* g = u + HW * Ch;      // [H][W][Ch]
  float* mean = g + HW * Ch;   // [D]
  float* ab = mean + D;        // [2]
  for (uint32_t cam = 0; cam < c.n_cams; ++cam) {
    const float* v = vt + static_cast<int64_t>(cam) * np_ * D;
    float* out = f(n.out[0]) + static_cast<int64_t>(cam) * HW * Ch;
    linear(hw.proj, v, np_, D, D, E, rows, E);
    heads::unpatchify_f32(rows, hp, wp, kViewPatch, Ch, u);
    std::memcpy(g, u, static_cast<size_t>(HW * Ch) * sizeof(float));
    ref::gelu_f32(g, HW * Ch);
    ref::conv2d_nhwc_f32(g, H, W, Ch, refine_packed_[n.index], hw.refine.b, Ch, 3, 3, 1, 1, out);
    ref::add_f32(out, u, out, HW * Ch);
    if (n.index != 1) continue;
    // Depth: a_c · softplus(r) + b_c with (a_c, b_c) from the mean view token of the camera.
    for (int64_t d = 0; d < D; ++d) mean[d] = 0.0f;
    for (int32_t t = 0; t < np_; ++t) ref::add_f32(mean, v + t * D, mean, D);
    for (int64_t d = 0; d < D; ++d) mean[d] /= static_cast<float>(np_);
    ref::linear_f32(mean, 1, D, D, w_.depth_affine.w, w_.depth_affine.b, 2, ab, 2);
    heads::softplus_f32(ab, 1);  // a = softplus(α); b = β
    float* affine = f(n.out[1]) + 2 * cam;
    affine[0] = ab[0], affine[1] = ab[1];
    heads::softplus_f32(out, HW);
    for (int64_t i = 0; i < HW; ++i) out[i] = ab[0] * out[i] + ab[1];
  }
}

}  // namespace dtrt
