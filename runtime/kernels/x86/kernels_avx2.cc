// The AVX2 + FMA kernel table, chosen at run time on x86 CPUs without AVX-512 VNNI/BF16.
// Row kernels (softmax, GELU, LayerNorm) and the deformable attention use the scalar
// references here; their fast versions are AVX-512 only.
#include "runtime/kernels/ref/norm_act.h"
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {

namespace {
void softmax_ref(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  for (int64_t r = 0; r < rows; ++r) {
    float* xr = x + r * ld;
    if (scale != 1.0f)
      for (int64_t i = 0; i < n; ++i) xr[i] *= scale;
    ref::softmax_f32(xr, 1, n);
  }
}
const KernelSet kAvx2 = {
    "x86-avx2",         avx2::linear_f32, avx2::linear_bf16, avx2::linear_s8,    avx2::gemm_nn_f32,
    softmax_ref,        ref::gelu_f32,    ref::layernorm_f32, ref::add_f32,      ref::msda_hm_f32,
};
}  // namespace

const KernelSet* avx2_kernels() { return &kAvx2; }

}  // namespace kern
}  // namespace dtrt
