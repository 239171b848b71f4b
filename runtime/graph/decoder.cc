#include "runtime/graph/decoder.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <type_traits>

#include "runtime/geometry/view_geometry.h"
#include "runtime/graph/decoder_attention.h"
#include "runtime/graph/heads.h"
#include "runtime/graph/linear.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/masked_attention.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {

namespace {
constexpr int64_t kRows = 64;  // row chunk of the LayerNorm / Linear / MLP passes: bounds their scratch
constexpr float kLnEps = 1e-5f;
const int64_t kHeadCh[3] = {3, 1, kSemClasses};  // rgb, depth, sem

int32_t chunks(int64_t n, int64_t step) { return static_cast<int32_t>((n + step - 1) / step); }

template <class F>
void task_trampoline(void* arg, int task, int worker) {
  (*static_cast<F*>(arg))(task, worker);
}

// Rows and the largest inner size over the decoder's quantisable Linears (plan()).
struct LinearSizes {
  int64_t rows = 0, k_max = 0;
};
void add_linear_size(void* ctx, const char*, int64_t out, int64_t in) {
  LinearSizes* s = static_cast<LinearSizes*>(ctx);
  s->rows += out;
  s->k_max = in > s->k_max ? in : s->k_max;
}

const char* const kOutputNames[Decoder::kNumOutputs] = {
    "decoder.cls",     "decoder.scene_tokens", "decoder.view_tokens", "heads.occupancy",
    "heads.rgb",       "heads.depth",          "heads.depth_affine",  "heads.semantics",
};
}  // namespace

const char* Decoder::output_name(int o) { return o >= 0 && o < kNumOutputs ? kOutputNames[o] : "?"; }

const char* Decoder::node_kind(int i) const {
  if (i < 0 || i >= n_nodes_) return "?";
  switch (nodes_[i].op) {
    case Op::kEmbed: return "embed";
    case Op::kBlock: return "block";
    case Op::kFinalNorm: return "final_norm";
    case Op::kOccHead: return "occ_head";
    case Op::kViewHead: return nodes_[i].index == 0 ? "rgb_head" : nodes_[i].index == 1 ? "depth_head" : "sem_head";
  }
  return "?";
}

template <class F>
void Decoder::parallel(int n_tasks, F&& fn) const {
  using Fn = typename std::remove_reference<F>::type;
  run_parallel(opts_.parallel, n_tasks, &task_trampoline<Fn>, &fn);
}

