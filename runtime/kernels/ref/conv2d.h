// Reference 2D convolution and resampling on channels-last maps (fp32, scalar).
//   conv2d_nhwc_f32: out[Ho, Wo, Co] = conv(in[H, W, Ci], w) + bias, zero padding `pad`,
//     stride `stride`. The weight is PRE-PACKED as [Co][kh][kw][Ci] (see pack_conv_weight),
//     so that each tap reads Ci contiguous weights; PyTorch's layout is [Co][Ci][kh][kw].
//   upsample_nearest_nhwc_f32: nearest neighbour with the integer index rule
//     src = (dst · in) div out (docs/model.md §2).
//   maxpool2x2_nhwc_f32: kernel 2, stride 2, no padding, floor.
#pragma once
#include <cstdint>

namespace dtrt {
namespace ref {

int64_t conv_out_size(int64_t in, int k, int stride, int pad);

void pack_conv_weight(const float* w_oihw, int64_t Co, int64_t Ci, int kh, int kw, float* w_ohwi);

void conv2d_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t Ci, const float* w_ohwi, const float* bias,
                     int64_t Co, int kh, int kw, int stride, int pad, float* out);

// out may not alias in. If `add` is true, the result is added to out instead of stored.
void upsample_nearest_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t C, int64_t Ho, int64_t Wo, float* out,
                               bool add);

void maxpool2x2_nhwc_f32(const float* in, int64_t H, int64_t W, int64_t C, float* out);

}  // namespace ref
}  // namespace dtrt
