// Reference GEMM kernels (fp32, scalar). These are the oracle for every fast GEMM path.
//   linear_f32: y[M,N] = x[M,K] · w[N,K]ᵀ + bias[N]   (PyTorch Linear layout; the hot loop)
//   gemm_f32:   c[M,N] = a[M,K] · b[K,N] + bias[N]    (plain matrix product, for dt-op)
// Row strides (ld*) are in elements, so views into wider buffers work. bias may be null.
#pragma once
#include <cstdint>

namespace dtrt {
namespace ref {

void linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, const float* bias,
                int64_t N, float* y, int64_t ldy);

void gemm_f32(const float* a, const float* b, const float* bias, int64_t M, int64_t K, int64_t N, float* c);

// Dot product with 8 independent partial sums: the compiler may vectorise it without
// -ffast-math, and the result is the same on every ISA for a given K.
float dot_f32(const float* a, const float* b, int64_t n);

}  // namespace ref
}  // namespace dtrt
