// NEON row kernels (Armv8.0, every aarch64 core): softmax and row exponentials (vector exp),
// exact-GELU (vector erf), LayerNorm and per-row int8 quantisation. Until these, the arm
// sets ran the scalar references here, and a scalar std::exp / std::erf per element was
// most of an int8 ViT's attention and MLP on an ECU core.
// References: runtime/kernels/ref/norm_act.h and ref/gemm.h. The same polynomials as the
// AVX-512 kernels (norm_act_avx512.cc), so the tolerances of tests/unit/gemm_simd_test.cc
// hold for both: exp 3e-7 relative, erf 4e-7·(1 + |x|), LayerNorm 2e-5; the quantiser is
// bit-exact. Tails (n not a multiple of 4) go through a 4-float buffer, the same vector code.
#include <arm_neon.h>

#include <cmath>
#include <cstring>

#include "runtime/kernels/arm/kernels_arm.h"
#include "runtime/kernels/exp_poly.h"

namespace dtrt {
namespace kern {
namespace neon {

namespace {

// The product rounded to float before it is used: GCC contracts a vmulq_f32 feeding a
// vsubq_f32 into one FMLS (-ffp-contract=fast is its default), which would leave the row
// maximum's x·scale − max at the product's rounding error instead of 0 (exp ≠ 1).
inline float32x4_t rounded_product(float32x4_t a, float32x4_t b) {
  float32x4_t p = vmulq_f32(a, b);
  asm("" : "+w"(p));
  return p;
}

// exp(x) (runtime/kernels/exp_poly.h), then ·2^n through the exponent bits: n ∈ [−127, 127]
// after the clamp; n = −127 (x near −88, a result below FLT_MIN) gives 0 instead of a denormal.
inline float32x4_t exp_ps(float32x4_t x) {
  namespace e = exp_poly;
  x = vminq_f32(vmaxq_f32(x, vdupq_n_f32(-e::kClamp)), vdupq_n_f32(e::kClamp));
  const float32x4_t n = vrndnq_f32(vmulq_f32(x, vdupq_n_f32(e::kLog2e)));
  float32x4_t r = vfmsq_f32(x, n, vdupq_n_f32(e::kLn2Hi));
  r = vfmsq_f32(r, n, vdupq_n_f32(e::kLn2Lo));
  float32x4_t p = vdupq_n_f32(e::kP[0]);
  for (int i = 1; i < 6; ++i) p = vfmaq_f32(vdupq_n_f32(e::kP[i]), p, r);
  p = vfmaq_f32(vaddq_f32(r, vdupq_n_f32(1.0f)), p, vmulq_f32(r, r));
  const int32x4_t ex = vaddq_s32(vcvtq_s32_f32(n), vdupq_n_s32(127));
  const uint32x4_t normal = vcgtq_s32(ex, vdupq_n_s32(0));
  const float32x4_t two_n = vreinterpretq_f32_s32(vshlq_n_s32(ex, 23));
  return vbslq_f32(normal, vmulq_f32(p, two_n), vdupq_n_f32(0.0f));
}

// erf(x), Abramowitz & Stegun 7.1.26 (|error| ≤ 1.5e-7), odd extension.
inline float32x4_t erf_ps(float32x4_t x) {
  const float32x4_t ax = vabsq_f32(x);
  const float32x4_t t = vdivq_f32(vdupq_n_f32(1.0f), vfmaq_f32(vdupq_n_f32(1.0f), vdupq_n_f32(0.3275911f), ax));
  float32x4_t p = vdupq_n_f32(1.061405429f);
  p = vfmaq_f32(vdupq_n_f32(-1.453152027f), p, t);
  p = vfmaq_f32(vdupq_n_f32(1.421413741f), p, t);
  p = vfmaq_f32(vdupq_n_f32(-0.284496736f), p, t);
  p = vfmaq_f32(vdupq_n_f32(0.254829592f), p, t);
  p = vmulq_f32(p, t);
  const float32x4_t e = exp_ps(vnegq_f32(vmulq_f32(ax, ax)));
  const float32x4_t y = vfmsq_f32(vdupq_n_f32(1.0f), p, e);
  const uint32x4_t sign = vandq_u32(vreinterpretq_u32_f32(x), vdupq_n_u32(0x80000000u));
  return vreinterpretq_f32_u32(vorrq_u32(vreinterpretq_u32_f32(y), sign));
}

// f on every element of x[0, n): whole vectors in place, the tail through a 4-float buffer.
template <class F>
inline void map_row(float* x, int64_t n, F f) {
  int64_t i = 0;
  for (; i + 4 <= n; i += 4) vst1q_f32(x + i, f(vld1q_f32(x + i)));
  if (i == n) return;
  float t[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  std::memcpy(t, x + i, static_cast<size_t>(n - i) * sizeof(float));
  vst1q_f32(t, f(vld1q_f32(t)));
  std::memcpy(x + i, t, static_cast<size_t>(n - i) * sizeof(float));
}

// The reference's row maximum: `mx = x > mx ? x : mx` from x[0] on (a NaN x[0] makes it NaN;
// any later NaN is passed over). Lane-wise the same comparison, then across the lanes.
inline float row_max(const float* x, int64_t n) {
  float32x4_t m = vdupq_n_f32(-INFINITY);
  int64_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const float32x4_t v = vld1q_f32(x + i);
    m = vbslq_f32(vcgtq_f32(v, m), v, m);
  }
  float mx = vmaxvq_f32(m);  // no NaN in m: comparisons with NaN are false
  for (; i < n; ++i) mx = x[i] > mx ? x[i] : mx;
  return x[0] == x[0] ? mx : x[0];
}

inline void scale_row(float* x, int64_t n, float scale) {
  const float32x4_t sc = vdupq_n_f32(scale);
  map_row(x, n, [&](float32x4_t v) { return rounded_product(v, sc); });
}

}  // namespace

// As ref::exp_rows_f32: x·scale stored, the row maximum, then exp(x − max).
void exp_rows_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  if (n <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    float* xr = x + r * ld;
    scale_row(xr, n, scale);
    const float32x4_t vm = vdupq_n_f32(row_max(xr, n));
    map_row(xr, n, [&](float32x4_t v) { return exp_ps(vsubq_f32(v, vm)); });
  }
}

// As ref::softmax_rows_f32 (scale first when it is not 1); the sum in four lanes.
void softmax_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  if (n <= 0) return;
  for (int64_t r = 0; r < rows; ++r) {
    float* xr = x + r * ld;
    if (scale != 1.0f) scale_row(xr, n, scale);
    const float32x4_t vm = vdupq_n_f32(row_max(xr, n));
    float32x4_t sum = vdupq_n_f32(0.0f);
    int64_t i = 0;
    for (; i + 4 <= n; i += 4) {
      const float32x4_t e = exp_ps(vsubq_f32(vld1q_f32(xr + i), vm));
      sum = vaddq_f32(sum, e);
      vst1q_f32(xr + i, e);
    }
    float total = vaddvq_f32(sum);
    if (i < n) {
      float t[4] = {0.0f, 0.0f, 0.0f, 0.0f};
      std::memcpy(t, xr + i, static_cast<size_t>(n - i) * sizeof(float));
      vst1q_f32(t, exp_ps(vsubq_f32(vld1q_f32(t), vm)));
      for (int64_t k = 0; k < n - i; ++k) total += t[k];
      std::memcpy(xr + i, t, static_cast<size_t>(n - i) * sizeof(float));
    }
    const float32x4_t inv = vdupq_n_f32(1.0f / total);
    map_row(xr, n, [&](float32x4_t v) { return vmulq_f32(v, inv); });
  }
}

void gelu_f32(float* x, int64_t n) {
  const float32x4_t half = vdupq_n_f32(0.5f), one = vdupq_n_f32(1.0f), rsqrt2 = vdupq_n_f32(0.70710678118654752f);
  map_row(x, n, [&](float32x4_t v) {
    return vmulq_f32(vmulq_f32(half, v), vaddq_f32(one, erf_ps(vmulq_f32(v, rsqrt2))));
  });
}

// Two passes in float (the reference's are in double): mean, then the centred variance.
void layernorm_f32(const float* x, int64_t rows, int64_t C, const float* gamma, const float* beta, float eps,
                   float* y) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * C;
    float* yr = y + r * C;
    float32x4_t s = vdupq_n_f32(0.0f);
    int64_t c = 0;
    for (; c + 4 <= C; c += 4) s = vaddq_f32(s, vld1q_f32(xr + c));
    float sum = vaddvq_f32(s);
    for (; c < C; ++c) sum += xr[c];
    const float mean = sum / static_cast<float>(C);
    const float32x4_t vm = vdupq_n_f32(mean);
    float32x4_t v = vdupq_n_f32(0.0f);
    for (c = 0; c + 4 <= C; c += 4) {
      const float32x4_t d = vsubq_f32(vld1q_f32(xr + c), vm);
      v = vfmaq_f32(v, d, d);
    }
    float var = vaddvq_f32(v);
    for (; c < C; ++c) var += (xr[c] - mean) * (xr[c] - mean);
    const float inv = 1.0f / std::sqrt(var / static_cast<float>(C) + eps);
    const float32x4_t vi = vdupq_n_f32(inv);
    for (c = 0; c + 4 <= C; c += 4) {
      const float32x4_t d = vmulq_f32(vsubq_f32(vld1q_f32(xr + c), vm), vi);
      vst1q_f32(yr + c, vfmaq_f32(vld1q_f32(beta + c), d, vld1q_f32(gamma + c)));
    }
    for (; c < C; ++c) yr[c] = (xr[c] - mean) * inv * gamma[c] + beta[c];
  }
}

