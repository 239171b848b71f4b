// The AVX2 + FMA kernel table, chosen at run time on x86 CPUs without AVX-512 VNNI/BF16.
// Row kernels (softmax, GELU, LayerNorm, exp, row quantisation) and the deformable
// attention are the scalar references here; their fast versions are AVX-512 only.
#include "runtime/kernels/cpu_features.h"
#include "runtime/kernels/ref/norm_act.h"
#include "runtime/kernels/ref/preprocess.h"
#include "runtime/kernels/ref/rope.h"
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {

namespace {
const KernelSet kAvx2 = {
    .name = "x86-avx2",
    .needs = kCpuAvx2,
    .packs_s8_weights = false,
    .linear_f32 = avx2::linear_f32,
    .linear_bf16 = avx2::linear_bf16,
    .linear_s8 = avx2::linear_s8,
    .pack_weights_s8 = pack_weights_s8_rows,
    .linear_s8_packed = avx2::linear_s8,
    .gemm_nn_f32 = avx2::gemm_nn_f32,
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
    .preprocess_rows = avx2::preprocess_rows,
};
}  // namespace

const KernelSet* avx2_kernels() { return &kAvx2; }

}  // namespace kern
}  // namespace dtrt
