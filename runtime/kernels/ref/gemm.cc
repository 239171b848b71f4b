#include "runtime/kernels/ref/gemm.h"

namespace dtrt {
namespace ref {

float dot_f32(const float* a, const float* b, int64_t n) {
  float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int64_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int l = 0; l < 8; ++l) acc[l] += a[i + l] * b[i + l];
  for (; i < n; ++i) acc[0] += a[i] * b[i];
  return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}

// The hot loop of the fp32 path: every Linear and 1×1 conv comes through here.
void linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, const float* bias,
                int64_t N, float* y, int64_t ldy) {
  for (int64_t m = 0; m < M; ++m) {
    const float* xr = x + m * ldx;
    float* yr = y + m * ldy;
    for (int64_t n = 0; n < N; ++n) yr[n] = (bias ? bias[n] : 0.0f) + dot_f32(xr, w + n * K, K);
  }
}

void gemm_f32(const float* a, const float* b, const float* bias, int64_t M, int64_t K, int64_t N, float* c) {
  for (int64_t m = 0; m < M; ++m) {
    float* cr = c + m * N;
    for (int64_t n = 0; n < N; ++n) cr[n] = bias ? bias[n] : 0.0f;
    for (int64_t k = 0; k < K; ++k) {
      const float av = a[m * K + k];
      const float* br = b + k * N;
      for (int64_t n = 0; n < N; ++n) cr[n] += av * br[n];
    }
  }
}

}  // namespace ref
}  // namespace dtrt
