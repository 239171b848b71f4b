// The scalar kernel table: the references of runtime/kernels/ref/, the oracle every fast
// set is tested against, and what runs where no fast set does. The adapters below only
// bridge signatures (the pack scratch and the int8 row sums are fast-path helpers the
// references do not need).
#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/msda.h"
#include "runtime/kernels/ref/norm_act.h"
#include "runtime/kernels/ref/preprocess.h"
#include "runtime/kernels/ref/rope.h"

namespace dtrt {
namespace kern {

namespace {

void linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, int64_t ldw, const float* bias,
                int64_t N, float* y, int64_t ldy, Act act, void*) {
  ref::linear_act_ld_f32(x, M, K, ldx, w, ldw, bias, N, y, ldy, act);
}
void linear_bf16(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias, int64_t N,
                 float* y, int64_t ldy, Act act, void*) {
  ref::linear_bf16(x, M, K, ldx, w, bias, N, y, ldy, act);
}
void linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w, const float* deq,
               const int32_t*, const float* bias, int64_t N, float* y, int64_t ldy, Act act, int8_t* yq,
               float out_inv_scale, void*) {
  ref::linear_s8(x, M, K, ldx, in_scale, w, deq, bias, N, y, ldy, act, yq, out_inv_scale);
}

const KernelSet kScalar = {
    .name = "scalar",
    .needs = 0,
    .packs_s8_weights = false,
    .linear_f32 = linear_f32,
    .linear_bf16 = linear_bf16,
    .linear_s8 = linear_s8,
    .pack_weights_s8 = pack_weights_s8_rows,
    .linear_s8_packed = linear_s8,
    .gemm_nn_f32 = ref::gemm_nn_f32,
    .softmax_f32 = ref::softmax_rows_f32,
    .gelu_f32 = ref::gelu_f32,
    .layernorm_f32 = ref::layernorm_f32,
    .add_f32 = ref::add_f32,
    .layerscale_add_f32 = ref::layerscale_add_f32,
    .rope_rotate_half_f32 = ref::rope_rotate_half_f32,
    .msda_hm_f32 = ref::msda_hm_f32,
    .exp_rows_f32 = ref::exp_rows_f32,
    .exp_probs_rows_f32 = ref::exp_rows_f32,
    .quantize_rows_s8 = ref::quantize_rows_s8,
    .attention_s8 = attention_s8_composite,
    .attention_s8_prequantized = attention_s8_prequantized_composite,
    .preprocess_rows = ref::preprocess_rows,
};

}  // namespace

const KernelSet* scalar_kernels() { return &kScalar; }

}  // namespace kern
}  // namespace dtrt
