// The x86 kernel entry points, one namespace per instruction set; the tables that the
// dispatcher picks from are in kernels_avx2.cc and kernels_avx512.cc. Signatures are those
// of kern::KernelSet (runtime/kernels/dispatch.h). Defined in gemm_*.cc, norm_act_avx512.cc,
// msda_avx512.cc, heads_avx512.cc and preprocess_avx2.cc.
#pragma once
#include <cstdint>

#include "runtime/kernels/dispatch.h"

namespace dtrt {
namespace kern {

#define DTRT_X86_KERNELS                                                                                           \
  void linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, int64_t ldw,                 \
                  const float* bias, int64_t N, float* y, int64_t ldy, Act act, void* pack);                        \
  void linear_bf16(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias,       \
                   int64_t N, float* y, int64_t ldy, Act act, void* pack);                                          \
  void linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w,              \
                 const float* deq, const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy,        \
                 Act act, int8_t* yq, float out_inv_scale, void* pack);                                             \
  void gemm_nn_f32(const float* a, int64_t M, int64_t K, int64_t lda, const float* b, int64_t ldb, int64_t N,     \
                   float* c, int64_t ldc);                                                                          \
  void softmax_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale);                                    \
  void gelu_f32(float* x, int64_t n);                                                                              \
  void layernorm_f32(const float* x, int64_t rows, int64_t C, const float* gamma, const float* beta, float eps,   \
                     float* y);                                                                                     \
  void add_f32(const float* a, const float* b, float* y, int64_t n);                                               \
  void msda_hm_f32(const float* value_hm, int64_t n_keys, const ref::MsdaLevels& levels, int64_t heads,           \
                   int64_t hd, const float* loc, const float* aw, int64_t nq, int64_t P, float* out,                \
                   bool accumulate);

