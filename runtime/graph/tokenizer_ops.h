// What the tokenizer's graph building (tokenizer_graph.cc) and its op execution
// (tokenizer_encoder_ops.cc, tokenizer_bev_ops.cc) share: the row chunk, the parallel-for
// helper, and the scratch layout of every op that needs scratch.
//
// Each op's scratch is stated ONCE, by its *_scratch() function below: the planner sizes the
// node's scratch buffer with floats(), and the op finds its parts at the offsets of the
// same struct, so the plan and the op cannot disagree. Layout of one node's scratch (floats):
//
//   [shared parts ...][worker 0 slice][worker 1 slice]...   slice = the per-worker parts
//
// Internal to runtime/graph; not part of the public API.
#pragma once
#include <cstdint>
#include <type_traits>

#include "runtime/core/config.h"
#include "runtime/graph/tokenizer.h"

namespace dtrt {
namespace tok {

constexpr int64_t kRows = 64;  // row chunk of the BEV and MLP ops: bounds their scratch
constexpr float kLnEps = 1e-5f;

inline int64_t chunks(int64_t n, int64_t size) { return (n + size - 1) / size; }
inline int64_t min64(int64_t a, int64_t b) { return a < b ? a : b; }

// Hands out consecutive float ranges: take(n) returns the offset of the next n floats.
class Carver {
 public:
  int64_t take(int64_t n) {
    const int64_t at = used_;
    used_ += n;
    return at;
  }
  int64_t used() const { return used_; }

 private:
  int64_t used_ = 0;
};

// Floats of a node's scratch: `shared` first, then `workers` slices of `slice` floats.
struct ScratchShape {
  int64_t shared = 0, slice = 0, workers = 1;
  int64_t floats() const { return shared + workers * slice; }
  float* shared_part(float* base, int64_t offset) const { return base + offset; }
  float* worker_part(float* base, int worker, int64_t offset) const { return base + shared + worker * slice + offset; }
};

// Patch embedding: per worker one chunk of gathered patches [kRows][3·16·16].
struct PatchEmbedScratch {
  ScratchShape s;
  int64_t patches;  // worker: [kRows][768]
};
PatchEmbedScratch patch_embed_scratch(const ModelConfig& c, int64_t workers);

// One ViT block over all cameras at once (T = n_cams·tokens rows, tokens = prefix + Np).
struct VitBlockScratch {
  ScratchShape s;
  int64_t qkv, attn_out;       // shared: [T][3d], [T][d]
  // shared: the int8 qkv, proj, fc1 and fc2 weights packed ahead (S8Prepack), over parts
  // that are dead meanwhile: qkv's in attn_out (written only by the attention after the qkv
  // rows), the other three in qkv (dead once the attention is done); a part of their own
  // only where they do not fit.
  int64_t packed[4];
  int64_t ln, hidden, tmp;     // worker: [kRows][d], [kRows][mlp], [kRows][d]
  int64_t attn;                // worker: one attention head's scratch (aligned up to 64 B by the op)
};
VitBlockScratch vit_block_scratch(const ModelConfig& c, int64_t workers);

// A 3×3 FPN conv as im2col rows: per worker [kRows][9·C].
struct ConvScratch {
  ScratchShape s;
  int64_t packed;  // shared: the int8 weight packed ahead (S8Prepack)
  int64_t cols;
};
ConvScratch conv3x3_scratch(const ModelConfig& c, int64_t workers);

// The head-major value projection: per worker one Linear chunk [2·kLinearChunkM][C].
struct ValueProjScratch {
  ScratchShape s;
  int64_t rows;
};
ValueProjScratch value_proj_scratch(const ModelConfig& c, int64_t workers);

// BEV self-attention: head-major values of the whole BEV, then per worker one row chunk's
// parts and the value projection's chunk.
struct SelfAttnScratch {
  ScratchShape s;
  int64_t values;                          // shared: [H][N][hd]
  int64_t qpos, samp, off, aw, loc, proj;  // worker: [kRows][C] ×2, [kRows][H·P·2], [kRows][H·P],
                                           //         [kRows][H·P·2], value_proj rows [2·kLinearChunkM][C]
};
SelfAttnScratch self_attn_scratch(const ModelConfig& c, int64_t workers);

// Spatial cross-attention: per worker one tile of kRows cells.
struct CrossAttnScratch {
  ScratchShape s;
  int64_t qpos, slots, samp;  // [kRows][C] each
  int64_t off, aw;            // [kRows][HLP·2], [kRows][HLP]
  int64_t loc, awc;           // one camera's visible cells: [kRows][HLP·2], [kRows][HLP]
  int64_t idx;                // [kRows] int32 cell index within the tile
};
CrossAttnScratch cross_attn_scratch(const ModelConfig& c, int64_t workers);

// FFN: per worker the hidden rows [kRows][ffn_dim].
struct FfnScratch {
  ScratchShape s;
  int64_t packed[2];  // shared: ffn1's and ffn2's int8 weights packed ahead (S8Prepack)
  int64_t hidden;
};
FfnScratch ffn_scratch(const ModelConfig& c, int64_t workers);

// Patchify: per worker one gathered token row [32][C·p·p].
struct PatchifyScratch {
  ScratchShape s;
  int64_t packed;   // shared: the int8 weights packed once per frame (S8Prepack; unused otherwise)
  int64_t patches;  // worker: [32][C·p·p]
};
PatchifyScratch patchify_scratch(const ModelConfig& c, int64_t workers);

template <class F>
void task_trampoline(void* arg, int task, int worker) {
  (*static_cast<F*>(arg))(task, worker);
}

}  // namespace tok

template <class F>
void Tokenizer::parallel(int n, F&& fn) const {
  using Fn = typename std::remove_reference<F>::type;
  run_parallel(opts_.parallel, n, &tok::task_trampoline<Fn>, &fn);
}

}  // namespace dtrt
