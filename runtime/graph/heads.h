// Reference kernels of the decoder's task heads (fp32, scalar; docs/model.md §7), on
// channels-last maps:
//   depthwise_conv3x3_nhwc_f32  out[h, w, c] = b[c] + Σ_{dy,dx} w[c, 0, dy, dx]·in[h+dy−1, w+dx−1, c]
//                               (zero padding 1, PyTorch's [C, 1, 3, 3] weight as is)
//   unpatchify_f32              patch rows [gh·gw][p·p·C] → map [gh·p, gw·p, C]:
//                               map[p·i + dy, p·j + dx, c] = rows[i·gw + j][(dy·p + dx)·C + c]
//   linear_axis / resample_occupancy_f32
//                               PyTorch's trilinear interpolation, align_corners=False, of a
//                               [H, W, S, K] logit volume to [X, Y, Z, K] = [W→X, H→Y, S→Z]
//   softplus_f32                PyTorch's F.softplus (β = 1, threshold 20), in place
#pragma once
#include <cstdint>

namespace dtrt {
namespace heads {

void depthwise_conv3x3_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t C, const float* w, const float* bias,
                                float* out);

void unpatchify_f32(const float* rows, int64_t gh, int64_t gw, int64_t p, int64_t C, float* map);

// One axis of linear interpolation from `in` samples to `out` samples (align_corners=False):
// for output d, i0[d], i1[d] and the weights l0[d], l1[d] of the two inputs.
void linear_axis(int64_t in, int64_t out, int32_t* i0, int32_t* i1, float* l0, float* l1);

// vol [H][W][S][K] → occ [X][Y][Z][K], X from the W axis, Y from H, Z from S.
// scratch: resample_scratch_floats(X, Y, Z) floats (the per-axis indices and weights).
inline int64_t resample_scratch_floats(int64_t X, int64_t Y, int64_t Z) { return 4 * (X + Y + Z); }
void resample_occupancy_f32(const float* vol, int64_t H, int64_t W, int64_t S, int64_t K, int64_t X, int64_t Y,
                            int64_t Z, float* scratch, float* occ);

void softplus_f32(float* x, int64_t n);

}  // namespace heads
}  // namespace dtrt
