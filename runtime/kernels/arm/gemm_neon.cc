// aarch64 kernels, selected at build time (-march=armv8.2-a+dotprod+bf16, Makefile
// ARM_ARCH): NEON fp32 FMA, bf16 BFDOT and int8 SDOT Linears, and the head-major
// deformable attention. Same contract as runtime/kernels/x86/gemm_avx512.cc: the input is
// packed per 64-row chunk into panels of 8 rows (fp32 [K][8], bf16 [K/2][8][2],
// int8 [K/4][8][4]); weights stay row-major and one output channel's 1, 2 or 4 consecutive
// weights are broadcast. A register tile is 8 rows × 8 channels (16 q accumulators).
// References: runtime/kernels/ref/gemm.h (int8 bit-exact: SDOT is exact, and FMLA is the
// fused multiply-add of s8_epilogue), ref/msda.h; tested by tests/unit/gemm_simd_test.cc
// under qemu-aarch64 (tests/aarch64/run.sh).
#include <arm_neon.h>

#include <cstring>

#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {
namespace kern {
namespace neon {

namespace {
constexpr int kNR = 8;  // output channels per tile
constexpr int kP = 8;   // rows per panel
inline int64_t panels(int64_t m) { return (m + kP - 1) / kP; }

struct Out {
  float* y;
  int8_t* yq;
  int64_t ldy;
  float out_inv;
  Act act;
};

// t[j][r]: channel j, row r of the tile; scalar ReLU / requantisation, exactly as the reference.
void store_tile(const float (*t)[kP], int nr, int64_t m0, int64_t mc, int64_t n0, const Out& o) {
  for (int r = 0; r < kP && m0 + r < mc; ++r)
    for (int j = 0; j < nr; ++j) {
      float v = t[j][r];
      if (o.act == Act::kRelu) v = v > 0.0f ? v : 0.0f;
      if (o.yq) o.yq[(m0 + r) * o.ldy + n0 + j] = quantize_s8(v, o.out_inv);
      else o.y[(m0 + r) * o.ldy + n0 + j] = v;
    }
}

const void* row_ptr(const void* w, int64_t n, int64_t ld, size_t bytes) {
  return static_cast<const uint8_t*>(w) + static_cast<size_t>(n * ld) * bytes;
}
}  // namespace

void linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, int64_t ldw, const float* bias,
                int64_t N, float* y, int64_t ldy, Act act, void* pack) {
  float* pk = static_cast<float*>(pack);  // [panels][K][8]
  for (int64_t c0 = 0; c0 < M; c0 += kLinearChunkM) {
    const int64_t mc = M - c0 < kLinearChunkM ? M - c0 : kLinearChunkM;
    for (int64_t p = 0; p < panels(mc); ++p)
      for (int64_t k = 0; k < K; ++k)
        for (int r = 0; r < kP; ++r) {
          const int64_t m = p * kP + r;
          pk[(p * K + k) * kP + r] = m < mc ? x[(c0 + m) * ldx + k] : 0.0f;
        }
    const Out o{y + c0 * ldy, nullptr, ldy, 0.0f, act};
    for (int64_t n0 = 0; n0 < N; n0 += kNR) {
      const int nr = N - n0 < kNR ? static_cast<int>(N - n0) : kNR;
      const float* wr[kNR];
      for (int j = 0; j < kNR; ++j) wr[j] = static_cast<const float*>(row_ptr(w, n0 + (j < nr ? j : nr - 1), ldw, 4));
      for (int64_t p = 0; p < panels(mc); ++p) {
        float32x4_t acc[kNR][2];
        for (int j = 0; j < kNR; ++j) acc[j][0] = acc[j][1] = vdupq_n_f32(0.0f);
        const float* a = pk + p * K * kP;
        for (int64_t k = 0; k < K; ++k) {
          const float32x4_t a0 = vld1q_f32(a + k * kP), a1 = vld1q_f32(a + k * kP + 4);
          for (int j = 0; j < kNR; ++j) {
            acc[j][0] = vfmaq_n_f32(acc[j][0], a0, wr[j][k]);
            acc[j][1] = vfmaq_n_f32(acc[j][1], a1, wr[j][k]);
          }
        }
        float t[kNR][kP];
        for (int j = 0; j < nr; ++j) {
          const float32x4_t b = vdupq_n_f32(bias ? bias[n0 + j] : 0.0f);
          vst1q_f32(t[j], vaddq_f32(acc[j][0], b));
          vst1q_f32(t[j] + 4, vaddq_f32(acc[j][1], b));
        }
        store_tile(t, nr, p * kP, mc, n0, o);
      }
    }
  }
}

void linear_bf16(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias, int64_t N,
                 float* y, int64_t ldy, Act act, void* pack) {
  const int64_t G = (K + 1) / 2;
  uint16_t* pk = static_cast<uint16_t*>(pack);  // [panels][G][8][2]
  for (int64_t c0 = 0; c0 < M; c0 += kLinearChunkM) {
    const int64_t mc = M - c0 < kLinearChunkM ? M - c0 : kLinearChunkM;
    for (int64_t p = 0; p < panels(mc); ++p)
      for (int64_t k = 0; k < 2 * G; ++k)
        for (int r = 0; r < kP; ++r) {
          const int64_t m = p * kP + r;
          pk[((p * G + k / 2) * kP + r) * 2 + (k & 1)] = m < mc && k < K ? f32_to_bf16(x[(c0 + m) * ldx + k]) : 0;
        }
    const Out o{y + c0 * ldy, nullptr, ldy, 0.0f, act};
    for (int64_t n0 = 0; n0 < N; n0 += kNR) {
      const int nr = N - n0 < kNR ? static_cast<int>(N - n0) : kNR;
      const uint16_t* wr[kNR];
      for (int j = 0; j < kNR; ++j) wr[j] = w + (n0 + (j < nr ? j : nr - 1)) * K;
      for (int64_t p = 0; p < panels(mc); ++p) {
        float32x4_t acc[kNR][2];
        for (int j = 0; j < kNR; ++j) acc[j][0] = acc[j][1] = vdupq_n_f32(0.0f);
        const uint16_t* a = pk + p * G * kP * 2;
        for (int64_t g = 0; g < G; ++g) {
          const bfloat16x8_t a0 = vreinterpretq_bf16_u16(vld1q_u16(a + g * kP * 2));
          const bfloat16x8_t a1 = vreinterpretq_bf16_u16(vld1q_u16(a + g * kP * 2 + 8));
          for (int j = 0; j < kNR; ++j) {
            uint32_t pr = 0;
            std::memcpy(&pr, wr[j] + 2 * g, 2 * g + 1 < K ? 4 : 2);  // odd K: the missing weight is 0
            const bfloat16x8_t b = vreinterpretq_bf16_u32(vdupq_n_u32(pr));
            acc[j][0] = vbfdotq_f32(acc[j][0], a0, b);
            acc[j][1] = vbfdotq_f32(acc[j][1], a1, b);
          }
        }
        float t[kNR][kP];
        for (int j = 0; j < nr; ++j) {
          const float32x4_t b = vdupq_n_f32(bias ? bias[n0 + j] : 0.0f);
          vst1q_f32(t[j], vaddq_f32(acc[j][0], b));
          vst1q_f32(t[j] + 4, vaddq_f32(acc[j][1], b));
        }
        store_tile(t, nr, p * kP, mc, n0, o);
      }
    }
  }
}

void linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w, const float* deq,
               const int32_t*, const float* bias, int64_t N, float* y, int64_t ldy, Act act, int8_t* yq,
               float out_inv_scale, void* pack) {
  const int64_t G = (K + 3) / 4;
  int8_t* pk = static_cast<int8_t*>(pack);  // [panels][G][8][4]
  const float inv = 1.0f / in_scale;
  for (int64_t c0 = 0; c0 < M; c0 += kLinearChunkM) {
    const int64_t mc = M - c0 < kLinearChunkM ? M - c0 : kLinearChunkM;
    for (int64_t p = 0; p < panels(mc); ++p)
      for (int64_t k = 0; k < 4 * G; ++k)
        for (int r = 0; r < kP; ++r) {
          const int64_t m = p * kP + r;
          pk[((p * G + k / 4) * kP + r) * 4 + (k & 3)] = m < mc && k < K ? quantize_s8(x[(c0 + m) * ldx + k], inv) : 0;
        }
    const Out o{yq ? nullptr : y + c0 * ldy, yq ? yq + c0 * ldy : nullptr, ldy, out_inv_scale, act};
    for (int64_t n0 = 0; n0 < N; n0 += kNR) {
      const int nr = N - n0 < kNR ? static_cast<int>(N - n0) : kNR;
      const int8_t* wr[kNR];
      for (int j = 0; j < kNR; ++j) wr[j] = w + (n0 + (j < nr ? j : nr - 1)) * K;
      for (int64_t p = 0; p < panels(mc); ++p) {
        int32x4_t acc[kNR][2];
        for (int j = 0; j < kNR; ++j) acc[j][0] = acc[j][1] = vdupq_n_s32(0);
        const int8_t* a = pk + p * G * kP * 4;
        for (int64_t g = 0; g < G; ++g) {
          const int8x16_t a0 = vld1q_s8(a + g * kP * 4), a1 = vld1q_s8(a + g * kP * 4 + 16);
          for (int j = 0; j < kNR; ++j) {
            int32_t q = 0;
            const int64_t have = K - 4 * g;
            std::memcpy(&q, wr[j] + 4 * g, static_cast<size_t>(have >= 4 ? 4 : have));  // missing weights are 0
            const int8x16_t b = vreinterpretq_s8_s32(vdupq_n_s32(q));
            acc[j][0] = vdotq_s32(acc[j][0], a0, b);
            acc[j][1] = vdotq_s32(acc[j][1], a1, b);
          }
        }
        float t[kNR][kP];
        for (int j = 0; j < nr; ++j) {
          const float32x4_t d = vdupq_n_f32(deq[n0 + j]), b = vdupq_n_f32(bias ? bias[n0 + j] : 0.0f);
          vst1q_f32(t[j], vfmaq_f32(b, vcvtq_f32_s32(acc[j][0]), d));
          vst1q_f32(t[j] + 4, vfmaq_f32(b, vcvtq_f32_s32(acc[j][1]), d));
        }
        store_tile(t, nr, p * kP, mc, n0, o);
      }
    }
  }
}