// As ref::quantize_rows_s8, bit-exact: max|x| with NaN passed over (FMAXNM), scale = max/127,
// q = round-half-even(clamp(x · (1/scale), ±127)) with NaN → 0 (FCVTNS gives 0 for NaN).
void quantize_rows_s8(const float* x, int64_t rows, int64_t n, int64_t ldx, int8_t* q, int64_t ldq, float* scale) {
  for (int64_t r = 0; r < rows; ++r) {
    const float* xr = x + r * ldx;
    float32x4_t m4 = vdupq_n_f32(0.0f);
    int64_t i = 0;
    for (; i + 4 <= n; i += 4) m4 = vmaxnmq_f32(m4, vabsq_f32(vld1q_f32(xr + i)));
    float mx = vmaxnmvq_f32(m4);
    for (; i < n; ++i) mx = std::fabs(xr[i]) > mx ? std::fabs(xr[i]) : mx;
    scale[r] = mx / 127.0f;
    if (!q) continue;
    const float32x4_t inv = vdupq_n_f32(mx > 0.0f ? 1.0f / scale[r] : 0.0f);
    const float32x4_t hi = vdupq_n_f32(127.0f), lo = vdupq_n_f32(-127.0f);
    auto quant4 = [&](float32x4_t v) { return vcvtnq_s32_f32(vmaxq_f32(vminq_f32(vmulq_f32(v, inv), hi), lo)); };
    int8_t* qr = q + r * ldq;
    for (i = 0; i + 8 <= n; i += 8) {
      const int16x8_t h = vcombine_s16(vqmovn_s32(quant4(vld1q_f32(xr + i))), vqmovn_s32(quant4(vld1q_f32(xr + i + 4))));
      vst1_s8(qr + i, vqmovn_s16(h));
    }
    for (; i < n; ++i) {
      float t[4] = {xr[i], 0.0f, 0.0f, 0.0f};
      qr[i] = static_cast<int8_t>(vgetq_lane_s32(quant4(vld1q_f32(t)), 0));
    }
  }
}

}  // namespace neon
}  // namespace kern
}  // namespace dtrt
