// AVX-512 multi-scale deformable attention over head-major value maps
// (ref::msda_hm_f32, runtime/kernels/ref/msda.h): value [heads][n_keys][hd], so each of a
// tap's four bilinear corners is hd contiguous floats (2 zmm for hd = 32). The graph calls
// it on tiles of queries (64 BEV cells × one camera) so one camera's maps stay in cache.
// Float path: same taps and weights as the reference, sums in a different order.
#include "runtime/kernels/x86/avx512_common.h"

#include <cmath>

#include "runtime/kernels/ref/msda.h"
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
// All L·P taps of one (query, head) at once, 16 lanes at a time: pixel coordinates, the
// four corners' validity, weights and offsets into the head's map; invalid corners get
// weight 0 and offset 0 (a safe address). Then one FMA stream over the 4·L·P corners.
template <int NV>
void msda_qh_vec(const float* value_h, int64_t hd, int T, const float* loc, const float* aw, const __m512* lw,
                 const __m512* lh, const __m512i* lstart, __m512* acc, const __mmask16* mk) {
  alignas(64) int32_t off[4][32];
  alignas(64) float wt[4][32];
  const __m512i idx_x = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
  const __m512i idx_y = _mm512_add_epi32(idx_x, _mm512_set1_epi32(1));
  const __m512 half = _mm512_set1_ps(0.5f), one = _mm512_set1_ps(1.0f), m1 = _mm512_set1_ps(-1.0f);
  const __m512i hdv = _mm512_set1_epi32(static_cast<int32_t>(hd));
  for (int g = 0; g < (T + 15) / 16; ++g) {
    const int left = T - 16 * g;
    const __mmask16 lane = mask16(left);
    const __mmask16 lane2 = left >= 8 ? static_cast<__mmask16>(0xffff) : static_cast<__mmask16>((1u << (2 * left)) - 1u);
    const __mmask16 lane3 = left >= 16 ? static_cast<__mmask16>(0xffff)
                                       : static_cast<__mmask16>(left > 8 ? (1u << (2 * (left - 8))) - 1u : 0u);
    const __m512 lo = _mm512_maskz_loadu_ps(lane2, loc + 32 * g), hi = _mm512_maskz_loadu_ps(lane3, loc + 32 * g + 16);
    const __m512 x = _mm512_permutex2var_ps(lo, idx_x, hi), y = _mm512_permutex2var_ps(lo, idx_y, hi);
    const __m512 a = _mm512_maskz_loadu_ps(lane, aw + 16 * g);
    const __m512 W = lw[g], H = lh[g];
    const __m512 px = _mm512_fmsub_ps(x, W, half), py = _mm512_fmsub_ps(y, H, half);
    // Same test as the reference, NaN-safe (ordered compares are false for NaN).
    __mmask16 in = _mm512_cmp_ps_mask(px, m1, _CMP_GT_OQ) & _mm512_cmp_ps_mask(px, W, _CMP_LT_OQ) &
                   _mm512_cmp_ps_mask(py, m1, _CMP_GT_OQ) & _mm512_cmp_ps_mask(py, H, _CMP_LT_OQ) & lane;
    const __m512 sx = _mm512_maskz_mov_ps(in, px), sy = _mm512_maskz_mov_ps(in, py);
    const __m512 fx = _mm512_roundscale_ps(sx, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    const __m512 fy = _mm512_roundscale_ps(sy, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    const __m512 ax = _mm512_sub_ps(sx, fx), ay = _mm512_sub_ps(sy, fy);
    const __m512 bx = _mm512_sub_ps(one, ax), by = _mm512_sub_ps(one, ay);
    const __m512i ix = _mm512_cvttps_epi32(fx), iy = _mm512_cvttps_epi32(fy);
    const __m512i Wi = _mm512_cvttps_epi32(W), Hi = _mm512_cvttps_epi32(H);
    const __m512 wxs[2] = {bx, ax}, wys[2] = {by, ay};
    // Corner (0, 0)'s element offset, then the others by adding 1, W and W + 1 keys: two
    // multiplies per group instead of eight.
    const __m512i base = _mm512_mullo_epi32(_mm512_add_epi32(lstart[g], _mm512_add_epi32(_mm512_mullo_epi32(iy, Wi), ix)), hdv);
    const __m512i row = _mm512_mullo_epi32(Wi, hdv);
    const __m512i step[4] = {_mm512_setzero_si512(), hdv, row, _mm512_add_epi32(row, hdv)};
    const __mmask16 okx[2] = {static_cast<__mmask16>(_mm512_cmpge_epi32_mask(ix, _mm512_setzero_si512()) &
                                                     _mm512_cmplt_epi32_mask(ix, Wi)),
                              static_cast<__mmask16>(_mm512_cmpge_epi32_mask(ix, _mm512_set1_epi32(-1)) &
                                                     _mm512_cmplt_epi32_mask(ix, _mm512_sub_epi32(Wi, _mm512_set1_epi32(1))))};
    const __mmask16 oky[2] = {static_cast<__mmask16>(_mm512_cmpge_epi32_mask(iy, _mm512_setzero_si512()) &
                                                     _mm512_cmplt_epi32_mask(iy, Hi)),
                              static_cast<__mmask16>(_mm512_cmpge_epi32_mask(iy, _mm512_set1_epi32(-1)) &
                                                     _mm512_cmplt_epi32_mask(iy, _mm512_sub_epi32(Hi, _mm512_set1_epi32(1))))};
    for (int c = 0; c < 4; ++c) {
      const __mmask16 ok = in & okx[c & 1] & oky[c >> 1];
      const __m512 w = _mm512_maskz_mul_ps(ok, a, _mm512_mul_ps(wxs[c & 1], wys[c >> 1]));
      const __m512i o = _mm512_maskz_add_epi32(ok, base, step[c]);
      _mm512_store_si512(off[c] + 16 * g, o);
      _mm512_store_ps(wt[c] + 16 * g, w);
    }
  }
  // One accumulator chain per corner: with a single chain per vector the FMA latency, not
  // the loads, bounded this loop (4·NV independent chains keep both FMA ports busy).
  __m512 ac[4][NV];
#pragma GCC unroll 16
  for (int c = 0; c < 4; ++c)
    for (int i = 0; i < NV; ++i) ac[c][i] = _mm512_setzero_ps();
  for (int t = 0; t < T; ++t)
#pragma GCC unroll 4
    for (int c = 0; c < 4; ++c) {
      const float* v = value_h + off[c][t];
      const __m512 s = _mm512_set1_ps(wt[c][t]);
      for (int i = 0; i < NV; ++i) ac[c][i] = _mm512_fmadd_ps(s, _mm512_maskz_loadu_ps(mk[i], v + 16 * i), ac[c][i]);
    }
  for (int i = 0; i < NV; ++i)
    acc[i] = _mm512_add_ps(acc[i], _mm512_add_ps(_mm512_add_ps(ac[0][i], ac[1][i]), _mm512_add_ps(ac[2][i], ac[3][i])));
}

}  // namespace

void msda_hm_f32(const float* value_hm, int64_t n_keys, const ref::MsdaLevels& lv, int64_t heads, int64_t hd,
                 const float* loc, const float* aw, int64_t nq, int64_t P, float* out, bool accumulate) {
  if (hd > 64) return ref::msda_hm_f32(value_hm, n_keys, lv, heads, hd, loc, aw, nq, P, out, accumulate);
  const int nv = static_cast<int>((hd + 15) / 16);
  __mmask16 mk[4];
  for (int i = 0; i < 4; ++i) {
    const int64_t left = hd - 16 * i;
    mk[i] = mask16(left);
  }
  const int64_t C = heads * hd;
  if (lv.L * P <= 32) {  // the vector path: per-lane level tables for the L·P taps
    const int T = static_cast<int>(lv.L * P);
    alignas(64) float tw[32], th[32];
    alignas(64) int32_t ts[32];
    for (int t = 0; t < 32; ++t) {
      const int l = t < T ? static_cast<int>(t / P) : 0;
      tw[t] = static_cast<float>(lv.hw[2 * l + 1]);
      th[t] = static_cast<float>(lv.hw[2 * l]);
      ts[t] = static_cast<int32_t>(lv.start[l]);
    }
    const __m512 lw[2] = {_mm512_load_ps(tw), _mm512_load_ps(tw + 16)};
    const __m512 lh[2] = {_mm512_load_ps(th), _mm512_load_ps(th + 16)};
    const __m512i ls[2] = {_mm512_load_si512(ts), _mm512_load_si512(ts + 16)};
    // Head-outer: one head's maps (n_keys·hd floats) stay in cache across the query tile.
    for (int64_t h = 0; h < heads; ++h)
      for (int64_t q = 0; q < nq; ++q) {
        float* o = out + q * C + h * hd;
        __m512 acc[4];
        for (int i = 0; i < 4; ++i) acc[i] = accumulate ? _mm512_maskz_loadu_ps(mk[i], o + 16 * i) : _mm512_setzero_ps();
        const float* map = value_hm + h * n_keys * hd;
        const int64_t i0 = (q * heads + h) * T;
        switch (nv) {
          case 1: msda_qh_vec<1>(map, hd, T, loc + 2 * i0, aw + i0, lw, lh, ls, acc, mk); break;
          case 2: msda_qh_vec<2>(map, hd, T, loc + 2 * i0, aw + i0, lw, lh, ls, acc, mk); break;
          case 3: msda_qh_vec<3>(map, hd, T, loc + 2 * i0, aw + i0, lw, lh, ls, acc, mk); break;
          default: msda_qh_vec<4>(map, hd, T, loc + 2 * i0, aw + i0, lw, lh, ls, acc, mk); break;
        }
        for (int i = 0; i < nv; ++i) _mm512_mask_storeu_ps(o + 16 * i, mk[i], acc[i]);
      }
    return;
  }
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

// ref::ca_locations, bit-exact: loc = ref + off·(1/W, 1/H) per (head, level, point, coordinate),
// the product rounded before the sum (product(): no FMA, as the reference is built). The
// 2P floats of a (head, level) run in vectors of 16 with the pattern of point p's anchor
// (p mod Z) laid out once per call; the x and y scales alternate in the lanes (2P is even,
// so every vector starts on an x). Past 128 floats per (head, level) the reference runs.
void ca_locations_f32(const float* ref_pts, int64_t Z, const float* off, int64_t H, int64_t L, int64_t P,
                      const float* inv_wh, float* loc) {
  constexpr int64_t kMaxRow = 128;
  const int64_t n = 2 * P;
  if (n > kMaxRow || Z < 1) return ref::ca_locations(ref_pts, Z, off, H, L, P, inv_wh, loc);
  alignas(64) float anchor[kMaxRow];  // [P][2]: the reference point each offset is added to
  for (int64_t p = 0, z = 0; p < P; ++p) {
    anchor[2 * p] = ref_pts[2 * z];
    anchor[2 * p + 1] = ref_pts[2 * z + 1];
    if (++z == Z) z = 0;
  }
  for (int64_t l = 0; l < L; ++l) {
    const __m512 s = _mm512_mask_blend_ps(0xaaaa, _mm512_set1_ps(inv_wh[2 * l]), _mm512_set1_ps(inv_wh[2 * l + 1]));
    for (int64_t h = 0; h < H; ++h) {
      const float* o = off + (h * L + l) * n;
      float* lc = loc + (h * L + l) * n;
      for (int64_t j = 0; j < n; j += 16) {
        const __mmask16 m = mask16(n - j);
        const __m512 d = product(_mm512_maskz_loadu_ps(m, o + j), s);
        _mm512_mask_storeu_ps(lc + j, m, _mm512_add_ps(_mm512_maskz_load_ps(m, anchor + j), d));
      }
    }
  }
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
