// The spatial-aware multi-view decoder and its task heads (docs/model.md §6, §7;
// docs/decoder.md): 32×32 scene tokens in; refined scene tokens B′, view tokens V′,
// occupancy logits and per-view RGB / depth / semantics out. Like the tokenizer, a fixed
// list of coarse nodes whose buffers the static planner places in the caller's memory.
//
//   static Decoder dec;
//   dec.plan(cfg, opts);                                   // sizes, no memory needed
//   dec.init(model, rig, arena, dec.required_arena_bytes(), opts);
//   fill dec.scene_input() [32][32][c_tok];  dec.run();  read dec.output(Decoder::kOutOccupancy) …
//
// Everything that depends only on the rig and the weights is computed at init into the
// persistent region: the Plücker rays, the token visibility mask, the view tokens (they
// do not depend on the frame), the attention tile schedule (runtime/graph/decoder_tiles.h),
// the occupancy head's FiLM and resampling tables and the int8 Linears' per-channel tables.
// The heads (runtime/graph/heads_exec.h) run camera by camera, their full-resolution and
// upsampled-volume stages in row bands, inside their nodes' planned scratch. The Pipeline (runtime/graph/pipeline.h) runs it after
// the tokenizer in `full` mode and lets its planned buffers reuse the tokenizer's.
// Nothing here allocates, throws or opens files.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/core/arena.h"
#include "runtime/core/config.h"
#include "runtime/core/model_file.h"
#include "runtime/core/parallel.h"
#include "runtime/core/tensor.h"
#include "runtime/geometry/rig.h"
#include "runtime/graph/decoder_tiles.h"
#include "runtime/graph/decoder_weights.h"
#include "runtime/graph/graph_memory.h"
#include "runtime/graph/heads_exec.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {

struct DecoderOptions {
  int32_t attn_tile = 64;  // tokens per attention tile (queries and keys), 1 … 1024
  // Worker threads, as TokenizerOptions::parallel (the Pipeline passes its own). Null: the
  // calling thread. The blocks split their row chunks and their heads over the workers, the
  // view heads their cameras; every task owns its output rows, so a pooled run is
  // bit-identical to a single-threaded one. The arena grows by one set of per-worker scratch
  // (block rows and attention, one camera of a view head, a Linear pack buffer) per worker.
  const Parallel* parallel = nullptr;
  // Kernel set for the Linears ("auto", "scalar", "avx2", …; runtime/kernels/dispatch.h);
  // null: the one already active. It runs every Linear and conv (in the weight's stored
  // precision: f32, bf16, int8), the attention's GEMMs and softmax (fp32,
  // runtime/graph/decoder_attention.h), GELU, LayerNorm and adds; the heads' depthwise
  // convs, resizing, FiLM and resampling are scalar references (runtime/graph/heads.h).
  const char* kernels = nullptr;
  // Called before every Linear/conv with its fp32 input rows, as TokenizerOptions::observer
  // (calibration in dt-quant, per-layer errors in dt-accuracy). With a pool it may be called
  // from several workers at once. Null in production. x is null (rows and cols still given)
  // for an int8 conv that runs without input rows: the view heads' direct output conv.
  void (*observer)(void* ctx, const char* weight, const float* x, int64_t rows, int64_t cols, int64_t ld) = nullptr;
  void* observer_ctx = nullptr;
  // Called before (end = false) and after (end = true) every node, as TokenizerOptions::node_hook
  // (the host times the blocks and each head with it). Null in production.
  void (*node_hook)(void* ctx, int node, bool end) = nullptr;
  void* node_hook_ctx = nullptr;
};

class Decoder {
 public:
  static constexpr int kMaxNodes = kMaxDecBlocks + 8;
  enum Output : int {
    kOutCls, kOutScene, kOutView, kOutOccupancy, kOutRgb, kOutDepth, kOutDepthAffine, kOutSemantics, kNumOutputs
  };
  static const char* output_name(int o);  // "decoder.scene_tokens", "heads.occupancy", …

  // Builds the graph and the memory plan for a config (its decoder fields); no memory needed.
  Status plan(const ModelConfig& cfg, const DecoderOptions& opts);
  size_t planned_bytes() const { return mem_.planned_bytes(); }
  size_t lower_bound() const { return mem_.lower_bound(); }
  size_t persistent_bytes() const { return persistent_bytes_; }
  // A standalone decoder's arena: planned and persistent regions with their guards.
  size_t required_arena_bytes() const { return Arena::bytes_needed(planned_bytes(), persistent_bytes()); }

  // Standalone: planned buffers and persistent data in `arena`.
  Status init(const ModelFile& model, const Rig& rig, uint8_t* arena, size_t arena_bytes, const DecoderOptions& opts);
  // Shared: the planned buffers go to `planned` (≥ planned_bytes(); e.g. another graph's
  // planned region, which the decoder reuses after that graph's frame), the persistent data
  // to `arena` (≥ Arena::bytes_needed(0, persistent_bytes())).
  Status init_shared(const ModelFile& model, const Rig& rig, uint8_t* planned, size_t planned_bytes, uint8_t* arena,
                     size_t arena_bytes, const DecoderOptions& opts);