namespace avx512 {
DTRT_X86_KERNELS
void exp_rows_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
void exp_probs_rows_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
void quantize_rows_s8(const float* x, int64_t rows, int64_t n, int64_t ldx, int8_t* q, int64_t ldq, float* scale);
// The int8 Linear over weights packed ahead into its VNNI column layout (gemm_s8_avx512.cc).
void pack_weights_s8(const int8_t* w, int64_t K, int64_t N, int64_t n0, int64_t n1, int8_t* packed);
void linear_s8_packed(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* packed,
                      const float* deq, const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy,
                      Act act, int8_t* yq, float out_inv_scale, void* pack);
void layerscale_add_f32(const float* x, const float* t, const float* gamma, int64_t rows, int64_t C, float* y);
void rope_rotate_half_f32(float* x, int64_t rows, int64_t ldx, int64_t heads, int64_t hd, const float* cos_t,
                          const float* sin_t, int64_t ldcs);
// The fused int8 attention head over operands quantised beforehand (attention_s8_avx512.cc;
// KernelSet::attention_s8_prequantized).
void attention_s8_prequantized(const KernelSet& ks, const float* q, int64_t ldq, int64_t nq, const int8_t* kq,
                               const float* sk, const int32_t* ksum, const int8_t* vt, const float* sv,
                               const int32_t* vsum, int64_t n, int64_t hd, float scale, bool prepare, void* scratch,
                               float* out, int64_t ldo);
// ref::quantize_value_channels_s8 into Vᵀ [hd][nk] (attention_s8_avx512.cc; not a KernelSet
// entry: runtime/graph/decoder_attention.cc picks it on this set).
void quantize_value_channels_t_s8(const float* v, int64_t ldv, int64_t nk, int64_t hd, int8_t* vt, float* sv);
// ref::ca_locations, the cross-attention's sampling locations (msda_avx512.cc; not a
// KernelSet entry: kern::ca_locations in dispatch.h picks it on this set).
void ca_locations_f32(const float* ref_pts, int64_t Z, const float* off, int64_t H, int64_t L, int64_t P,
                      const float* inv_wh, float* loc);
// The fused int8 attention head (attention_s8_avx512.cc; ref::attention_head_s8's semantics).
void attention_s8(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                  int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                  int64_t ldo);
// The heads' depthwise 3×3 conv (heads_avx512.cc; not a KernelSet entry: only this set has a
// fast one, runtime/graph/heads.cc picks it). Rows [row0, …) of an [H][W][C] map at `in`.
void depthwise3x3_rows_f32(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, const float* w,
                           const float* bias, int64_t y0, int64_t y1, float* out);
// The same with GELU (gelu_f32's) applied to each output: the deblocking's DW3×3 → GELU.
void depthwise3x3_gelu_rows_f32(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, const float* w,
                                const float* bias, int64_t y0, int64_t y1, float* out);
// x = a·softplus(x) + b in place (heads::softplus_affine's fast path; PyTorch's softplus, β 1,
// threshold 20, to within the tolerance of heads_test.cc): the depth head's last step.
void softplus_affine_f32(float* x, int64_t n, float a, float b);
// The heads' 3×3 im2col (heads::im2col3x3_f32's definition; the same [H][W][C] band layout).
void im2col3x3_f32(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, int stride, int64_t Wo,
                   int64_t p0, int64_t n, bool relu_first, float* col);
// One output row chunk of the heads' bilinear resize (heads::resize_bilinear_rows computes the
// taps): out[i][c] = ((w00·r0[x0] + w01·r0[x1]) + w10·r1[x0]) + w11·r1[x1], each product
// rounded (no FMA), as the reference; r0, r1 the two source rows, pixels of C floats.
void bilinear_blend_row_f32(const float* r0, const float* r1, int64_t C, const int64_t* x0, const int64_t* x1,
                            const float* w00, const float* w01, const float* w10, const float* w11, int64_t n,
                            float* out);
// An int8 3×3 conv, stride 1, padding 1, of output rows [oy0, oy1) of a band (rows [row0, …)
// of an [H][W][C] map; C a multiple of 4 that divides 64) into out [rows][W][N]: exactly
// im2col (heads::im2col3x3_f32) followed by linear_s8 with the [N][C·9] weights w, deq,
// wsum and in_scale of an int8 Linear (heads_avx512.cc). False, with nothing written, when
// C does not fit or `bytes` of scratch cannot hold conv3x3_s8_scratch_bytes(W, C, N, 1)
// (which is 0 for a C it does not take).
size_t conv3x3_s8_scratch_bytes(int64_t W, int64_t C, int64_t N, int64_t out_rows);
bool conv3x3_s8_rows(const float* in, int64_t row0, int64_t H, int64_t W, int64_t C, const int8_t* w,
                     const float* deq, const int32_t* wsum, const float* bias, int64_t N, float in_scale, bool relu,
                     int64_t oy0, int64_t oy1, void* scratch, size_t bytes, float* out);
// The Z voxels of one (x, y) column of the occupancy resampling (heads::resample_occupancy_rows
// finds the corners): out[iz][k] = Σ over the (y, x) corners i and z corners c, in that
// order, of (wxy[i]·(c ? zl : 1 − zl)[iz])·cell[i][z_c[iz]·K + k], each product rounded and
// added to a sum starting at 0, as the reference.
void trilinear_column_f32(const float* const cell[4], const float wxy[4], const int32_t* z0, const int32_t* z1,
                          const float* zl, int64_t Z, int64_t K, float* out);
// The bf16 Linear has two tiles (gemm_bf16_avx512.cc): native vdpbf16ps, and bf16 widened
// into the fp32 FMA tile (gemm_avx512.cc). linear_bf16 runs bf16_tile(): chosen once by a
// measured issue rate (kAuto: not chosen yet, measure on the next call), or forced.
enum class Bf16Tile : int { kAuto = 0, kDot = 1, kWiden = 2 };
void linear_bf16_dot(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias,
                     int64_t N, float* y, int64_t ldy, Act act, void* pack);
void linear_bf16_widen(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias,
                       int64_t N, float* y, int64_t ldy, Act act, void* pack);
Bf16Tile bf16_tile();
void set_bf16_tile(Bf16Tile t);
}
namespace avx2 {
DTRT_X86_KERNELS
void preprocess_rows(const PreprocessPlan& plan, const ImageRef& image, float* out, uint32_t v0, uint32_t v1);
}
#undef DTRT_X86_KERNELS

}  // namespace kern
}  // namespace dtrt
