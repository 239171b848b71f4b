// The tokenizer's life cycle: plan (graph + memory plan), init (weights, rig, arena,
// persistent tables), run (the nodes in order). The graph is built in tokenizer_graph.cc,
// the ops run in tokenizer_encoder_ops.cc and tokenizer_bev_ops.cc.
#include "runtime/graph/tokenizer.h"

#include <cstring>

#include "runtime/geometry/geometry.h"
#include "runtime/graph/tokenizer_ops.h"
#include "runtime/graph/linear.h"
#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/rope.h"

namespace dtrt {

namespace {
using ref::Act;

// Counts the Linear rows and the largest K of a config while walking its weights (plan()).
class LinearCounter final : public WeightBinder {
 public:
  const float* bind(const char*, int, const int64_t*) override { return nullptr; }
  void bind_linear(const char*, int ndim, const int64_t* shape, LinearW*) override {
    int64_t in = 1;
    for (int i = 1; i < ndim; ++i) in *= shape[i];
    rows += shape[0];
    k_max = in > k_max ? in : k_max;
  }
  int64_t rows = 0, k_max = 0;
};
}  // namespace

void Tokenizer::linear(const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y, int64_t ldy, Act act,
                       int worker, const int8_t* packed) const {
  if (M <= 0) return;
  if (opts_.observer) opts_.observer(opts_.observer_ctx, l.name, x, M, l.in, ldx);
  run_linear(*ks_, l, x, M, ldx, y, ldy, act, pack_ + static_cast<size_t>(worker) * pack_stride_, packed);
}

void Tokenizer::linear_rows(const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y, int64_t ldy,
                            Act act) const {
  const int64_t rows = 2 * kern::kLinearChunkM;
  parallel(static_cast<int>(tok::chunks(M, rows)), [&](int t, int wk) {
    const int64_t r = t * rows, m = M - r < rows ? M - r : rows;
    linear(l, x + r * ldx, m, ldx, y + r * ldy, ldy, act, wk);
  });
}

void Tokenizer::prepack(const Node& n, const tok::ScratchShape& s, const LinearW* const* ls, const int64_t* parts,
                        int count, const int8_t** packed) const {
  S8Prepack p(*ks_);
  for (int i = 0; i < count; ++i)
    packed[i] = p.add(*ls[i], s.shared_part(f(n.scratch), parts[i]), S8Prepack::bytes(ls[i]->in, ls[i]->out));
  if (p.tasks()) parallel(p.tasks(), [&](int t, int) { p.run(t); });
}

const char* Tokenizer::kernel_name() const { return ks_ ? ks_->name : "none"; }

// Persistent tensors, in one fixed order; offsets from the start of the persistent block.
size_t Tokenizer::persistent_layout(size_t* off) const {
  const ModelConfig& c = cfg_;
  const size_t N = cfg_bev_cells(c), C = c.c_bev;
  const size_t rope_floats = cfg_dinov3(c) ? static_cast<size_t>(cfg_np(c)) * (c.vit_dim / c.vit_heads / 2) : 0;
  const size_t sizes[] = {
      c.n_cams * N * c.z_anchors * 2 * sizeof(float),  // ref_cam
      c.n_cams * N,                                    // vis
      N,                                               // count
      N * C * sizeof(float),                           // bev_pos
      static_cast<size_t>(linear_rows_total_) * sizeof(float),    // quant_deq
      static_cast<size_t>(linear_rows_total_) * sizeof(int32_t),  // quant_wsum
      static_cast<size_t>(workers()) * align_up(kern::linear_pack_bytes(linear_k_max_)),  // pack
      4 * 2 * sizeof(int32_t),                         // level_hw
      4 * sizeof(int64_t),                             // level_start
      rope_floats * sizeof(float),                     // rope_cos
      rope_floats * sizeof(float),                     // rope_sin
  };
  size_t total = 0;
  for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; ++i) {
    if (off) off[i] = total;
    total += align_up(sizes[i]);
  }
  return total;
}

