#include "runtime/kernels/ref/attention.h"

#include <cmath>

#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {
namespace ref {

void attention_head_f32(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v, int64_t ldv,
                        int64_t nq, int64_t nk, int64_t hd, float scale, float* scores, float* out, int64_t ldo) {
  for (int64_t i = 0; i < nq; ++i) {
    float* o = out + i * ldo;
    for (int64_t d = 0; d < hd; ++d) o[d] = 0.0f;
    if (nk == 0) continue;
    for (int64_t j = 0; j < nk; ++j) scores[j] = dot_f32(q + i * ldq, k + j * ldk, hd) * scale;
    softmax_f32(scores, 1, nk);
    for (int64_t j = 0; j < nk; ++j) {
      const float p = scores[j];
      const float* vr = v + j * ldv;
      for (int64_t d = 0; d < hd; ++d) o[d] += p * vr[d];
    }
  }
}

void quantize_value_channels_s8(const float* v, int64_t ldv, int64_t nk, int64_t hd, int8_t* vq, int64_t sj,
                                int64_t sd, float* sv) {
  for (int64_t d = 0; d < hd; ++d) {
    float mx = 0.0f;
    for (int64_t j = 0; j < nk; ++j) mx = std::fabs(v[j * ldv + d]) > mx ? std::fabs(v[j * ldv + d]) : mx;
    sv[d] = mx / 127.0f;
    const float inv = mx > 0.0f ? 1.0f / sv[d] : 0.0f;
    for (int64_t j = 0; j < nk; ++j) vq[j * sj + d * sd] = quantize_s8(v[j * ldv + d], inv);
  }
}

float query_block_scale_s8(const float* q, int64_t ldq, int64_t rows, int64_t hd) {
  float mx = 0.0f;
  for (int64_t i = 0; i < rows; ++i)
    for (int64_t d = 0; d < hd; ++d) mx = std::fabs(q[i * ldq + d]) > mx ? std::fabs(q[i * ldq + d]) : mx;
  return mx > 0.0f ? mx / 127.0f : 1.0f;
}

void divide_by_weight_sum(const float* o, int64_t rows, int64_t hd, float* out, int64_t ldo) {
  for (int64_t i = 0; i < rows; ++i) {
    const float* r = o + i * (hd + 1);
    float* y = out + i * ldo;
    const float inv = r[hd] > 0.0f ? 1.0f / r[hd] : 0.0f;
    for (int64_t d = 0; d < hd; ++d) y[d] = r[hd] > 0.0f ? r[d] * inv : 0.0f;
  }
}

void attention_head_s8(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v, int64_t ldv,
                       int64_t nq, int64_t nk, int64_t hd, float scale, float* scratch, float* out, int64_t ldo) {
  float* e = scratch;                                   // [nk] one row of scores / exponentials
  int8_t* kq = reinterpret_cast<int8_t*>(e + nk);       // [nk][hd]
  int8_t* vq = kq + nk * hd;                            // [nk][hd]
  float* sk = e + nk + (2 * nk * hd + 3) / 4;          // [nk]  (after the int8 parts, float-aligned)
  float* sv = sk + nk;                                  // [hd]
  for (int64_t i = 0; i < nq; ++i)
    for (int64_t d = 0; d < hd; ++d) out[i * ldo + d] = 0.0f;
  if (nk == 0) return;
  quantize_rows_s8(k, nk, hd, ldk, kq, hd, sk);
  quantize_value_channels_s8(v, ldv, nk, hd, vq, hd, 1, sv);
  const float e_inv = 1.0f / (1.0f / 127.0f);  // as linear_s8 computes 1/in_scale for in_scale = 1/127
  for (int64_t b0 = 0; b0 < nq; b0 += kAttnBlockS8) {
    const int64_t b1 = nq - b0 < kAttnBlockS8 ? nq : b0 + kAttnBlockS8;
    const float sq = query_block_scale_s8(q + b0 * ldq, ldq, b1 - b0, hd);
    const float q_inv = 1.0f / sq;
    for (int64_t i = b0; i < b1; ++i) {
      for (int64_t j = 0; j < nk; ++j) {
        int32_t acc = 0;
        for (int64_t d = 0; d < hd; ++d)
          acc += static_cast<int32_t>(quantize_s8(q[i * ldq + d], q_inv)) * static_cast<int32_t>(kq[j * hd + d]);
        e[j] = static_cast<float>(acc) * (sq * sk[j]);
      }
      exp_rows_f32(e, 1, nk, nk, scale);
      int32_t psum = 0;
      for (int64_t j = 0; j < nk; ++j) psum += quantize_s8(e[j], e_inv);
      if (psum <= 0) continue;  // only when the scores are not finite: zeros, not NaN
      const float inv_sum = 1.0f / static_cast<float>(psum);
      for (int64_t d = 0; d < hd; ++d) {
        int32_t acc = 0;
        for (int64_t j = 0; j < nk; ++j)
          acc += static_cast<int32_t>(quantize_s8(e[j], e_inv)) * static_cast<int32_t>(vq[j * hd + d]);
        out[i * ldo + d] = (static_cast<float>(acc) * sv[d]) * inv_sum;
      }
    }
  }
}

}  // namespace ref
}  // namespace dtrt
