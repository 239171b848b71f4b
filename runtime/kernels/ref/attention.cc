#include "runtime/kernels/ref/attention.h"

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

}  // namespace ref
}  // namespace dtrt