void gemm_nn_f32(const float* a, int64_t M, int64_t K, int64_t lda, const float* b, int64_t ldb, int64_t N, float* c,
                 int64_t ldc) {
  for (int64_t m = 0; m < M; ++m) {
    float* cr = c + m * ldc;
    int64_t n = 0;
    for (; n + 4 <= N; n += 4) {
      float32x4_t acc = vdupq_n_f32(0.0f);
      for (int64_t k = 0; k < K; ++k) acc = vfmaq_n_f32(acc, vld1q_f32(b + k * ldb + n), a[m * lda + k]);
      vst1q_f32(cr + n, acc);
    }
    for (; n < N; ++n) {
      float acc = 0.0f;
      for (int64_t k = 0; k < K; ++k) acc += a[m * lda + k] * b[k * ldb + n];
      cr[n] = acc;
    }
  }
}

void msda_hm_f32(const float* value_hm, int64_t n_keys, const ref::MsdaLevels& lv, int64_t heads, int64_t hd,
                 const float* loc, const float* aw, int64_t nq, int64_t P, float* out, bool accumulate) {
  if (hd % 4 != 0) return ref::msda_hm_f32(value_hm, n_keys, lv, heads, hd, loc, aw, nq, P, out, accumulate);
  const int64_t C = heads * hd;
  for (int64_t q = 0; q < nq; ++q)
    for (int64_t h = 0; h < heads; ++h) {
      float* o = out + q * C + h * hd;
      if (!accumulate)
        for (int64_t d = 0; d < hd; ++d) o[d] = 0.0f;
      for (int l = 0; l < lv.L; ++l) {
        const int64_t H = lv.hw[2 * l], W = lv.hw[2 * l + 1];
        const float fW = static_cast<float>(W), fH = static_cast<float>(H);
        const float* map = value_hm + (h * n_keys + lv.start[l]) * hd;
        for (int64_t p = 0; p < P; ++p) {
          const int64_t i = ((q * heads + h) * lv.L + l) * P + p;
          const float px = loc[2 * i] * fW - 0.5f, py = loc[2 * i + 1] * fH - 0.5f;
          if (!(px > -1.0f && px < fW && py > -1.0f && py < fH)) continue;
          const float fx0 = __builtin_floorf(px), fy0 = __builtin_floorf(py);
          const int64_t x0 = static_cast<int64_t>(fx0), y0 = static_cast<int64_t>(fy0);
          const float ax = px - fx0, ay = py - fy0, wt = aw[i];
          const float cw[4] = {wt * ((1 - ax) * (1 - ay)), wt * (ax * (1 - ay)), wt * ((1 - ax) * ay), wt * (ax * ay)};
          for (int c = 0; c < 4; ++c) {
            const int64_t xs = x0 + (c & 1), ys = y0 + (c >> 1);
            if (xs < 0 || xs >= W || ys < 0 || ys >= H) continue;
            const float* v = map + (ys * W + xs) * hd;
            for (int64_t d = 0; d < hd; d += 4) vst1q_f32(o + d, vfmaq_n_f32(vld1q_f32(o + d), vld1q_f32(v + d), cw[c]));
          }
        }
      }
    }
}

}  // namespace neon

namespace {
const KernelSet kNeon = {
    "arm-neon",        neon::linear_f32, neon::linear_bf16, neon::linear_s8, neon::gemm_nn_f32, ref::softmax_rows_f32,
    ref::gelu_f32,     ref::layernorm_f32, ref::add_f32,    neon::msda_hm_f32,
    ref::exp_rows_f32, ref::quantize_rows_s8,
};
}  // namespace

const KernelSet* neon_kernels() { return &kNeon; }

}  // namespace kern
}  // namespace dtrt
