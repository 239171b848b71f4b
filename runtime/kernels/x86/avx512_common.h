// What every *_avx512.cc kernel file starts with, and the register helpers more than one of
// them uses. Include it only from those files: the Makefile builds a file named *_avx512.cc
// with X86_AVX512_FLAGS, and the check below stops any other from compiling it. The helpers
// are in an unnamed namespace, so no symbol of theirs leaves an object (the per-ISA object
// check allows only a set's own kernels).
#pragma once

// GCC 12 warns inside its own AVX-512 headers (_mm512_undefined_* in masked intrinsics).
// The pragmas stay in force for the rest of the including file, as they did when each file
// wrote them itself.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#include <immintrin.h>

#include <cstdint>

#include "runtime/kernels/erf_rational.h"
#include "runtime/kernels/exp_poly.h"

#if !defined(__AVX512F__) || !defined(__AVX512BW__) || !defined(__AVX512VL__) || !defined(__AVX512VNNI__) || \
    !defined(__AVX512BF16__)
#error "avx512_common.h: the including file must be built with the AVX-512 flags (Makefile X86_AVX512_FLAGS)"
#endif

namespace dtrt {
namespace kern {
namespace avx512 {
namespace {

// In-register 16×16 transpose of 32-bit elements (unpack, then 128-bit lane shuffles):
// used by the fp32 pack and the bf16 tiles (gemm_avx512.cc, gemm_bf16_avx512.cc).
inline void transpose16(__m512* r) {
  __m512 t[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 4; ++i) {
    r[4 * i] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0x44);
    r[4 * i + 1] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0xee);
    r[4 * i + 2] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0x44);
    r[4 * i + 3] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0xee);
  }
  for (int h = 0; h < 2; ++h)
    for (int i = 0; i < 4; ++i) {
      t[8 * h + i] = _mm512_shuffle_f32x4(r[8 * h + i], r[8 * h + 4 + i], 0x88);
      t[8 * h + 4 + i] = _mm512_shuffle_f32x4(r[8 * h + i], r[8 * h + 4 + i], 0xdd);
    }
  for (int i = 0; i < 8; ++i) {
    r[i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0x88);
    r[8 + i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0xdd);
  }
}

// All lanes below `left` (none for left ≤ 0): the tail mask of a 16-lane loop.
inline __mmask16 mask16(int64_t left) {
  return left >= 16 ? static_cast<__mmask16>(0xffff) : static_cast<__mmask16>(left > 0 ? (1u << left) - 1u : 0u);
}

// quantize_s8 on 16 values (runtime/kernels/quant_types.h, bit-exact): NaN → 0 first, clamp
// to ±127, round half to even (vcvtps2dq under the default MXCSR, as std::nearbyint).
inline __m128i quant16v(__m512 v) {
  v = _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(v, v, _CMP_ORD_Q), v);
  v = _mm512_max_ps(_mm512_min_ps(v, _mm512_set1_ps(127.0f)), _mm512_set1_ps(-127.0f));
  return _mm512_cvtepi32_epi8(_mm512_cvtps_epi32(v));
}

// quant16v of the lanes m of x, times inv (0 in the others).
inline __m128i quant16(const float* x, __m512 inv, __mmask16 m) {
  return quant16v(_mm512_mul_ps(_mm512_maskz_loadu_ps(m, x), inv));
}

