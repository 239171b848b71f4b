// AVX-512 row kernels: softmax and row exponentials (vector exp), exact-GELU (vector erf, a
// rational function: runtime/kernels/erf_rational.h), LayerNorm, add, the LayerScale residual.
// References: runtime/kernels/ref/norm_act.h. Float paths; tolerances in
// tests/unit/gemm_simd_test.cc (exp rows: 3e-7 relative, GELU: 4e-7·(1 + |x|), LayerNorm 2e-5).
#include "runtime/kernels/x86/avx512_common.h"

#include <cmath>

#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

namespace {
// Rows of n ∈ {2, 4, 8} end to end (ld = n), 16 / n of them per vector: each row's maximum
// and sum by butterflies inside its lanes. The sum adds in _mm512_reduce_add_ps's order
// (halves, pairs, neighbours), so every row gets the bits the loop in softmax_f32 gives it.
// (That loop spent 38 ns on each row of 4, the deformable attentions' case; this, 1.3 ns.)
// Returns how many rows it did.
int64_t softmax_packed_rows(float* x, int64_t rows, int64_t n, __m512 sc) {
  const int64_t per = 16 / n, vecs = rows / per;
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i first = _mm512_and_si512(lane, _mm512_set1_epi32(static_cast<int32_t>(~(n - 1))));  // its row's lane 0
  for (int64_t v = 0; v < vecs; ++v) {
    float* p = x + 16 * v;
    const __m512 xv = _mm512_loadu_ps(p);
    __m512 m = _mm512_mul_ps(xv, sc);
    if (n >= 8) m = _mm512_max_ps(m, _mm512_shuffle_f32x4(m, m, _MM_SHUFFLE(2, 3, 0, 1)));
    if (n >= 4) m = _mm512_max_ps(m, _mm512_permute_ps(m, 0x4E));
    m = _mm512_permutexvar_ps(first, _mm512_max_ps(m, _mm512_permute_ps(m, 0xB1)));  // one value per row
    const __m512 e = exp_ps(_mm512_fmsub_ps(xv, sc, m));
    __m512 sum = e;
    if (n >= 8) sum = _mm512_add_ps(sum, _mm512_shuffle_f32x4(sum, sum, _MM_SHUFFLE(2, 3, 0, 1)));
    if (n >= 4) sum = _mm512_add_ps(sum, _mm512_permute_ps(sum, 0x4E));
    sum = _mm512_add_ps(sum, _mm512_permute_ps(sum, 0xB1));
    _mm512_storeu_ps(p, _mm512_mul_ps(e, _mm512_div_ps(_mm512_set1_ps(1.0f), sum)));
  }
  return vecs * per;
}
}  // namespace

void softmax_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  const __m512 sc = _mm512_set1_ps(scale);
  if (ld == n && (n == 2 || n == 4 || n == 8)) {
    const int64_t done = softmax_packed_rows(x, rows, n, sc);
    x += done * ld, rows -= done;
  }
  for (int64_t r = 0; r < rows; ++r) {
    float* xr = x + r * ld;
    // The maximum of x·scale over the row's lanes only (a padding lane would be −inf·scale,
    // +inf for a negative scale); for scale > 0 it equals max(x)·scale (rounding is monotonic).
    __m512 mx = _mm512_set1_ps(-INFINITY);
    for (int64_t i = 0; i < n; i += 16) {
      const __mmask16 k = mask16(n - i);
      mx = _mm512_mask_max_ps(mx, k, mx, _mm512_mul_ps(_mm512_maskz_loadu_ps(k, xr + i), sc));
    }
    const float m = _mm512_reduce_max_ps(mx);
    const __m512 vm = _mm512_set1_ps(m);
    __m512 sum = _mm512_setzero_ps();
    for (int64_t i = 0; i < n; i += 16) {
      const __mmask16 k = mask16(n - i);
      const __m512 e = exp_ps(_mm512_fmsub_ps(_mm512_maskz_loadu_ps(k, xr + i), sc, vm));
      sum = _mm512_add_ps(sum, _mm512_maskz_mov_ps(k, e));
      _mm512_mask_storeu_ps(xr + i, k, e);
    }
    const __m512 inv = _mm512_set1_ps(1.0f / _mm512_reduce_add_ps(sum));
    for (int64_t i = 0; i < n; i += 16) {
      const __mmask16 k = mask16(n - i);
      _mm512_mask_storeu_ps(xr + i, k, _mm512_mul_ps(_mm512_maskz_loadu_ps(k, xr + i), inv));
    }
  }
}

