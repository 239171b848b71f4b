// The aarch64 kernel entry points, one namespace per instruction-set level; the tables the
// dispatcher picks from are kernels_neon.cc, kernels_dotprod.cc, kernels_i8mm.cc and
// kernels_bf16.cc. Signatures are those of kern::KernelSet (runtime/kernels/dispatch.h).
//   neon     Armv8.0 Advanced SIMD, the baseline every aarch64 core has (gemm_neon.cc,
//            msda_neon.cc, norm_act_neon.cc, preprocess_neon.cc; built with the target's
//            default -march)
//   dotprod  + SDOT (gemm_dotprod.cc, -march=armv8.2-a+dotprod)
//   i8mm     + SMMLA (gemm_i8mm.cc, -march=armv8.2-a+dotprod+i8mm)
//   bf16     + BFDOT (gemm_bf16.cc, -march=armv8.2-a+bf16)
#pragma once
#include <cstdint>

#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/ref/norm_act.h"
#include "runtime/kernels/ref/rope.h"

namespace dtrt {
namespace kern {

namespace neon {
void linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, int64_t ldw, const float* bias,
                int64_t N, float* y, int64_t ldy, Act act, void* pack);
void linear_bf16(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias, int64_t N,
                 float* y, int64_t ldy, Act act, void* pack);
void linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w, const float* deq,
               const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy, Act act, int8_t* yq,
               float out_inv_scale, void* pack);
void gemm_nn_f32(const float* a, int64_t M, int64_t K, int64_t lda, const float* b, int64_t ldb, int64_t N, float* c,
                 int64_t ldc);
void msda_hm_f32(const float* value_hm, int64_t n_keys, const ref::MsdaLevels& levels, int64_t heads, int64_t hd,
                 const float* loc, const float* aw, int64_t nq, int64_t P, float* out, bool accumulate);
void preprocess_rows(const PreprocessPlan& plan, const ImageRef& image, float* out, uint32_t v0, uint32_t v1);
// The row kernels (norm_act_neon.cc).
void softmax_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
void gelu_f32(float* x, int64_t n);
void layernorm_f32(const float* x, int64_t rows, int64_t C, const float* gamma, const float* beta, float eps,
                   float* y);
void exp_rows_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
void quantize_rows_s8(const float* x, int64_t rows, int64_t n, int64_t ldx, int8_t* q, int64_t ldq, float* scale);
}  // namespace neon

namespace dotprod {
void linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w, const float* deq,
               const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy, Act act, int8_t* yq,
               float out_inv_scale, void* pack);
}  // namespace dotprod

namespace i8mm {
void linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w, const float* deq,
               const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy, Act act, int8_t* yq,
               float out_inv_scale, void* pack);
}  // namespace i8mm

namespace bf16 {
void linear_bf16(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias, int64_t N,
                 float* y, int64_t ldy, Act act, void* pack);
}  // namespace bf16

// The four arm sets share every entry but their bf16 and int8 Linears (fp32 FMLA, NEON
// deformable attention, preprocessing and row kernels, the composite int8 attention): one table, filled by
// field name, with those two given. Evaluated at compile time (each table is a constant).
constexpr KernelSet arm_set(const char* name, uint32_t needs, decltype(KernelSet::linear_bf16) linear_bf16,
                            decltype(KernelSet::linear_s8) linear_s8) {
  return KernelSet{
      .name = name,
      .needs = needs,
      .packs_s8_weights = false,
      .linear_f32 = neon::linear_f32,
      .linear_bf16 = linear_bf16,
      .linear_s8 = linear_s8,
      .pack_weights_s8 = pack_weights_s8_rows,
      .linear_s8_packed = linear_s8,
      .gemm_nn_f32 = neon::gemm_nn_f32,
      .softmax_f32 = neon::softmax_f32,
      .gelu_f32 = neon::gelu_f32,
      .layernorm_f32 = neon::layernorm_f32,
      .add_f32 = ref::add_f32,
      .layerscale_add_f32 = ref::layerscale_add_f32,
      .rope_rotate_half_f32 = ref::rope_rotate_half_f32,
      .msda_hm_f32 = neon::msda_hm_f32,
      .exp_rows_f32 = neon::exp_rows_f32,
      .exp_probs_rows_f32 = neon::exp_rows_f32,
      .quantize_rows_s8 = neon::quantize_rows_s8,
      .attention_s8 = attention_s8_composite,
      .attention_s8_prequantized = attention_s8_prequantized_composite,
      .preprocess_rows = neon::preprocess_rows,
  };
}

}  // namespace kern
}  // namespace dtrt
