// The AVX-512 kernel table (F/BW/VL/DQ + VNNI + BF16), chosen at run time by
// select_kernels when cpuid reports all of them (runtime/kernels/dispatch.cc).
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {

namespace {
const KernelSet kAvx512 = {
    "x86-avx512",        avx512::linear_f32,    avx512::linear_bf16, avx512::linear_s8,
    avx512::gemm_nn_f32, avx512::softmax_f32,   avx512::gelu_f32,    avx512::layernorm_f32,
    avx512::add_f32,     avx512::msda_hm_f32,   avx512::exp_rows_f32, avx512::quantize_rows_s8,
};
}  // namespace

const KernelSet* avx512_kernels() { return &kAvx512; }

}  // namespace kern
}  // namespace dtrt
