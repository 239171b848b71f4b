#include "runtime/kernels/ref/masked_attention.h"

#include <cmath>

#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/attention.h"
#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/norm_act.h"

namespace dtrt {
namespace ref {

int32_t uniform_tile_starts(int64_t n, int64_t t, int32_t* start) {
  const int32_t nt = tiles_for(n, t);
  for (int32_t i = 0; i < nt; ++i) start[i] = static_cast<int32_t>(i * t);
  start[nt] = static_cast<int32_t>(n);
  return nt;
}

void summarize_mask_tiles(const uint8_t* mask, int64_t ld_mask, const int32_t* q_start, int32_t n_qt,
                          const int32_t* k_start, int32_t n_kt, uint8_t* summary, int64_t counts[3]) {
  if (counts) counts[0] = counts[1] = counts[2] = 0;
  for (int32_t qt = 0; qt < n_qt; ++qt)
    for (int32_t kt = 0; kt < n_kt; ++kt) {
      int64_t on = 0, total = 0;
      for (int32_t i = q_start[qt]; i < q_start[qt + 1]; ++i) {
        const uint8_t* row = mask + i * ld_mask;
        for (int32_t j = k_start[kt]; j < k_start[kt + 1]; ++j) on += row[j] != 0;
        total += k_start[kt + 1] - k_start[kt];
      }
      // An empty tile (no rows or no keys) has nothing to compute: summarised as none.
      const uint8_t s = on == 0 ? kTileNone : on == total ? kTileAll : kTileMixed;
      summary[qt * n_kt + kt] = s;
      if (counts) ++counts[s];
    }
}

void masked_attention_dense_f32(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                                int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, const uint8_t* mask,
                                int64_t ld_mask, float* scores, float* out, int64_t ldo) {
  for (int64_t i = 0; i < nq; ++i) {
    const uint8_t* row = mask + i * ld_mask;
    float* o = out + i * ldo;
    float mx = -INFINITY;
    bool any = false;
    for (int64_t j = 0; j < nk; ++j) {
      if (!row[j]) continue;
      scores[j] = dot_f32(q + i * ldq, k + j * ldk, hd) * scale;
      mx = any && mx >= scores[j] ? mx : scores[j];
      any = true;
    }
    for (int64_t d = 0; d < hd; ++d) o[d] = 0.0f;
    if (!any) continue;  // nothing visible: zeros
    // The oracle sums in double, so its own rounding stays far below the kernel's.
    double sum = 0.0;
    for (int64_t j = 0; j < nk; ++j) {
      if (!row[j]) continue;
      scores[j] = std::exp(scores[j] - mx);  // the weight, in [0, 1]
      sum += static_cast<double>(scores[j]);
    }
    for (int64_t d = 0; d < hd; ++d) {
      double acc = 0.0;
      for (int64_t j = 0; j < nk; ++j)
        if (row[j]) acc += static_cast<double>(scores[j]) * static_cast<double>(v[j * ldv + d]);
      o[d] = static_cast<float>(acc / sum);
    }
  }
}

// The kernel. Per query tile: the running max m, sum l and accumulator acc of each row
// live in scratch; each key tile that is not fully masked is folded in with the usual
// online-softmax rescaling (acc, l *= exp(m_old − m_new)). The same instructions run for
// a row whether its tile is summarised "all" or "mixed" with every pair allowed, so the
// summary changes the cost, never the result.
void masked_attention_tiled_f32(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                                int64_t ldv, int64_t hd, float scale, const MaskTiles& t, int32_t qt_begin,
                                int32_t qt_end, float* scratch, float* out, int64_t ldo) {
  for (int32_t qt = qt_begin; qt < qt_end; ++qt) {
    const int64_t r0 = t.q_start[qt], nr = t.q_start[qt + 1] - r0;
    float* m = scratch;        // [nr] running max (−inf: nothing seen yet)
    float* l = m + nr;         // [nr] running sum of weights
    float* acc = l + nr;       // [nr][hd] running Σ w·v
    float* s = acc + nr * hd;  // [key tile] scores of one row
    for (int64_t i = 0; i < nr; ++i) {
      m[i] = -INFINITY;
      l[i] = 0.0f;
    }
    for (int64_t i = 0; i < nr * hd; ++i) acc[i] = 0.0f;

    const uint8_t* sum_row = t.summary + static_cast<int64_t>(qt) * t.n_kt;
    for (int32_t kt = 0; kt < t.n_kt; ++kt) {
      const uint8_t kind = sum_row[kt];
      if (kind == kTileNone) continue;  // fully masked: costs nothing
      const int64_t c0 = t.k_start[kt], nc = t.k_start[kt + 1] - c0;
      const float* kb = k + c0 * ldk;
      const float* vb = v + c0 * ldv;
      for (int64_t i = 0; i < nr; ++i) {
        const float* qi = q + (r0 + i) * ldq;
        const uint8_t* allow = kind == kTileMixed ? t.mask + (r0 + i) * t.ld_mask + c0 : nullptr;
        // Scores of this row against the tile, and their maximum over the allowed keys.
        float mt = -INFINITY;
        bool any = false;
        for (int64_t j = 0; j < nc; ++j) {
          if (allow && !allow[j]) continue;
          s[j] = dot_f32(qi, kb + j * ldk, hd) * scale;
          mt = any && mt >= s[j] ? mt : s[j];
          any = true;
        }
        if (!any) continue;  // a mixed tile with nothing allowed in this row
        float* a = acc + i * hd;
        if (mt > m[i]) {  // new maximum: rescale what was accumulated so far
          const float corr = std::exp(m[i] - mt);  // exp(−inf) = 0 on the first tile
          l[i] *= corr;
          for (int64_t d = 0; d < hd; ++d) a[d] *= corr;
          m[i] = mt;
        }
        const float mi = m[i];
        float li = 0.0f;
        for (int64_t j = 0; j < nc; ++j) {
          if (allow && !allow[j]) continue;
          const float p = std::exp(s[j] - mi);
          li += p;
          const float* vr = vb + j * ldv;
          for (int64_t d = 0; d < hd; ++d) a[d] += p * vr[d];
        }
        l[i] += li;
      }
    }
    for (int64_t i = 0; i < nr; ++i) {
      float* o = out + (r0 + i) * ldo;
      if (m[i] == -INFINITY) {  // the row allows no key: zeros, never NaN
        for (int64_t d = 0; d < hd; ++d) o[d] = 0.0f;
        continue;
      }
      const float inv = 1.0f / l[i];
      for (int64_t d = 0; d < hd; ++d) o[d] = acc[i * hd + d] * inv;
    }
  }
}

namespace {
// May row r (absolute) of query tile qt see key j of key tile kt?
bool allowed(const MaskTiles& t, int32_t qt, int64_t r, int32_t kt, int64_t j) {
  const uint8_t kind = t.summary[static_cast<int64_t>(qt) * t.n_kt + kt];
  return kind == kTileAll || (kind == kTileMixed && t.mask[r * t.ld_mask + j] != 0);
}
}  // namespace

void masked_attention_s8(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v, int64_t ldv,
                         int64_t hd, float scale, const MaskTiles& t, int32_t qt_begin, int32_t qt_end,
                         float* scratch, float* out, int64_t ldo) {
  const int64_t nk = t.nk;
  float* e = scratch;                                // [nk] one row's allowed scores, then exponentials
  float* sk = e + nk;                                // [nk]
  float* sv = sk + nk;                               // [hd]
  int32_t* keys = reinterpret_cast<int32_t*>(sv + hd);  // [nk] the allowed keys of one row
  int8_t* kq = reinterpret_cast<int8_t*>(keys + nk);    // [nk][hd]
  int8_t* vq = kq + nk * hd;                         // [nk][hd]
  quantize_rows_s8(k, nk, hd, ldk, kq, hd, sk);
  quantize_value_channels_s8(v, ldv, nk, hd, vq, hd, 1, sv);
  const float e_inv = 1.0f / (1.0f / 127.0f);  // as linear_s8 computes 1/in_scale for in_scale = 1/127
  for (int32_t qt = qt_begin; qt < qt_end; ++qt) {
    const int64_t r0 = t.q_start[qt], r1 = t.q_start[qt + 1];
    for (int64_t b0 = r0; b0 < r1; b0 += kAttnBlockS8) {
      const int64_t b1 = r1 - b0 < kAttnBlockS8 ? r1 : b0 + kAttnBlockS8;
      const float sq = query_block_scale_s8(q + b0 * ldq, ldq, b1 - b0, hd);
      const float q_inv = 1.0f / sq;
      for (int64_t i = b0; i < b1; ++i) {
        float* o = out + i * ldo;
        for (int64_t d = 0; d < hd; ++d) o[d] = 0.0f;
        int64_t n = 0;  // allowed keys of this row (in keys), their scores side by side in e
        for (int32_t kt = 0; kt < t.n_kt; ++kt)
          for (int64_t j = t.k_start[kt]; j < t.k_start[kt + 1]; ++j) {
            if (!allowed(t, qt, i, kt, j)) continue;
            int32_t acc = 0;
            for (int64_t d = 0; d < hd; ++d)
              acc += static_cast<int32_t>(quantize_s8(q[i * ldq + d], q_inv)) * static_cast<int32_t>(kq[j * hd + d]);
            keys[n] = static_cast<int32_t>(j);
            e[n++] = static_cast<float>(acc) * (sq * sk[j]);
          }
        if (n == 0) continue;  // sees nothing: zeros
        exp_rows_f32(e, 1, n, n, scale);
        int32_t psum = 0;
        for (int64_t c = 0; c < n; ++c) psum += quantize_s8(e[c], e_inv);
        if (psum <= 0) continue;  // only when the scores are not finite: zeros, not NaN
        const float inv_sum = 1.0f / static_cast<float>(psum);
        for (int64_t d = 0; d < hd; ++d) {
          int32_t acc = 0;
          for (int64_t c = 0; c < n; ++c)
            acc += static_cast<int32_t>(quantize_s8(e[c], e_inv)) * static_cast<int32_t>(vq[keys[c] * hd + d]);
          o[d] = (static_cast<float>(acc) * sv[d]) * inv_sum;
        }
      }
    }
  }
}

}  // namespace ref
}  // namespace dtrt