  TensorView scene_input() const;  // [32, 32, c_tok]; write before every run() (persistent: survives other graphs)
  Status run();
  TensorView output(int o) const;  // valid after run() until the next run() (or another graph's frame when shared)

  // Named f32 tensors for the golden test: the outputs, then decoder.view_init and decoder.rays.
  int stage_count() const { return kNumOutputs + 2; }
  const char* stage_name(int i) const;
  TensorView stage(int i) const;

  // Rig-derived data (persistent, valid after init).
  const uint8_t* token_visibility() const { return vis_; }  // [n_cams][1024]
  const float* rays() const { return rays_; }               // [n_cams][Np][6]
  const DecoderTiles& tiles() const { return tiles_; }

  const DecoderWeights& weights() const { return w_; }  // bound at init (dt-accuracy's per-layer probe)
  const char* kernel_name() const { return ks_ ? ks_->name : "none"; }

  int buffer_count() const { return mem_.count(); }
  const char* buffer_name(int i) const { return mem_.name(i); }
  const PlanBuffer& buffer_plan(int i) const { return mem_.plan_of(i); }
  int node_count() const { return n_nodes_; }
  // "embed", "block", "final_norm", "occ_head", "rgb_head", "depth_head", "sem_head".
  const char* node_kind(int i) const;

 private:
  enum class Op : uint8_t { kEmbed, kBlock, kFinalNorm, kOccHead, kViewHead };
  struct Node {
    Op op;
    int16_t in, scratch, index;
    int16_t out[3];
  };

  int add_node(Op op, int in, int out0, size_t scratch_floats, int index);
  Status build_graph();
  size_t persistent_layout(size_t* offsets) const;
  Status init_common(const Rig& rig, uint8_t* persistent);

  float* f(int buffer) const { return mem_.f32(buffer); }
  int workers() const { return parallel_workers(opts_.parallel); }
  template <class F>
  void parallel(int n_tasks, F&& fn) const;  // fn(task, worker) on the pool, or inline
  HeadCtx head_ctx(int worker) const;        // ctx_ with worker's Linear pack buffer
  // One worker's part of a block's scratch (after the shared qkv and attention output).
  struct BlockWorkerScratch {
    float *ln, *hid, *tmp;
    void* attn;
  };
  BlockWorkerScratch block_worker_scratch(float* scratch, int worker) const;
  Status init_quant_tables();
  void exec_embed(const Node& n);
  void exec_block(const Node& n);
  void exec_final_norm(const Node& n);
  void exec_occ_head(const Node& n);
  void exec_view_head(const Node& n);

  ModelConfig cfg_{};
  DecoderOptions opts_{};
  bool planned_ = false, ready_ = false;
  size_t persistent_bytes_ = 0;
  int32_t seq_ = 0, np_ = 0, nv_ = 0;  // T, patches per camera, view tokens

  GraphMemory mem_;
  Node nodes_[kMaxNodes];
  int n_nodes_ = 0;
  int outputs_[kNumOutputs] = {};
  int in_scene_ = -1, in_view_ = -1;  // external: scene input and view_init (persistent)

  DecoderWeights w_{};
  Arena arena_;  // the persistent region (and the planned one when standalone)
  float* scene_in_ = nullptr;    // [1024][c_tok] scene tokens of the frame
  float* rays_ = nullptr;        // [n_cams][Np][6]
  uint8_t* vis_ = nullptr;       // [n_cams][1024] token visibility M
  float* view_init_ = nullptr;   // [Nv][D] view tokens before block 0
  float* occ_film_ = nullptr;    // [8][2·Cv] FiLM (γ, β) per height slice
  float* occ_axes_ = nullptr;    // the occupancy resampling's per-axis taps (heads::occupancy_axes_view)
  float* quant_deq_ = nullptr;   // [linear_rows_] int8: in_scale · w_scale per output row
  int32_t* quant_wsum_ = nullptr;  // [linear_rows_] int8: weight row sums
  uint8_t* tiles_mem_ = nullptr;
  uint8_t* pack_ = nullptr;      // packed-input scratch of the Linear kernels, one per worker
  size_t pack_stride_ = 0;       // bytes between two workers' pack buffers
  int64_t block_worker_floats_ = 0;  // per-worker part of a block's scratch (block_worker_scratch)
  int64_t linear_rows_ = 0, linear_k_max_ = 0;  // over the quantisable Linears (plan)
  const kern::KernelSet* ks_ = nullptr;
  HeadCtx ctx_{};
  OccHeadPlan occ_plan_{};
  ViewDecoderPlan view_plan_[3]{};  // rgb, depth, sem
  DecoderTiles tiles_{};
};

}  // namespace dtrt
