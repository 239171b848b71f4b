// The fp32 scene tokenizer: six images in, a 32×32×c_tok scene-token buffer out
// (docs/model.md, docs/architecture.md). The graph is a fixed list of coarse nodes built from
// the config; every intermediate tensor and every node's scratch is a buffer with a
// lifetime in node steps, placed by the static planner into the caller's arena.
//
//   static Tokenizer tok;                           // ~120 KB of fixed tables
//   tok.plan(cfg, opts);  n = tok.required_arena_bytes();
//   tok.init(model, rig, arena, n, opts);           // binds weights, precomputes geometry
//   fill tok.input() [n_cams][3][H][W];  tok.run();  read tok.scene_tokens() [32][32][c_tok]
//
// Nothing here allocates, throws or opens files.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/core/arena.h"
#include "runtime/core/config.h"
#include "runtime/core/model_file.h"
#include "runtime/core/parallel.h"
#include "runtime/core/planner.h"
#include "runtime/graph/graph_memory.h"
#include "runtime/core/tensor.h"
#include "runtime/geometry/rig.h"
#include "runtime/graph/weights.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {

namespace tok {
struct ScratchShape;  // runtime/graph/tokenizer_ops.h
}

struct TokenizerOptions {
  // Keep every stage output (encoder features, FPN levels, BEV layers) alive to the end
  // of the frame so it can be read after run(): for golden tests and debugging. Costs
  // arena; off in production, where only the scene tokens survive.
  bool keep_stages = false;
  // Reserve at least this many bytes for the planned region (0: exactly what the plan
  // needs). The Pipeline's full mode uses it so that the decoder can reuse the region
  // after the tokenizer's frame (runtime/graph/pipeline.h).
  size_t min_planned_bytes = 0;
  // Worker threads: a pool made once by the caller (host/thread_pool.h) and handed
  // in; the runtime only calls parallel_for. Null: everything on the calling thread. The
  // arena grows by one set of per-worker scratch per worker.
  const Parallel* parallel = nullptr;
  // Kernel set (runtime/kernels/dispatch.h): null or "auto" for the best this CPU has;
  // a set by name ("scalar", "avx2", "neon", "dotprod", …) to force one (init fails if it cannot
  // run here).
  const char* kernels = nullptr;
  // Called before every Linear/conv with its fp32 input rows (calibration in dt-quant,
  // per-layer errors in dt-accuracy). The name is the weight tensor's. With a pool it may
  // be called from several workers at once. Null in production.
  void (*observer)(void* ctx, const char* weight, const float* x, int64_t rows, int64_t cols, int64_t ld) = nullptr;
  void* observer_ctx = nullptr;
  // Called before (end = false) and after (end = true) every graph node: the host times
  // stages with it (dt-bench). Null in production.
  void (*node_hook)(void* ctx, int node, bool end) = nullptr;
  void* node_hook_ctx = nullptr;
};

struct PlanSummary {
  size_t planned_bytes = 0;     // the planned (reused) region
  size_t lower_bound = 0;       // the largest set of buffers alive at one step
  size_t persistent_bytes = 0;  // geometry, positional encoding, packed weights
  size_t arena_bytes = 0;       // what required_arena_bytes() returns
  int n_buffers = 0;
  int n_nodes = 0;
};

class Tokenizer {
 public:
  static constexpr int kMaxNodes = 160;
  static constexpr int kMaxStages = 3 + 4 + 3 * kMaxEncLayers + 1;

  // Builds the graph and the memory plan for a config; no arena needed.
  Status plan(const ModelConfig& cfg, const TokenizerOptions& opts);
  size_t required_arena_bytes() const { return summary_.arena_bytes; }
  const PlanSummary& summary() const { return summary_; }

  // plan() for the model's config, then binds weights, checks the rig, places buffers in
  // the arena and precomputes the rig geometry. The model bytes must outlive the tokenizer.
  Status init(const ModelFile& model, const Rig& rig, uint8_t* arena, size_t arena_bytes,
              const TokenizerOptions& opts);

  TensorView input() const;         // [n_cams, 3, img_h, img_w]; fill before every run()
  // camera_valid: bit c set when camera c delivered this frame. A camera whose bit is clear
  // is dropped from the visibility mask for this frame: no cell samples it, and the cells
  // it saw are averaged over the cameras that remain (docs/cameras.md, frame sync).
  Status run(uint32_t camera_valid = 0xffffffffu);
  TensorView scene_tokens() const;  // [32, 32, c_tok]; valid until the next run()

  int stage_count() const { return n_stages_; }
  const char* stage_name(int i) const { return stages_[i].name; }
  TensorView stage(int i) const;  // valid after run() when keep_stages (else only scene_tokens)

  int buffer_count() const { return mem_.count(); }
  const char* buffer_name(int i) const { return mem_.name(i); }
  const PlanBuffer& buffer_plan(int i) const { return mem_.plan_of(i); }
  const ModelConfig& config() const { return cfg_; }
  const Arena& arena() const { return arena_; }  // after init: the planned region, the guards
  const char* kernel_name() const;  // the kernel set init chose (e.g. "x86-avx512")
  int node_count() const { return n_nodes_; }
  // The node's kind ("patch_embed", "vit_block", "conv", "self_attn", …) and its index
  // (block, layer or conv number).
  const char* node_kind(int i) const;
  int node_index(int i) const { return nodes_[i].index; }
  const TokenizerWeights& weights() const { return w_; }