namespace {

// exp(x·scale − max) by Exp: the product rounded first, as the reference, so the row maximum
// gives exp(0) = 1 exactly (the int8 attention quantises these to 127).
template <__m512 (*Exp)(__m512)>
void exp_rows(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  const __m512 sc = _mm512_set1_ps(scale);
  for (int64_t r = 0; r < rows; ++r) {
    float* xr = x + r * ld;
    if (n <= 0) continue;
    __m512 mx = _mm512_set1_ps(-INFINITY);  // over the row's lanes only, as in softmax_f32
    for (int64_t i = 0; i < n; i += 16) {
      const __mmask16 k = mask16(n - i);
      mx = _mm512_mask_max_ps(mx, k, mx, _mm512_mul_ps(_mm512_maskz_loadu_ps(k, xr + i), sc));
    }
    const __m512 vm = _mm512_set1_ps(_mm512_reduce_max_ps(mx));
    for (int64_t i = 0; i < n; i += 16) {
      const __mmask16 k = mask16(n - i);
      // product(): without the barrier GCC contracted x·scale − max into one vfmsub (one
      // rounding less than the reference), so the row maximum did not give exp(0) = 1 exactly
      // and a rare probability of the int8 attentions differed from the fused heads'.
      _mm512_mask_storeu_ps(xr + i, k, Exp(_mm512_sub_ps(product(_mm512_maskz_loadu_ps(k, xr + i), sc), vm)));
    }
  }
}

}  // namespace

void exp_rows_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  exp_rows<exp_ps>(x, rows, n, ld, scale);
}

// The int8 attentions' (KernelSet::exp_probs_rows_f32): the fused heads of
// attention_s8_avx512.cc take the same exponential of the same differences.
void exp_probs_rows_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  exp_rows<exp_probability_ps>(x, rows, n, ld, scale);
}

void gelu_f32(float* x, int64_t n) {
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 k = mask16(n - i);
    _mm512_mask_storeu_ps(x + i, k, gelu_ps(_mm512_maskz_loadu_ps(k, x + i)));
  }
}

void layernorm_f32(const float* x, int64_t rows, int64_t C, const float* gamma, const float* beta, float eps, float* y) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * C;
    float* yr = y + r * C;
    __m512 s = _mm512_setzero_ps();
    for (int64_t c = 0; c < C; c += 16) s = _mm512_add_ps(s, _mm512_maskz_loadu_ps(mask16(C - c), xr + c));
    const float mean = _mm512_reduce_add_ps(s) / static_cast<float>(C);
    const __m512 vm = _mm512_set1_ps(mean);
    __m512 v = _mm512_setzero_ps();
    for (int64_t c = 0; c < C; c += 16) {
      const __mmask16 k = mask16(C - c);
      const __m512 d = _mm512_maskz_sub_ps(k, _mm512_maskz_loadu_ps(k, xr + c), vm);
      v = _mm512_fmadd_ps(d, d, v);
    }
    const float inv = 1.0f / std::sqrt(_mm512_reduce_add_ps(v) / static_cast<float>(C) + eps);
    const __m512 vi = _mm512_set1_ps(inv);
    for (int64_t c = 0; c < C; c += 16) {
      const __mmask16 k = mask16(C - c);
      const __m512 d = _mm512_mul_ps(_mm512_sub_ps(_mm512_maskz_loadu_ps(k, xr + c), vm), vi);
      _mm512_mask_storeu_ps(yr + c, k, _mm512_fmadd_ps(d, _mm512_maskz_loadu_ps(k, gamma + c), _mm512_maskz_loadu_ps(k, beta + c)));
    }
  }
}

void add_f32(const float* a, const float* b, float* y, int64_t n) {
  for (int64_t i = 0; i < n; i += 16) {
    const __mmask16 k = mask16(n - i);
    _mm512_mask_storeu_ps(y + i, k, _mm512_add_ps(_mm512_maskz_loadu_ps(k, a + i), _mm512_maskz_loadu_ps(k, b + i)));
  }
}

// Bit-exact with the reference: γ·t rounded before the add (product(), no FMA).
void layerscale_add_f32(const float* x, const float* t, const float* gamma, int64_t rows, int64_t C, float* y) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < C; c += 16) {
      const __mmask16 k = mask16(C - c);
      const __m512 gt = product(_mm512_maskz_loadu_ps(k, gamma + c), _mm512_maskz_loadu_ps(k, t + r * C + c));
      _mm512_mask_storeu_ps(y + r * C + c, k, _mm512_add_ps(_mm512_maskz_loadu_ps(k, x + r * C + c), gt));
    }
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
