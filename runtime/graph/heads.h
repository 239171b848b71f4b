// Reference kernels of the decoder's task heads (fp32, scalar; docs/model.md §7). Maps are
// channels-last [rows][W][C]; a head may hold only a band of a taller map's rows (MapRows),
// so that full-resolution maps never exist whole (docs/decoder.md, "Arena"). Every conv
// with weights runs as im2col rows in the PyTorch weight's own (ci, ky, kx) order through
// the kernel table's Linear (runtime/graph/decoder.cc), so any stored precision works.
//   depthwise_conv3x3_rows_f32  out[y, x, c] = b[c] + Σ_{dy,dx} w[c, 0, dy, dx]·in[y+dy−1, x+dx−1, c]
//                               (zero padding 1, PyTorch's [C, 1, 3, 3] weight as is)
//   im2col3x3_f32               the Linear input of a 3×3 conv (stride 1 or 2, zero padding 1),
//                               optionally through ReLU first (DPT's pre-activated units)
//   im2col3x3x3_f32             the same for a 3×3×3 conv over a [h][w][S][C] volume band
//   resize_bilinear_rows_f32    F.interpolate(mode="bilinear", align_corners=False) to H×W
//   upsample2x2_scatter_f32     a k = s = 2 transposed conv's Linear rows [pixels][2·2·C] → map
//   unpatchify_f32              patch rows [gh·gw][p·p·C] → map [gh·p, gw·p, C]
//   occupancy_axis / resample_occupancy_rows_f32
//                               trilinear sampling of the [Hu][Wu][S][K] logit volume at the
//                               output voxel centres, in metres (docs/model.md §7, "Resample")
//   softplus_f32                PyTorch's F.softplus (β = 1, threshold 20), in place
//   softplus_affine             a·softplus(x) + b, in place (the depth head's output)
#pragma once
#include <cstdint>

#include "runtime/kernels/dispatch.h"