 private:
  enum class Op : uint8_t {
    kPatchEmbed, kVitBlock, kVitTap, kUpsample2x, kMaxPool, kConv, kUpsampleAdd,
    kValueInput, kValueProj, kSelfAttn, kCrossAttn, kFfn, kPatchify, kQueryInit,
  };
  struct Node {
    Op op;
    int16_t in[4];
    int16_t out;
    int16_t scratch;  // -1 when the node needs none
    int16_t index;    // block / layer / conv number
  };
  struct Stage {
    char name[40];
    int buffer;
  };

  int add_node(Op op, int in0, int in1, int out, int64_t scratch_floats, int index);
  void add_stage(const char* name, int buffer);
  Status build_graph();            // runtime/graph/tokenizer_graph.cc
  void build_encoder(int feats[3]);
  int build_fpn(const int feats[3], int64_t* keys);
  int build_bev(int value_input, int64_t keys);
  size_t persistent_layout(size_t* offsets) const;  // returns total bytes

  float* f(int buffer) const { return mem_.f32(buffer); }
  void exec(const Node& n);
  // runtime/graph/tokenizer_encoder_ops.cc
  void exec_patch_embed(const Node& n);
  void exec_vit_block(const Node& n);
  void exec_vit_tap(const Node& n);
  void vit_rope(float* qkv, int64_t r, int64_t m) const;
  void residual(const float* x, const float* t, const float* gamma, int64_t rows, float* y) const;
  void exec_upsample2x(const Node& n);
  void exec_maxpool(const Node& n);
  void exec_upsample_add(const Node& n);
  void exec_conv(const Node& n);
  // runtime/graph/tokenizer_bev_ops.cc
  void exec_query_init(const Node& n);
  void exec_value_input(const Node& n);
  void exec_value_proj(const Node& n);
  void exec_self_attn(const Node& n);
  void exec_cross_attn(const Node& n);
  void exec_ffn(const Node& n);
  void exec_patchify(const Node& n);
  void value_proj_hm(const LinearW& l, const float* x, int64_t rows, int64_t heads, float* out, float* scratch,
                     const tok::ScratchShape& s, int64_t part);
  uint32_t cameras_seeing(int64_t cell) const;

  // y[M, out] = act(x[M, in] · Wᵀ + b) in the layer's stored precision, on the calling
  // worker (its slice of the pack scratch); `packed`: l's int8 weights from an S8Prepack
  // (runtime/graph/linear.h), or null. linear_rows splits M over the pool.
  void linear(const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y, int64_t ldy, ref::Act act,
              int worker, const int8_t* packed = nullptr) const;
  void linear_rows(const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y, int64_t ldy,
                   ref::Act act) const;
  // The int8 weights of ls[0, count) packed once over the pool (S8Prepack), each into the
  // shared part parts[i] of node n's scratch, sized by the planner with S8Prepack::bytes;
  // packed[i] is what linear() then reads (null: the file's weights).
  void prepack(const Node& n, const tok::ScratchShape& s, const LinearW* const* ls, const int64_t* parts, int count,
               const int8_t** packed) const;
  // Runs fn(task, worker) for task in [0, n) on the pool (or inline).
  template <class F>
  void parallel(int n, F&& fn) const;
  int workers() const { return parallel_workers(opts_.parallel); }

  ModelConfig cfg_{};
  TokenizerOptions opts_{};
  bool planned_ = false, ready_ = false;
  PlanSummary summary_{};

  GraphMemory mem_;
  Node nodes_[kMaxNodes];
  int n_nodes_ = 0;
  Stage stages_[kMaxStages];
  int n_stages_ = 0;
  int in_images_ = -1, out_tokens_ = -1, bev_query0_ = -1;
  uint32_t camera_valid_ = 0xffffffffu;  // of the frame being run

  // Bound at init.
  TokenizerWeights w_{};
  Arena arena_;
  // Persistent (arena tail), computed at init from the rig and the weights:
  float* ref_cam_ = nullptr;     // [n_cams][N][Z][2] normalised image coordinates
  uint8_t* vis_ = nullptr;       // [n_cams][N] camera sees the cell at some anchor
  uint8_t* count_ = nullptr;     // [N] cameras that see the cell
  float* bev_pos_ = nullptr;     // [N][C] positional encoding
  float* rope_cos_ = nullptr;    // [Np][hd_vit/2] DINOv3 RoPE tables (runtime/kernels/ref/rope.h)
  float* rope_sin_ = nullptr;    // [Np][hd_vit/2]
  uint8_t* pack_ = nullptr;      // [workers][pack_stride_] the Linear kernels' packed-input scratch
  size_t pack_stride_ = 0;
  float* quant_deq_ = nullptr;   // [Σ out] int8 Linears: in_scale · w_scale, per output channel
  int32_t* quant_wsum_ = nullptr;  // [Σ out] int8 Linears: Σ_k q_w
  int64_t linear_rows_total_ = 0, linear_k_max_ = 0;  // over every Linear of the config (plan)
  const kern::KernelSet* ks_ = nullptr;
  int32_t* level_hw_ = nullptr;  // [4][2]
  int64_t* level_start_ = nullptr;  // [4]
};

// Convenience: arena bytes that init() will need for this config. Plans on a Tokenizer
// on the stack (sizeof(Tokenizer), about 60 KB); on a small ECU stack, call plan() and
// required_arena_bytes() on the instance you will init instead.
Status required_arena_bytes(const ModelConfig& cfg, const TokenizerOptions& opts, size_t* out);

}  // namespace dtrt
