// The AVX-512 kernel table (F/BW/VL/DQ + VNNI + BF16), chosen at run time when the CPU
// has all of them (runtime/kernels/cpu_features.h). Preprocessing is the AVX2 kernel
// (a 32-bit gather per tap; 512-bit gathers gain nothing there).
#include "runtime/kernels/cpu_features.h"
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {

namespace {
const KernelSet kAvx512 = {
    .name = "x86-avx512",
    .needs = kCpuAvx2 | kCpuAvx512 | kCpuAvx512Vnni | kCpuAvx512Bf16,
    .packs_s8_weights = true,
    .linear_f32 = avx512::linear_f32,
    .linear_bf16 = avx512::linear_bf16,
    .linear_s8 = avx512::linear_s8,
    .pack_weights_s8 = avx512::pack_weights_s8,
    .linear_s8_packed = avx512::linear_s8_packed,
    .gemm_nn_f32 = avx512::gemm_nn_f32,
    .softmax_f32 = avx512::softmax_f32,
    .gelu_f32 = avx512::gelu_f32,
    .layernorm_f32 = avx512::layernorm_f32,
    .add_f32 = avx512::add_f32,
    .layerscale_add_f32 = avx512::layerscale_add_f32,
    .rope_rotate_half_f32 = avx512::rope_rotate_half_f32,
    .msda_hm_f32 = avx512::msda_hm_f32,
    .exp_rows_f32 = avx512::exp_rows_f32,
    .exp_probs_rows_f32 = avx512::exp_probs_rows_f32,
    .quantize_rows_s8 = avx512::quantize_rows_s8,
    .attention_s8 = avx512::attention_s8,
    .attention_s8_prequantized = avx512::attention_s8_prequantized,
    .preprocess_rows = avx2::preprocess_rows,
};
}  // namespace

const KernelSet* avx512_kernels() { return &kAvx512; }

}  // namespace kern
}  // namespace dtrt