HeadCtx Decoder::head_ctx(int worker) const {
  HeadCtx c = ctx_;
  c.pack = pack_ + static_cast<size_t>(worker) * pack_stride_;
  return c;
}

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
  const int64_t H = c.img_h, W = c.img_w;
  char name[40];

  const int64_t scene_shape[3] = {kTokGrid, kTokGrid, c.c_tok};
  in_scene_ = mem_.add_external("input.scene_tokens", 3, scene_shape);
  const int64_t view_shape[4] = {c.n_cams, hp, wp, D};
  in_view_ = mem_.add_external("decoder.view_init", 4, view_shape);

  int x = mem_.add("decoder.embed", T, D);
  add_node(Op::kEmbed, in_scene_, x, 0, 0);
  // A block's scratch: qkv [T][3D] and the attention output [T][D], shared; then per worker
  // its LayerNorm / MLP rows and the attention's scratch (decoder_attention.h), 64-byte
  // aligned (block_worker_scratch).
  // The fp32 or the int8 masked attention (an int8 model's blocks), whichever needs more.
  const size_t attn_f32 = masked_attention_gemm_scratch_bytes(opts_.attn_tile, opts_.attn_tile, T, hd);
  const size_t attn_s8 = masked_attention_gemm_s8_scratch_bytes(opts_.attn_tile, T, hd);
  const int64_t attn = static_cast<int64_t>((attn_f32 > attn_s8 ? attn_f32 : attn_s8) / sizeof(float)) + 16;
  block_worker_floats_ = aligned_floats(kRows * (2 * D + mlp) + attn);
  const int64_t nw = workers();
  for (uint32_t i = 0; i < c.dec_blocks; ++i) {
    std::snprintf(name, sizeof name, "decoder.block%u", i);
    const int y = mem_.add(name, T, D);
    add_node(Op::kBlock, x, y, static_cast<size_t>(aligned_floats(T * 4 * D) + nw * block_worker_floats_),
             static_cast<int>(i));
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

  // Occupancy (from the tokenizer's scene tokens), then the view heads, camera by camera.
  outputs_[kOutOccupancy] = mem_.add(kOutputNames[kOutOccupancy], c.occ_grid[0], c.occ_grid[1], c.occ_grid[2], kOccClasses);
  occ_plan_ = plan_occ_head(c, kOccBandRows, nw);
  add_node(Op::kOccHead, in_scene_, outputs_[kOutOccupancy], static_cast<size_t>(occ_plan_.total), 0);
  outputs_[kOutRgb] = mem_.add(kOutputNames[kOutRgb], c.n_cams, H, W, 3);
  outputs_[kOutDepth] = mem_.add(kOutputNames[kOutDepth], c.n_cams, H, W);
  outputs_[kOutDepthAffine] = mem_.add(kOutputNames[kOutDepthAffine], c.n_cams, 2);
  outputs_[kOutSemantics] = mem_.add(kOutputNames[kOutSemantics], c.n_cams, H, W, kSemClasses);
  const int head_out[3] = {outputs_[kOutRgb], outputs_[kOutDepth], outputs_[kOutSemantics]};
  for (int h = 0; h < 3; ++h) {
    view_plan_[h] = plan_view_decoder(c, kHeadCh[h]);
    // The depth head also holds its adaptor's tokens z [Np][D] and the adaptor's scratch.
    // One camera's scratch per worker: the cameras run in parallel.
    const int64_t extra = h == 1 ? aligned_floats(np_ * D) + depth_adaptor_floats(c) : 0;
    add_node(Op::kViewHead, outputs_[kOutView], head_out[h], static_cast<size_t>(nw * aligned_floats(view_plan_[h].total + extra)), h);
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
      static_cast<size_t>(occ_film_floats(c)) * sizeof(float),  // occupancy FiLM (γ, β)
      static_cast<size_t>(occ_axes_floats(c)) * sizeof(float),  // occupancy resampling taps
      static_cast<size_t>(linear_rows_) * sizeof(float),     // int8 deq
      static_cast<size_t>(linear_rows_) * sizeof(int32_t),   // int8 wsum
      static_cast<size_t>(workers()) * align_up(kern::linear_pack_bytes(linear_k_max_)),  // Linear pack scratch (largest K), per worker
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
  LinearSizes sizes;
  list_decoder_linear_weights(cfg, &add_linear_size, &sizes);
  linear_rows_ = sizes.rows;
  linear_k_max_ = sizes.k_max;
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
  size_t off[10];
  persistent_layout(off);
  scene_in_ = reinterpret_cast<float*>(p + off[0]);
  rays_ = reinterpret_cast<float*>(p + off[1]);
  vis_ = p + off[2];
  view_init_ = reinterpret_cast<float*>(p + off[3]);
  tiles_mem_ = p + off[4];
  occ_film_ = reinterpret_cast<float*>(p + off[5]);
  occ_axes_ = reinterpret_cast<float*>(p + off[6]);
  quant_deq_ = reinterpret_cast<float*>(p + off[7]);
  quant_wsum_ = reinterpret_cast<int32_t*>(p + off[8]);
  pack_ = p + off[9];
  pack_stride_ = align_up(kern::linear_pack_bytes(linear_k_max_));
  ctx_.ks = ks_;
  ctx_.pack = pack_;
  ctx_.observer = opts_.observer;
  ctx_.observer_ctx = opts_.observer_ctx;
  DTRT_RETURN_IF_ERROR(init_quant_tables());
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
  init_occ_tables(c, w_.occ, occ_film_, occ_axes_);
  return Status::Ok();
}

// The per-channel tables of the int8 Linears, in the persistent region.
Status Decoder::init_quant_tables() {
  LinearW* lins[kMaxDecBlocks * 4 + 160];
  const int n = collect_decoder_linears(&w_, cfg_, lins, static_cast<int>(sizeof lins / sizeof lins[0]));
  int64_t row = 0;
  for (int i = 0; i < n; ++i) {
    LinearW* l = lins[i];
    if (l->dtype != DType::kI8) continue;
    if (row + l->out > linear_rows_) return make_status(StatusCode::kInternal, "decoder int8 tables larger than planned");
    fill_s8_tables(l, quant_deq_ + row, quant_wsum_ + row);
    row += l->out;
  }
  return Status::Ok();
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
    if (opts_.node_hook) opts_.node_hook(opts_.node_hook_ctx, s, false);
    switch (n.op) {
      case Op::kEmbed: exec_embed(n); break;
      case Op::kBlock: exec_block(n); break;
      case Op::kFinalNorm: exec_final_norm(n); break;
      case Op::kOccHead: exec_occ_head(n); break;
      case Op::kViewHead: exec_view_head(n); break;
    }
    if (opts_.node_hook) opts_.node_hook(opts_.node_hook_ctx, s, true);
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

Decoder::BlockWorkerScratch Decoder::block_worker_scratch(float* scratch, int worker) const {
  const int64_t T = seq_, D = cfg_.dec_dim, mlp = 4 * D;
  BlockWorkerScratch w{};
  w.ln = scratch + aligned_floats(T * 4 * D) + worker * block_worker_floats_;  // [kRows][D]
  w.hid = w.ln + kRows * D;                                                      // [kRows][mlp]
  w.tmp = w.hid + kRows * mlp;                                                   // [kRows][D]
  float* attn = w.tmp + kRows * D;  // the masked attention's scratch, aligned up to 64 bytes
  attn += (16 - reinterpret_cast<uintptr_t>(attn) / sizeof(float) % 16) % 16;
  w.attn = attn;
  return w;
}

// Pre-norm ViT block over the whole sequence; the attention is the tiled masked kernel.
// Row chunks of kRows tokens and the heads are the tasks; a task writes only its own rows
// (or its head's columns of the attention output), so the result does not depend on how
// many workers there are. int8 weights are packed once per frame (S8Prepack) into parts of
// the scratch that are dead at the time: qkv's into the attention output before the qkv
// rows, proj's, fc1's and fc2's into the qkv rows after the attention.
void Decoder::exec_block(const Node& n) {
  const VitBlockW& bw = w_.blocks[n.index];
  const int64_t T = seq_, D = cfg_.dec_dim, heads = cfg_.dec_heads, hd = D / heads, mlp = 4 * D;
  const float* x = f(n.in);
  float* y = f(n.out[0]);
  float* scratch = f(n.scratch);
  float* qkv = scratch;         // [T][3D]
  float* ao = qkv + T * 3 * D;  // [T][D]
  const int32_t n_chunks = chunks(T, kRows);
  S8Prepack qkv_pack(*ks_), mlp_pack(*ks_);
  const size_t ao_bytes = static_cast<size_t>(T * D) * sizeof(float), qkv_bytes = 3 * ao_bytes;
  const int8_t* pq = qkv_pack.add(bw.qkv, ao, ao_bytes);
  const size_t at_fc1 = S8Prepack::bytes(bw.proj.in, bw.proj.out);
  const size_t at_fc2 = at_fc1 + S8Prepack::bytes(bw.fc1.in, bw.fc1.out);
  int8_t* mlp_at = reinterpret_cast<int8_t*>(qkv);
  const int8_t* pp = mlp_pack.add(bw.proj, mlp_at, qkv_bytes);
  const int8_t* p1 = at_fc1 <= qkv_bytes ? mlp_pack.add(bw.fc1, mlp_at + at_fc1, qkv_bytes - at_fc1) : nullptr;
  const int8_t* p2 = at_fc2 <= qkv_bytes ? mlp_pack.add(bw.fc2, mlp_at + at_fc2, qkv_bytes - at_fc2) : nullptr;
  if (qkv_pack.tasks()) parallel(qkv_pack.tasks(), [&](int t, int) { qkv_pack.run(t); });
  parallel(n_chunks, [&](int t, int wk) {
    const int64_t r = t * kRows, m = T - r < kRows ? T - r : kRows;
    const BlockWorkerScratch w = block_worker_scratch(scratch, wk);
    ks_->layernorm_f32(x + r * D, m, D, bw.norm1.g, bw.norm1.b, kLnEps, w.ln);
    head_ctx(wk).linear(bw.qkv, w.ln, m, D, qkv + r * 3 * D, 3 * D, kern::Act::kNone, pq);
  });
  const float scale = 1.0f / std::sqrt(static_cast<float>(hd));
  const ref::MaskTiles tiles = tiles_.mask_tiles();
  // An int8 block (its qkv Linear int8) runs the int8 attention, as the tokenizer's ViT does.
  const auto attention = bw.qkv.dtype == DType::kI8 ? masked_attention_gemm_s8 : masked_attention_gemm_f32;
  parallel(static_cast<int>(heads), [&](int h, int wk) {
    const float* base = qkv + h * hd;
    attention(*ks_, base, 3 * D, base + D, 3 * D, base + 2 * D, 3 * D, hd, scale, tiles, 0, tiles.n_qt,
              block_worker_scratch(scratch, wk).attn, ao + h * hd, D);
  });
  if (mlp_pack.tasks()) parallel(mlp_pack.tasks(), [&](int t, int) { mlp_pack.run(t); });
  parallel(n_chunks, [&](int t, int wk) {
    const int64_t r = t * kRows, m = T - r < kRows ? T - r : kRows;
    const BlockWorkerScratch w = block_worker_scratch(scratch, wk);
    const HeadCtx ctx = head_ctx(wk);
    ctx.linear(bw.proj, ao + r * D, m, D, y + r * D, D, kern::Act::kNone, pp);
    ks_->add_f32(y + r * D, x + r * D, y + r * D, m * D);
    ks_->layernorm_f32(y + r * D, m, D, bw.norm2.g, bw.norm2.b, kLnEps, w.ln);
    ctx.linear(bw.fc1, w.ln, m, D, w.hid, mlp, kern::Act::kNone, p1);
    ks_->gelu_f32(w.hid, m * mlp);
    ctx.linear(bw.fc2, w.hid, m, mlp, w.tmp, D, kern::Act::kNone, p2);
    ks_->add_f32(y + r * D, w.tmp, y + r * D, m * D);
  });
}

// Final LayerNorm; the scene rows go back to raster order.
void Decoder::exec_final_norm(const Node& n) {
  const int64_t D = cfg_.dec_dim;
  const float* x = f(n.in);
  float* cls = f(n.out[0]);
  float* scene = f(n.out[1]);
  float* view = f(n.out[2]);
  ks_->layernorm_f32(x, 1, D, w_.norm.g, w_.norm.b, kLnEps, cls);
  for (int32_t k = 0; k < kSceneTokens; ++k)
    ks_->layernorm_f32(x + (1 + k) * D, 1, D, w_.norm.g, w_.norm.b, kLnEps,
                       scene + static_cast<int64_t>(tiles_.scene_order[k]) * D);
  ks_->layernorm_f32(x + (1 + kSceneTokens) * D, nv_, D, w_.norm.g, w_.norm.b, kLnEps, view);
}

// Occupancy head (docs/model.md §7) on the tokenizer's scene tokens (runtime/graph/heads_occ.cc),
// its bands spread over the workers.
void Decoder::exec_occ_head(const Node& n) {
  HeadPool pool;
  pool.ctx0 = ctx_;
  pool.self = this;
  pool.run = [](void* self, int tasks, HeadPool::Task fn, void* arg) {
    const Decoder* d = static_cast<const Decoder*>(self);
    d->parallel(tasks, [&](int t, int wk) { fn(arg, t, wk, d->head_ctx(wk)); });
  };
  run_occ_head(pool, cfg_, w_.occ, occ_plan_, occ_film_, occ_axes_, f(n.in), f(n.scratch), f(n.out[0]));
}

// View head n.index (0 rgb, 1 depth, 2 sem), camera by camera (runtime/graph/heads_view.cc);
// depth runs its adaptor first and ends with a_c · softplus(pred) + b_c. The cameras are the
// tasks, each in its worker's slice of the node's scratch.
void Decoder::exec_view_head(const Node& n) {
  const ModelConfig& c = cfg_;
  const int64_t D = c.dec_dim, HW = int64_t{c.img_h} * c.img_w, ch = kHeadCh[n.index];
  const ViewDecoderW& vw = n.index == 0 ? w_.rgb : n.index == 1 ? w_.depth : w_.sem;
  const ViewDecoderPlan& plan = view_plan_[n.index];
  const int64_t extra = n.index == 1 ? aligned_floats(np_ * D) + depth_adaptor_floats(c) : 0;
  const int64_t per_worker = aligned_floats(plan.total + extra);
  parallel(static_cast<int>(c.n_cams), [&](int cam, int wk) {
    const HeadCtx ctx = head_ctx(wk);
    float* scratch = f(n.scratch) + wk * per_worker;
    float* z = scratch + plan.total;               // depth: [Np][D] adapted tokens
    float* adaptor = z + aligned_floats(np_ * D);  // depth: the adaptor's scratch
    const float* v = f(n.in) + static_cast<int64_t>(cam) * np_ * D;
    float* out = f(n.out[0]) + static_cast<int64_t>(cam) * HW * ch;
    if (n.index != 1) {
      run_view_decoder(ctx, c, vw, plan, v, ch, scratch, out);
      return;
    }
    float* ab = f(n.out[1]) + 2 * cam;
    run_depth_adaptor(ctx, c, w_.depth_adaptor, v, z, ab, adaptor);
    run_view_decoder(ctx, c, vw, plan, z, ch, scratch, out);
    heads::softplus_affine(*ctx.ks, out, HW, ab[0], ab[1]);
  });
}

}  // namespace dtrt