namespace dtrt {
namespace heads {

// Rows [row0, row0 + rows) of a map with H rows of W pixels of C channels. at() is null
// outside the map (zero padding); rows of the map outside the band must not be read.
struct MapRows {
  const float* data;
  int64_t row0, rows, H, W, C;
  const float* at(int64_t y, int64_t x) const {
    if (y < 0 || y >= H || x < 0 || x >= W) return nullptr;
    return data + ((y - row0) * W + x) * C;
  }
};
inline MapRows whole_map(const float* data, int64_t H, int64_t W, int64_t C) { return {data, 0, H, H, W, C}; }

// Output rows [y0, y1) of a depthwise 3×3 conv; out holds (y1 − y0)·W·C floats.
void depthwise_conv3x3_rows_f32(const MapRows& in, const float* w, const float* bias, int64_t y0, int64_t y1,
                                float* out);

// The same on kernel set ks: x86-avx512 has a vector kernel (runtime/kernels/x86/heads_avx512.cc,
// bit-identical to the reference), every other set runs the reference.
void depthwise_conv3x3_rows(const kern::KernelSet& ks, const MapRows& in, const float* w, const float* bias,
                            int64_t y0, int64_t y1, float* out);

// The deblocking's DW3×3 then GELU: depthwise_conv3x3_rows and ks.gelu_f32 over its output,
// bit for bit (x86-avx512 does both in one pass over the band).
void depthwise_conv3x3_gelu_rows(const kern::KernelSet& ks, const MapRows& in, const float* w, const float* bias,
                                 int64_t y0, int64_t y1, float* out);

// col[i][ci·9 + ky·3 + kx] for output pixels p0 … p0 + n − 1 of a map Wo wide (pixel
// p = oy·Wo + ox): in(oy·stride − 1 + ky, ox·stride − 1 + kx), 0 outside the map.
void im2col3x3_f32(const MapRows& in, int stride, int64_t Wo, int64_t p0, int64_t n, bool relu_first, float* col);
// The same on kernel set ks (x86-avx512 has a vector one, bit-identical; others run the reference).
void im2col3x3(const kern::KernelSet& ks, const MapRows& in, int stride, int64_t Wo, int64_t p0, int64_t n,
               bool relu_first, float* col);

// An int8 3×3 conv (stride 1, padding 1) of output rows [oy0, oy1) of `in` without im2col,
// into out [rows][W][N]: exactly im2col3x3 + ks.linear_s8 with the [N][C·9] weights w, their
// deq, wsum and in_scale (relu: Act::kRelu). Only x86-avx512 has it, for maps whose C is a
// multiple of 4 dividing 64 (the view heads' full-resolution output conv); false (nothing
// written) on any other set or shape, or when `bytes` of scratch are too few: then the
// caller runs im2col and the Linear.
bool conv3x3_s8_direct(const kern::KernelSet& ks, const MapRows& in, const int8_t* w, const float* deq,
                       const int32_t* wsum, const float* bias, int64_t N, float in_scale, bool relu, int64_t oy0,
                       int64_t oy1, void* scratch, size_t bytes, float* out);
// The scratch it needs for `out_rows` output rows at once (fewer: it goes in smaller bands),
// 0 where it does not run.
size_t conv3x3_s8_direct_bytes(const kern::KernelSet& ks, int64_t W, int64_t C, int64_t N, int64_t out_rows);

// The volume band holds rows [row0, row0 + rows) of an [H][W][S][C] volume. For output
// voxels v0 … v0 + n − 1, voxel v = (y·W + x)·S + z counted from global row 0:
// col[i][ci·27 + kz·9 + ky·3 + kx] = vol(y + ky − 1, x + kx − 1, z + kz − 1), 0 outside.
void im2col3x3x3_f32(const MapRows& vol_rows, int64_t S, int64_t v0, int64_t n, float* col);

// Output rows [y0, y1) of the bilinear resize of in [h][w][C] to H×W (align_corners=False).
void resize_bilinear_rows_f32(const float* in, int64_t h, int64_t w, int64_t C, int64_t H, int64_t W, int64_t y0,
                              int64_t y1, float* out);
// The same on kernel set ks (x86-avx512 blends with vectors, bit-identical; others run the reference).
void resize_bilinear_rows(const kern::KernelSet& ks, const float* in, int64_t h, int64_t w, int64_t C, int64_t H,
                          int64_t W, int64_t y0, int64_t y1, float* out);

// rows [n_rows·w][2·2·C] (input pixel rows r0 … of a w-wide map, Linear row (a·2 + b)·C + c)
// → out rows 2·r … 2·r + 1 of the 2w-wide output, out[(2r + a − 2·r0)][2j + b][c].
void upsample2x2_scatter_f32(const float* rows, int64_t n_rows, int64_t w, int64_t C, float* out);

void unpatchify_f32(const float* rows, int64_t gh, int64_t gw, int64_t p, int64_t C, float* map);

// One output axis of the occupancy resampling: n voxels from `lo` to `hi` metres, sampled
// from `in` source samples spread over [src_lo, src_hi] metres (sample i at its centre,
// src_lo + (i + 0.5)·(src_hi − src_lo)/in). Per voxel d: the two sources i0[d] ≤ i1[d] and
// the weight l1[d] of i1 (1 − l1 for i0); beyond the outermost source centres the value
// is the edge sample's (clamped). Float64 inside, weights stored as float32.
void occupancy_axis(int64_t n, double lo, double hi, int64_t in, double src_lo, double src_hi, int32_t* i0,
                    int32_t* i1, float* l1);
// The same for voxel d alone.
void occupancy_tap(int64_t n, double lo, double hi, int64_t in, double src_lo, double src_hi, int64_t d, int32_t* i0,
                   int32_t* i1, float* l1);
// Scratch floats for the three axes' tables (X along w, Y along h, Z along the slices).
inline int64_t occupancy_axes_floats(int64_t X, int64_t Y, int64_t Z) { return 3 * (X + Y + Z); }
struct OccAxes {
  const int32_t *x0, *x1, *y0, *y1, *z0, *z1;
  const float *xl, *yl, *zl;
};
OccAxes occupancy_axes_view(const float* scratch, int64_t X, int64_t Y, int64_t Z);

// occ[ix][iy][iz][k] for iy in [iy0, iy1), every ix, iz: the trilinear blend of the logit
// rows `vol` (rows of the [Hu][Wu][S][K] volume; its C is S·K); the rows the band's voxels
// read must be inside it.
void resample_occupancy_rows_f32(const MapRows& vol, int64_t K, const OccAxes& ax, int64_t X, int64_t Y,
                                 int64_t Z, int64_t iy0, int64_t iy1, float* occ);
// The same on kernel set ks (x86-avx512 blends a column of voxels in vectors of classes,
// bit-identical; others run the reference).
void resample_occupancy_rows(const kern::KernelSet& ks, const MapRows& vol, int64_t K, const OccAxes& ax, int64_t X,
                             int64_t Y, int64_t Z, int64_t iy0, int64_t iy1, float* occ);

void softplus_f32(float* x, int64_t n);
// x = a·softplus(x) + b in place, the depth head's last step: softplus_f32, then a product
// and an add per value. x86-avx512 computes softplus with a vector exp and log1p
// (heads_avx512.cc): within 3e-7 of softplus relative (2.3e-7 measured; std::log1p ∘ std::exp
// in float is within an ulp), values below 1e-37 not resolved.
void softplus_affine(const kern::KernelSet& ks, float* x, int64_t n, float a, float b);

}  // namespace heads
}  // namespace dtrt