// Lane r: max |x| over row r's n values (rows r < `rows` ≤ 16, ldx apart; 0 in the lanes
// past `rows`), NaN ignored as ref::quantize_rows_s8 ignores it (max_ps returns its second
// operand when the first is NaN, and the running maximum starts at 0, so no lane is NaN).
// The 16 row vectors are then folded into one by halves (256, 128, 64, 32 bits): max is
// exact and the lanes hold no NaN, so the order of the folds cannot change a result.
inline __m512 row_abs_max16(const float* x, int64_t rows, int64_t n, int64_t ldx) {
  const __m512 abs_mask = _mm512_castsi512_ps(_mm512_set1_epi32(0x7fffffff));
  __m512 v[16];
#pragma GCC unroll 16
  for (int r = 0; r < 16; ++r) {
    v[r] = _mm512_setzero_ps();
    if (r >= rows) continue;
    const float* xr = x + r * ldx;
    for (int64_t i = 0; i < n; i += 16)
      v[r] = _mm512_max_ps(_mm512_and_ps(_mm512_maskz_loadu_ps(mask16(n - i), xr + i), abs_mask), v[r]);
  }
  __m512 h[8];  // h[i]: rows 2i, 2i + 1 in lanes 0–7, 8–15
  for (int i = 0; i < 8; ++i)
    h[i] = _mm512_max_ps(_mm512_shuffle_f32x4(v[2 * i], v[2 * i + 1], 0x44),
                         _mm512_shuffle_f32x4(v[2 * i], v[2 * i + 1], 0xee));
  __m512 q[4];  // q[i]: rows 4i .. 4i + 3, one per 128-bit block
  for (int i = 0; i < 4; ++i)
    q[i] = _mm512_max_ps(_mm512_shuffle_f32x4(h[2 * i], h[2 * i + 1], 0x88),
                         _mm512_shuffle_f32x4(h[2 * i], h[2 * i + 1], 0xdd));
  __m512 e[2];  // e[i], block b: row 8i + b in lanes 0–1, row 8i + 4 + b in lanes 2–3
  for (int i = 0; i < 2; ++i) {
    const __m512d a = _mm512_castps_pd(q[2 * i]), b = _mm512_castps_pd(q[2 * i + 1]);
    e[i] = _mm512_max_ps(_mm512_castpd_ps(_mm512_unpacklo_pd(a, b)), _mm512_castpd_ps(_mm512_unpackhi_pd(a, b)));
  }
  // Block b: rows b, 4 + b, 8 + b, 12 + b, i.e. lane 4b + j holds row 4j + b.
  const __m512 f = _mm512_max_ps(_mm512_shuffle_ps(e[0], e[1], _MM_SHUFFLE(2, 0, 2, 0)),
                                 _mm512_shuffle_ps(e[0], e[1], _MM_SHUFFLE(3, 1, 3, 1)));
  const __m512i row_lane = _mm512_setr_epi32(0, 4, 8, 12, 1, 5, 9, 13, 2, 6, 10, 14, 3, 7, 11, 15);
  return _mm512_permutexvar_ps(row_lane, f);
}

// The symmetric int8 scales of 16 maxima mx (rows or channels, NaN already ignored): s =
// mx / 127, and 1 / s as the quantiser multiplies by it, 0 where mx is 0 (all zeros or NaN),
// division by division as ref::quantize_rows_s8 and ref::quantize_value_channels_s8 round.
// The int8 row quantiser and the fused head's key and value packs share it.
struct S8Scales {
  __m512 scale, inv;
};
inline S8Scales s8_scales(__m512 mx) {
  const __m512 s = _mm512_div_ps(mx, _mm512_set1_ps(127.0f));
  return {s, _mm512_maskz_div_ps(_mm512_cmp_ps_mask(mx, _mm512_setzero_ps(), _CMP_GT_OQ), _mm512_set1_ps(1.0f), s)};
}

// Rows of x as the u8 operand of vpdpbusd, [mb][K4] (q + 128, q = quantize_s8(x·inv_scale)); the
// K4 − K padding bytes are 128 (q = 0). The int8 Linear and the fused int8 attention share it.
inline void pack_rows_s8(const float* x, int64_t mb, int64_t K, int64_t K4, int64_t ldx, float inv_scale,
                         uint8_t* pk) {
  const __m512 inv = _mm512_set1_ps(inv_scale);
  const __m128i bias128 = _mm_set1_epi8(static_cast<char>(0x80));
  for (int64_t m = 0; m < mb; ++m) {
    const float* xr = x + m * ldx;
    uint8_t* dst = pk + m * K4;
    int64_t k = 0;
    for (; k + 16 <= K; k += 16)  // whole vectors: no masks
      _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + k),
                       _mm_xor_si128(quant16v(_mm512_mul_ps(_mm512_loadu_ps(xr + k), inv)), bias128));
    for (; k < K4; k += 16)  // the tail; k < K4 implies k < K: every store has a real value
      _mm_mask_storeu_epi8(dst + k, mask16(K4 - k), _mm_xor_si128(quant16(xr + k, inv, mask16(K - k)), bias128));
  }
}

