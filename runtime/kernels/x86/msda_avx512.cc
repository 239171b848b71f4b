// AVX-512 multi-scale deformable attention over head-major value maps
// (ref::msda_hm_f32, runtime/kernels/ref/msda.h): value [heads][n_keys][hd], so each of a
// tap's four bilinear corners is hd contiguous floats (2 zmm for hd = 32). The graph calls
// it on tiles of queries (64 BEV cells × one camera) so one camera's maps stay in cache.
// Float path: same taps and weights as the reference, sums in a different order.
// GCC 12 warns inside its own AVX-512 headers (_mm512_undefined_* in masked intrinsics).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>

#include <cmath>

#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

namespace {
template <int NV>
void msda_head(const float* map, int64_t H, int64_t W, int64_t hd, const float* loc, const float* aw, int64_t P,
               __m512* acc, const __mmask16* mk) {
  const float fW = static_cast<float>(W), fH = static_cast<float>(H);
  for (int64_t p = 0; p < P; ++p) {
    const float px = loc[2 * p] * fW - 0.5f, py = loc[2 * p + 1] * fH - 0.5f;
    if (!(px > -1.0f && px < fW && py > -1.0f && py < fH)) continue;
    const float fx0 = std::floor(px), fy0 = std::floor(py);
    const int64_t x0 = static_cast<int64_t>(fx0), y0 = static_cast<int64_t>(fy0);
    const float ax = px - fx0, ay = py - fy0, w = aw[p];
    const float cw[4] = {w * ((1 - ax) * (1 - ay)), w * (ax * (1 - ay)), w * ((1 - ax) * ay), w * (ax * ay)};
    for (int c = 0; c < 4; ++c) {
      const int64_t xs = x0 + (c & 1), ys = y0 + (c >> 1);
      if (xs < 0 || xs >= W || ys < 0 || ys >= H) continue;
      const float* v = map + (ys * W + xs) * hd;
      const __m512 s = _mm512_set1_ps(cw[c]);
      for (int i = 0; i < NV; ++i) acc[i] = _mm512_fmadd_ps(s, _mm512_maskz_loadu_ps(mk[i], v + 16 * i), acc[i]);
    }
  }
}
}  // namespace

void msda_hm_f32(const float* value_hm, int64_t n_keys, const ref::MsdaLevels& lv, int64_t heads, int64_t hd,
                 const float* loc, const float* aw, int64_t nq, int64_t P, float* out, bool accumulate) {
  if (hd > 64) return ref::msda_hm_f32(value_hm, n_keys, lv, heads, hd, loc, aw, nq, P, out, accumulate);
  const int nv = static_cast<int>((hd + 15) / 16);
  __mmask16 mk[4];
  for (int i = 0; i < 4; ++i) {
    const int64_t left = hd - 16 * i;
    mk[i] = left >= 16 ? static_cast<__mmask16>(0xffff) : static_cast<__mmask16>(left > 0 ? (1u << left) - 1u : 0u);
  }
  const int64_t C = heads * hd;
  for (int64_t q = 0; q < nq; ++q)
    for (int64_t h = 0; h < heads; ++h) {
      float* o = out + q * C + h * hd;
      __m512 acc[4];
      for (int i = 0; i < 4; ++i) acc[i] = accumulate ? _mm512_maskz_loadu_ps(mk[i], o + 16 * i) : _mm512_setzero_ps();
      for (int l = 0; l < lv.L; ++l) {
        const int64_t H = lv.hw[2 * l], W = lv.hw[2 * l + 1];
        const float* map = value_hm + (h * n_keys + lv.start[l]) * hd;
        const int64_t i0 = ((q * heads + h) * lv.L + l) * P;
        switch (nv) {
          case 1: msda_head<1>(map, H, W, hd, loc + 2 * i0, aw + i0, P, acc, mk); break;
          case 2: msda_head<2>(map, H, W, hd, loc + 2 * i0, aw + i0, P, acc, mk); break;
          case 3: msda_head<3>(map, H, W, hd, loc + 2 * i0, aw + i0, P, acc, mk); break;
          default: msda_head<4>(map, H, W, hd, loc + 2 * i0, aw + i0, P, acc, mk); break;
        }
      }
      for (int i = 0; i < nv; ++i) _mm512_mask_storeu_ps(o + 16 * i, mk[i], acc[i]);
    }
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
