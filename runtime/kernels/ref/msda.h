// Reference multi-scale deformable attention (fp32, scalar), with the semantics of mmcv's
// multi_scale_deformable_attn_pytorch (docs/model.md §4):
//   value [n_keys, heads, hd]: levels concatenated (level_start), each level row-major (y, x);
//   loc   [nq, heads, L, P, 2]: (x, y) normalised to [0, 1] per level;
//   aw    [nq, heads, L, P]:    attention weights (already softmaxed by the caller);
//   out   [nq, heads·hd]:       Σ_{l,p} aw · bilinear(value_l, x·W_l − 0.5, y·H_l − 0.5),
//          zero padding outside the map, align_corners = False.
// With accumulate, the result is added to out (spatial cross-attention sums cameras).
#pragma once
#include <cstdint>

namespace dtrt {
namespace ref {

struct MsdaLevels {
  int L;
  const int32_t* hw;     // [L][2]: (H_l, W_l)
  const int64_t* start;  // [L]: first key of level l
};

// Adds w · bilinear(value map, px, py) to acc[hd]; the map is [H, W] of rows `ld`
// floats apart, each tap reading hd contiguous floats. px, py in pixels.
void bilinear_accumulate_f32(const float* map, int64_t H, int64_t W, int64_t ld, int64_t hd, float px, float py,
                             float w, float* acc);

void msda_f32(const float* value, const MsdaLevels& levels, int64_t heads, int64_t hd, const float* loc,
              const float* aw, int64_t nq, int64_t P, float* out, bool accumulate);

// The same sum with the value maps HEAD-MAJOR, the layout the tiled fast kernels use:
// value_hm [heads][n_keys][hd] (each head's levels concatenated, row-major (y, x)), so each
// bilinear tap reads hd contiguous floats of one head. out [nq][heads·hd] as above.
void msda_hm_f32(const float* value_hm, int64_t n_keys, const MsdaLevels& levels, int64_t heads, int64_t hd,
                 const float* loc, const float* aw, int64_t nq, int64_t P, float* out, bool accumulate);

// inv_wh[2l] = 1/W_l, inv_wh[2l + 1] = 1/H_l from hw [L][2] = (H_l, W_l): what
// ca_locations multiplies by.
void level_reciprocals(const int32_t* hw, int64_t L, float* inv_wh);

// The spatial cross-attention's sampling locations of one camera-cell pair (docs/model.md
// §4): loc[h][l][p] = ref_pts[p mod Z] + off[h][l][p] · (1/W_l, 1/H_l), with inv_wh [L][2]
// = (1/W_l, 1/H_l). ref_pts [Z][2], off and loc [H][L][P][2]. (The graph and dt-bench share
// it; a running index instead of p mod Z: that division per tap was a third of the pass.)
void ca_locations(const float* ref_pts, int64_t Z, const float* off, int64_t H, int64_t L, int64_t P,
                  const float* inv_wh, float* loc);

}  // namespace ref
}  // namespace dtrt
