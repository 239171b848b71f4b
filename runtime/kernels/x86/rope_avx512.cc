// DINOv3's RoPE on AVX-512 (ref::rope_rotate_half_f32, runtime/kernels/ref/rope.h): per row and
// head, 16 of the half-head's i at a time, x' = x·cos − x_half·sin and x_half' = x_half·cos +
// x·sin with every product rounded before its add (product(), no FMA): bit-exact with the
// reference (tests/unit/rope_test.cc).
#include "runtime/kernels/x86/avx512_common.h"

#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

void rope_rotate_half_f32(float* x, int64_t rows, int64_t ldx, int64_t heads, int64_t hd, const float* cos_t,
                          const float* sin_t, int64_t ldcs) {
  const int64_t half = hd / 2;
  for (int64_t r = 0; r < rows; ++r) {
    const float* c = cos_t + r * ldcs;
    const float* s = sin_t + r * ldcs;
    for (int64_t h = 0; h < heads; ++h) {
      float* v = x + r * ldx + h * hd;
      for (int64_t i = 0; i < half; i += 16) {
        const __mmask16 k = mask16(half - i);
        const __m512 a = _mm512_maskz_loadu_ps(k, v + i), b = _mm512_maskz_loadu_ps(k, v + i + half);
        const __m512 ci = _mm512_maskz_loadu_ps(k, c + i), si = _mm512_maskz_loadu_ps(k, s + i);
        _mm512_mask_storeu_ps(v + i, k, _mm512_sub_ps(product(a, ci), product(b, si)));
        _mm512_mask_storeu_ps(v + i + half, k, _mm512_add_ps(product(b, ci), product(a, si)));
      }
    }
  }
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
