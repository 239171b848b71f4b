// The task heads as the decoder runs them (docs/model.md §7, docs/decoder.md "Heads"):
//   run_view_decoder   one camera through a ViewTokenDecoder (DPT-style): tokens [Hp][Wp][D]
//                      → [img_h][img_w][Ch], the ×2 upsampling stages in row bands
//   run_depth_adaptor  one camera's residual token MLP and its (a, b)
//   run_occ_head       scene tokens [32][32][c_tok] → occupancy logits [X][Y][Z][18],
//                      the upsampled volume in bands of output rows
// Every conv and Linear goes through run_linear (runtime/graph/linear.h) on the active kernel
// set, in the weight's stored precision; depthwise convs, resizing, FiLM and resampling are
// the scalar references of runtime/graph/heads.h. Scratch comes from the caller (the
// decoder's planned node scratch), laid out by the *Plan structs, which plan() sizes and
// run() follows, so the two cannot disagree.
#pragma once
#include <cstdint>
#include <type_traits>

#include "runtime/core/config.h"
#include "runtime/graph/decoder_weights.h"
#include "runtime/kernels/dispatch.h"

namespace dtrt {

struct HeadCtx {
  const kern::KernelSet* ks = nullptr;
  void* pack = nullptr;  // kern::linear_pack_bytes(largest K), 64-byte aligned
  void (*observer)(void* ctx, const char* weight, const float* x, int64_t rows, int64_t cols, int64_t ld) = nullptr;
  void* observer_ctx = nullptr;
  // packed: l's int8 weights from an S8Prepack (runtime/graph/linear.h), or null.
  void linear(const LinearW& l, const float* x, int64_t M, int64_t ldx, float* y, int64_t ldy,
              kern::Act act = kern::Act::kNone, const int8_t* packed = nullptr) const;
};

// The decoder's workers as a head spreads tasks over them: for_each(n, fn) calls
// fn(task, worker, ctx) for every task in [0, n), ctx the calling worker's (its Linear pack
// buffer). With `run` null the tasks run in order on the caller, as worker 0 with `ctx0`.
struct HeadPool {
  using Task = void (*)(void* arg, int task, int worker, const HeadCtx& ctx);
  HeadCtx ctx0;
  void* self = nullptr;
  void (*run)(void* self, int n, Task fn, void* arg) = nullptr;

  template <class F>
  void for_each(int n, F&& fn) const {
    using Fn = typename std::remove_reference<F>::type;
    if (run == nullptr) {
      for (int t = 0; t < n; ++t) fn(t, 0, ctx0);
      return;
    }
    run(self, n, [](void* arg, int t, int wk, const HeadCtx& c) { (*static_cast<Fn*>(arg))(t, wk, c); }, &fn);
  }
};

constexpr int64_t kHeadRows = 64;     // pixels per im2col / Linear chunk
constexpr int64_t kViewBandRows = 32;  // output rows per band of each ×2 upsampling stage
constexpr int64_t kOccBandRows = 16;   // occupancy output rows (along y) per band

// Floats rounded up to whole 64-byte lines.
inline int64_t aligned_floats(int64_t n) { return (n + 15) / 16 * 16; }
// A carve of one 64-byte aligned float buffer into parts (offsets in floats, each aligned).
struct ScratchCarve {
  int64_t total = 0;
  int64_t take(int64_t floats) {
    const int64_t at = total;
    total += aligned_floats(floats);
    return at;
  }
};

struct ViewDecoderPlan {
  int64_t h[4], w[4];  // pyramid level sizes (level 0 = the patch grid)
  int64_t H, W;        // output size (img_h × img_w)
  int64_t band;        // output rows per band of the upsampling stages
  // Offsets (floats) into the scratch, and its size.
  int64_t x0, f[4], r[4], pa, pb, pc, tmp, col, chunk, proj[3], band_u, band_t, total;
  int64_t col_floats;  // the size of col (im2col rows; the direct int8 output conv's scratch)
};
ViewDecoderPlan plan_view_decoder(const ModelConfig& cfg, int64_t ch, int64_t band_rows = kViewBandRows);
// tokens [Hp·Wp][D] (rows ld_tokens apart) → out [H][W][ch]; scratch: plan.total floats, 64-byte aligned.
void run_view_decoder(const HeadCtx& ctx, const ModelConfig& cfg, const ViewDecoderW& w, const ViewDecoderPlan& plan,
                      const float* tokens, int64_t ch, float* scratch, float* out);

// z = t + fc2(GELU(fc1(LN(t)))) for one camera's Np tokens (z [Np][D]) and (a, b) =
// (softplus(α), β) of Linear(mean z; affine). scratch: depth_adaptor_floats(cfg).
int64_t depth_adaptor_floats(const ModelConfig& cfg);
void run_depth_adaptor(const HeadCtx& ctx, const ModelConfig& cfg, const DepthAdaptorW& w, const float* tokens,
                       float* z, float* ab, float* scratch);

// The scratch: the BEV plane and its depthwise-conv copy shared, then one slice per worker
// (the OccAdaptor's rows and a band's volume): the bands are the tasks, so the workers run
// different bands at once, each in its own slice.
struct OccHeadPlan {
  int64_t Hb, Wb, Hu, Wu, S, Cv, X, Y, Z;
  int64_t band;       // output rows (along y) per band
  int64_t band_rows;  // largest number of volume rows one output band needs (with the refinement halo)
  int64_t plane, plane_tmp;  // shared parts
  int64_t ln, e, up_rows, up_a, up_b, vol, vol_g, vol_t, col, logits;  // in a worker's slice
  int64_t slice, workers, total;  // slice w starts at total − (workers − w)·slice
  int64_t slice_at(int w) const { return total - (workers - w) * slice; }
};
OccHeadPlan plan_occ_head(const ModelConfig& cfg, int64_t band = kOccBandRows, int64_t workers = 1);
// Persistent tables the occupancy head computes at init: FiLM (γ, β) per slice [S][2·Cv]
// and the resampling axes (heads::occupancy_axes_view).
int64_t occ_film_floats(const ModelConfig& cfg);
int64_t occ_axes_floats(const ModelConfig& cfg);
void init_occ_tables(const ModelConfig& cfg, const OccHeadW& w, float* film, float* axes);
// scene [1024][c_tok] (raster) → occ [X][Y][Z][18]; scratch: plan.total floats, on at most
// plan.workers workers of `pool`. The result does not depend on the number of workers.
void run_occ_head(const HeadPool& pool, const ModelConfig& cfg, const OccHeadW& w, const OccHeadPlan& plan,
                  const float* film, const float* axes, const float* scene, float* scratch, float* occ);

}  // namespace dtrt