Status Tokenizer::plan(const ModelConfig& cfg, const TokenizerOptions& opts) {
  planned_ = ready_ = false;
  DTRT_RETURN_IF_ERROR(validate_config(cfg));
  if (cfg.vit_depth > kMaxVitDepth || cfg.enc_layers > kMaxEncLayers)
    return make_status(StatusCode::kUnsupported, "config too deep for this build");
  cfg_ = cfg;
  opts_ = opts;
  mem_.clear();
  n_nodes_ = n_stages_ = 0;
  {
    LinearCounter counter;  // walks into w_, which init() binds again from the model
    bind_tokenizer_weights(cfg_, &counter, &w_);
    linear_rows_total_ = counter.rows;
    linear_k_max_ = counter.k_max;
  }
  DTRT_RETURN_IF_ERROR(build_graph());
  // Lifetimes from the node order: a buffer lives from its first to its last use.
  for (int s = 0; s < n_nodes_; ++s) {
    const Node& n = nodes_[s];
    const int used[6] = {n.in[0], n.in[1], n.in[2], n.in[3], n.out, n.scratch};
    for (int b : used) mem_.use(b, s);
  }
  DTRT_RETURN_IF_ERROR(mem_.plan(n_nodes_));
  summary_ = PlanSummary();
  summary_.planned_bytes = mem_.planned_bytes() > opts.min_planned_bytes ? mem_.planned_bytes() : opts.min_planned_bytes;
  summary_.lower_bound = mem_.lower_bound();
  summary_.persistent_bytes = persistent_layout(nullptr);
  summary_.arena_bytes = Arena::bytes_needed(summary_.planned_bytes, summary_.persistent_bytes);
  summary_.n_buffers = mem_.count();
  summary_.n_nodes = n_nodes_;
  planned_ = true;
  return Status::Ok();
}

