#include "runtime/kernels/ref/msda.h"

#include <cmath>

namespace dtrt {
namespace ref {

void bilinear_accumulate_f32(const float* map, int64_t H, int64_t W, int64_t ld, int64_t hd, float px, float py,
                             float w, float* acc) {
  // Written as a negated range test so that NaN and huge coordinates (reference points
  // of anchors behind the camera) are skipped before any float→int conversion.
  if (!(px > -1.0f && px < static_cast<float>(W) && py > -1.0f && py < static_cast<float>(H))) return;
  const float fx0 = std::floor(px), fy0 = std::floor(py);
  const int64_t x0 = static_cast<int64_t>(fx0), y0 = static_cast<int64_t>(fy0);
  const float ax = px - fx0, ay = py - fy0;
  const float wts[4] = {(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay};
  const int64_t xs[4] = {x0, x0 + 1, x0, x0 + 1};
  const int64_t ys[4] = {y0, y0, y0 + 1, y0 + 1};
  for (int c = 0; c < 4; ++c) {
    if (xs[c] < 0 || xs[c] >= W || ys[c] < 0 || ys[c] >= H) continue;
    const float cw = w * wts[c];
    const float* v = map + (ys[c] * W + xs[c]) * ld;
    for (int64_t d = 0; d < hd; ++d) acc[d] += cw * v[d];
  }
}

void msda_f32(const float* value, const MsdaLevels& lv, int64_t heads, int64_t hd, const float* loc,
              const float* aw, int64_t nq, int64_t P, float* out, bool accumulate) {
  const int64_t C = heads * hd;
  for (int64_t q = 0; q < nq; ++q) {
    float* o = out + q * C;
    if (!accumulate)
      for (int64_t c = 0; c < C; ++c) o[c] = 0.0f;
    for (int64_t h = 0; h < heads; ++h)
      for (int l = 0; l < lv.L; ++l) {
        const int64_t H = lv.hw[2 * l], W = lv.hw[2 * l + 1];
        const float* map = value + lv.start[l] * C + h * hd;
        for (int64_t p = 0; p < P; ++p) {
          const int64_t i = ((q * heads + h) * lv.L + l) * P + p;
          const float px = loc[2 * i] * static_cast<float>(W) - 0.5f;
          const float py = loc[2 * i + 1] * static_cast<float>(H) - 0.5f;
          bilinear_accumulate_f32(map, H, W, C, hd, px, py, aw[i], o + h * hd);
        }
      }
  }
}

void msda_hm_f32(const float* value_hm, int64_t n_keys, const MsdaLevels& lv, int64_t heads, int64_t hd,
                 const float* loc, const float* aw, int64_t nq, int64_t P, float* out, bool accumulate) {
  const int64_t C = heads * hd;
  for (int64_t q = 0; q < nq; ++q) {
    float* o = out + q * C;
    if (!accumulate)
      for (int64_t c = 0; c < C; ++c) o[c] = 0.0f;
    for (int64_t h = 0; h < heads; ++h)
      for (int l = 0; l < lv.L; ++l) {
        const int64_t H = lv.hw[2 * l], W = lv.hw[2 * l + 1];
        const float* map = value_hm + (h * n_keys + lv.start[l]) * hd;
        for (int64_t p = 0; p < P; ++p) {
          const int64_t i = ((q * heads + h) * lv.L + l) * P + p;
          const float px = loc[2 * i] * static_cast<float>(W) - 0.5f;
          const float py = loc[2 * i + 1] * static_cast<float>(H) - 0.5f;
          bilinear_accumulate_f32(map, H, W, hd, hd, px, py, aw[i], o + h * hd);
        }
      }
  }
}

void level_reciprocals(const int32_t* hw, int64_t L, float* inv_wh) {
  for (int64_t l = 0; l < L; ++l) {
    inv_wh[2 * l] = 1.0f / static_cast<float>(hw[2 * l + 1]);
    inv_wh[2 * l + 1] = 1.0f / static_cast<float>(hw[2 * l]);
  }
}

void ca_locations(const float* ref_pts, int64_t Z, const float* off, int64_t H, int64_t L, int64_t P,
                  const float* inv_wh, float* loc) {
  for (int64_t h = 0; h < H; ++h)
    for (int64_t l = 0; l < L; ++l) {
      const float iw = inv_wh[2 * l], ih = inv_wh[2 * l + 1];
      const float* o = off + (h * L + l) * P * 2;
      float* lc = loc + (h * L + l) * P * 2;
      int64_t z = 0;
      for (int64_t p = 0; p < P; ++p) {
        lc[2 * p] = ref_pts[2 * z] + o[2 * p] * iw;
        lc[2 * p + 1] = ref_pts[2 * z + 1] + o[2 * p + 1] * ih;
        if (++z == Z) z = 0;
      }
    }
}

}  // namespace ref
}  // namespace dtrt