// w·s rounded as its own operation: the barrier keeps GCC from contracting it into an FMA
// with the add that follows (the references are built without FMA). The heads' depthwise
// conv and resize, the LayerScale residual and RoPE use it to stay bit-exact.
inline __m512 product(__m512 w, __m512 s) {
  __m512 p = _mm512_mul_ps(w, s);
  __asm__("" : "+v"(p));
  return p;
}

// exp(x) (runtime/kernels/exp_poly.h), 2^n by scalef. The row kernels (norm_act_avx512.cc) and
// the fused int8 attention share it, so the two int8 attentions round their exponentials alike.
inline __m512 exp_ps(__m512 x) {
  namespace e = exp_poly;
  x = _mm512_min_ps(_mm512_max_ps(x, _mm512_set1_ps(-e::kClamp)), _mm512_set1_ps(e::kClamp));
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(e::kLog2e)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(e::kLn2Hi), x);
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(e::kLn2Lo), r);
  __m512 p = _mm512_set1_ps(e::kP[0]);
  for (int i = 1; i < 6; ++i) p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(e::kP[i]));
  p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), _mm512_add_ps(r, _mm512_set1_ps(1.0f)));
  return _mm512_scalef_ps(p, n);
}

// erf(x) = z·P(z²)/Q(z²), z = x clamped to ±kZMax, the result clamped to [−1, 1]
// (runtime/kernels/erf_rational.h: within 3.2e-7 of erf). Odd by construction. NaN gives
// NaN: min/max return their second operand when either is NaN, so x and r go second.
inline __m512 erf_ps(__m512 x) {
  namespace e = erf_rational;
  const __m512 z = _mm512_max_ps(_mm512_set1_ps(-e::kZMax), _mm512_min_ps(_mm512_set1_ps(e::kZMax), x));
  const __m512 u = _mm512_mul_ps(z, z);
  __m512 p = _mm512_set1_ps(e::kP[5]), q = _mm512_set1_ps(e::kQ[5]);
  for (int k = 4; k >= 0; --k) {
    p = _mm512_fmadd_ps(p, u, _mm512_set1_ps(e::kP[k]));
    q = _mm512_fmadd_ps(q, u, _mm512_set1_ps(e::kQ[k]));
  }
  const __m512 r = _mm512_div_ps(_mm512_mul_ps(z, p), q);
  return _mm512_max_ps(_mm512_set1_ps(-1.0f), _mm512_min_ps(_mm512_set1_ps(1.0f), r));
}

// Exact GELU, 0.5·v·(1 + erf(v/√2)): gelu_f32 (norm_act_avx512.cc) and the heads' depthwise
// conv with its GELU (heads_avx512.cc) share it, so the fused conv gives gelu_f32's bits.
inline __m512 gelu_ps(__m512 v) {
  const __m512 e = erf_ps(_mm512_mul_ps(v, _mm512_set1_ps(0.70710678118654752f)));
  return _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(0.5f), v), _mm512_add_ps(e, _mm512_set1_ps(1.0f)));
}

// exp(d) for d ≤ 0 as the int8 attentions' probabilities need it (exp_poly.h, exp2_probs):
// 11 operations against exp_ps's 15, and e(0) = 1 exactly. NaN and −∞ give 2^-126.
inline __m512 exp_probability_ps(__m512 d) {
  namespace e = exp2_probs;
  const __m512 t = _mm512_max_ps(_mm512_mul_ps(d, _mm512_set1_ps(e::kLog2e)), _mm512_set1_ps(e::kFloor));
  const __m512 n = _mm512_roundscale_ps(t, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m512 f = _mm512_sub_ps(t, n);
  __m512 p = _mm512_set1_ps(e::kP[0]);
  for (int i = 1; i < 5; ++i) p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(e::kP[i]));
  return _mm512_scalef_ps(_mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f)), n);
}

}  // namespace
}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