Status required_arena_bytes(const ModelConfig& cfg, const TokenizerOptions& opts, size_t* out) {
  Tokenizer t;  // sizeof(Tokenizer) of stack; on a small ECU stack call plan() on your own instance
  DTRT_RETURN_IF_ERROR(t.plan(cfg, opts));
  *out = t.required_arena_bytes();
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------
// Init: weights, rig, arena, precomputed geometry

Status Tokenizer::init(const ModelFile& model, const Rig& rig, uint8_t* arena, size_t arena_bytes,
                       const TokenizerOptions& opts) {
  ready_ = false;
  if (model.header == nullptr) return make_status(StatusCode::kInvalidArgument, "model file not parsed");
  DTRT_RETURN_IF_ERROR(plan(model.config, opts));
  DTRT_RETURN_IF_ERROR(bind_from_model(model, &w_));
  DTRT_RETURN_IF_ERROR(validate_rig(rig));
  if (rig.n_cams != cfg_.n_cams)
    return make_status(StatusCode::kBadRig, "rig '%s' has %u cameras, the model expects %u", rig.name, rig.n_cams,
                       cfg_.n_cams);
  if (arena == nullptr || arena_bytes < summary_.arena_bytes)
    return make_status(StatusCode::kArenaTooSmall, "arena is %zu bytes, this model and rig need %zu", arena_bytes,
                       summary_.arena_bytes);
  arena_.reset(arena, arena_bytes);
  size_t off[12];
  const size_t persistent = persistent_layout(off);
  uint8_t* p = static_cast<uint8_t*>(arena_.alloc_persistent(persistent));
  if (p == nullptr || !arena_.reserve_planned(summary_.planned_bytes))
    return make_status(StatusCode::kArenaTooSmall, "arena is %zu bytes, this model and rig need %zu", arena_bytes,
                       summary_.arena_bytes);
  mem_.bind(arena_.planned_base());

  ref_cam_ = reinterpret_cast<float*>(p + off[0]);
  vis_ = p + off[1];
  count_ = p + off[2];
  bev_pos_ = reinterpret_cast<float*>(p + off[3]);
  quant_deq_ = reinterpret_cast<float*>(p + off[4]);
  quant_wsum_ = reinterpret_cast<int32_t*>(p + off[5]);
  pack_ = p + off[6];
  pack_stride_ = align_up(kern::linear_pack_bytes(linear_k_max_));
  level_hw_ = reinterpret_cast<int32_t*>(p + off[7]);
  level_start_ = reinterpret_cast<int64_t*>(p + off[8]);
  rope_cos_ = reinterpret_cast<float*>(p + off[9]);
  rope_sin_ = reinterpret_cast<float*>(p + off[10]);

  // Kernels, and the per-channel tables of the int8 Linears.
  if (opts.kernels != nullptr && !kern::select_kernels(opts.kernels))
    return make_status(StatusCode::kUnsupported, "kernel set '%s' is not built in or this CPU cannot run it",
                       opts.kernels);
  ks_ = &kern::kernels();
  {
    int64_t row = 0;
    bool overflow = false;
    LinearW* lins[kMaxVitDepth * 4 + 16 + kMaxEncLayers * 10];
    const int nl = collect_linears(&w_, cfg_, lins, static_cast<int>(sizeof lins / sizeof lins[0]));
    for (int i = 0; i < nl; ++i) {
      LinearW* l = lins[i];
      if (l->dtype != DType::kI8) continue;
      if (row + l->out > linear_rows_total_) {
        overflow = true;
        break;
      }
      fill_s8_tables(l, quant_deq_ + row, quant_wsum_ + row);
      row += l->out;
    }
    if (overflow) return make_status(StatusCode::kInternal, "int8 tables larger than planned");
  }

  compute_reference_points(cfg_, rig, ref_cam_, vis_, count_);
  if (cfg_dinov3(cfg_))
    ref::rope_tables_dinov3(cfg_hp(cfg_), cfg_wp(cfg_), cfg_.vit_dim / cfg_.vit_heads,
                            static_cast<double>(cfg_.vit_rope_theta), rope_cos_,
                            rope_sin_);
  // Positional encoding: Fourier features through bev_pos_proj. The N×4F features are
  // staged in the planned region, which holds nothing yet at init.
  const int64_t N = cfg_bev_cells(cfg_), C = cfg_.c_bev, F4 = 4 * cfg_.pos_freqs;
  if (static_cast<size_t>(N * F4) * sizeof(float) > summary_.planned_bytes)
    return make_status(StatusCode::kInternal, "planned region too small to stage positional features");
  float* feats = reinterpret_cast<float*>(arena_.planned_base());
  bev_fourier_features(cfg_, feats);
  linear(w_.bev_pos_proj, feats, N, F4, bev_pos_, C, Act::kNone, 0);
  int64_t start = 0;
  for (uint32_t l = 0; l < 4; ++l) {
    uint32_t h, w;
    fpn_level_shape(cfg_, l, &h, &w);
    level_hw_[2 * l] = static_cast<int32_t>(h);
    level_hw_[2 * l + 1] = static_cast<int32_t>(w);
    level_start_[l] = start;
    start += static_cast<int64_t>(h) * w;
  }
  arena_.arm_canaries();
  ready_ = true;
  return Status::Ok();
}

TensorView Tokenizer::input() const { return mem_.view(in_images_); }
TensorView Tokenizer::scene_tokens() const { return mem_.view(out_tokens_); }
TensorView Tokenizer::stage(int i) const { return mem_.view(stages_[i].buffer); }

Status Tokenizer::run(uint32_t camera_valid) {
  if (!ready_) return make_status(StatusCode::kInvalidArgument, "run() before a successful init()");
  camera_valid_ = camera_valid;
  for (int s = 0; s < n_nodes_; ++s) {
    if (opts_.node_hook) opts_.node_hook(opts_.node_hook_ctx, s, false);
    exec(nodes_[s]);
    if (opts_.node_hook) opts_.node_hook(opts_.node_hook_ctx, s, true);
  }
  if (!arena_.canaries_intact())
    return make_status(StatusCode::kInternal, "arena guard bytes overwritten: a kernel wrote outside its region");
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------
// Node execution

void Tokenizer::exec(const Node& n) {
  switch (n.op) {
    case Op::kPatchEmbed: return exec_patch_embed(n);
    case Op::kVitBlock: return exec_vit_block(n);
    case Op::kVitTap: return exec_vit_tap(n);
    case Op::kUpsample2x: return exec_upsample2x(n);
    case Op::kMaxPool: return exec_maxpool(n);
    case Op::kConv: return exec_conv(n);
    case Op::kUpsampleAdd: return exec_upsample_add(n);
    case Op::kValueInput: return exec_value_input(n);
    case Op::kValueProj: return exec_value_proj(n);
    case Op::kSelfAttn: return exec_self_attn(n);
    case Op::kCrossAttn: return exec_cross_attn(n);
    case Op::kFfn: return exec_ffn(n);
    case Op::kPatchify: return exec_patchify(n);
    case Op::kQueryInit: return exec_query_init(n);
  }
}

}  // namespace dtrt
