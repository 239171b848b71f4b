#include "runtime/graph/decoder_attention.h"

#include "runtime/core/arena.h"

namespace dtrt {

size_t masked_attention_gemm_scratch_bytes(int64_t max_q_tile, int64_t max_k_tile, int64_t nk, int64_t hd) {
  const size_t s = align_up(static_cast<size_t>(max_q_tile * nk) * sizeof(float));       // scores
  const size_t o = align_up(static_cast<size_t>(max_q_tile * hd) * sizeof(float));       // one run's P·V
  const size_t r = align_up(ref::masked_attention_scratch_floats(max_q_tile, max_k_tile, hd) * sizeof(float));
  const size_t vt = align_up(static_cast<size_t>(hd * nk) * sizeof(float));                 // Vᵀ
  return s + o + r + vt + align_up(kern::linear_pack_bytes(hd > nk ? hd : nk));
}

void masked_attention_gemm_f32(const kern::KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk,
                               const float* v, int64_t ldv, int64_t hd, float scale, const ref::MaskTiles& t,
                               int32_t qt_begin, int32_t qt_end, void* scratch, float* out, int64_t ldo) {
  int64_t max_q = 0, max_k = 0;
  for (int32_t i = 0; i < t.n_qt; ++i) max_q = t.q_start[i + 1] - t.q_start[i] > max_q ? t.q_start[i + 1] - t.q_start[i] : max_q;
  for (int32_t i = 0; i < t.n_kt; ++i) max_k = t.k_start[i + 1] - t.k_start[i] > max_k ? t.k_start[i + 1] - t.k_start[i] : max_k;
  uint8_t* base = static_cast<uint8_t*>(scratch);
  float* s = reinterpret_cast<float*>(base);  // [m][n_allowed] scores, then weights
  base += align_up(static_cast<size_t>(max_q * t.nk) * sizeof(float));
  float* pv = reinterpret_cast<float*>(base);  // [m][hd]
  base += align_up(static_cast<size_t>(max_q * hd) * sizeof(float));
  float* ref_scratch = reinterpret_cast<float*>(base);
  base += align_up(ref::masked_attention_scratch_floats(max_q, max_k, hd) * sizeof(float));
  float* vt = reinterpret_cast<float*>(base);  // [hd][nk]: Vᵀ, so that P·V is a Linear like Q·Kᵀ
  base += align_up(static_cast<size_t>(hd * t.nk) * sizeof(float));
  void* pack = base;
  for (int64_t j = 0; j < t.nk; ++j)
    for (int64_t d = 0; d < hd; ++d) vt[d * t.nk + j] = v[j * ldv + d];

  for (int32_t qt = qt_begin; qt < qt_end; ++qt) {
    const int64_t r0 = t.q_start[qt], m = t.q_start[qt + 1] - r0;
    const uint8_t* row = t.summary + static_cast<int64_t>(qt) * t.n_kt;
    bool mixed = false;
    int64_t n = 0;  // allowed keys
    for (int32_t kt = 0; kt < t.n_kt; ++kt) {
      mixed = mixed || row[kt] == ref::kTileMixed;
      if (row[kt] == ref::kTileAll) n += t.k_start[kt + 1] - t.k_start[kt];
    }
    if (mixed) {  // not the decoder's case: the scalar kernel reads the mask
      ref::masked_attention_tiled_f32(q, ldq, k, ldk, v, ldv, hd, scale, t, qt, qt + 1, ref_scratch, out, ldo);
      continue;
    }
    float* o = out + r0 * ldo;
    if (n == 0) {
      for (int64_t i = 0; i < m; ++i)
        for (int64_t d = 0; d < hd; ++d) o[i * ldo + d] = 0.0f;
      continue;
    }
    // Scores of the allowed runs, side by side in s [m][n].
    int64_t col = 0;
    for (int32_t kt = 0; kt < t.n_kt;) {
      if (row[kt] != ref::kTileAll) { ++kt; continue; }
      int32_t end = kt;
      while (end < t.n_kt && row[end] == ref::kTileAll) ++end;
      const int64_t c0 = t.k_start[kt], nc = t.k_start[end] - c0;
      ks.linear_f32(q + r0 * ldq, m, hd, ldq, k + c0 * ldk, ldk, nullptr, nc, s + col, n, kern::Act::kNone, pack);
      col += nc;
      kt = end;
    }
    ks.softmax_f32(s, m, n, n, scale);
    // O = Σ_runs P_run · V_run.
    col = 0;
    bool first = true;
    for (int32_t kt = 0; kt < t.n_kt;) {
      if (row[kt] != ref::kTileAll) { ++kt; continue; }
      int32_t end = kt;
      while (end < t.n_kt && row[end] == ref::kTileAll) ++end;
      const int64_t c0 = t.k_start[kt], nc = t.k_start[end] - c0;
      // P_run [m][nc] · V_run = P_run · (Vᵀ[:, c0:c0+nc])ᵀ: a Linear with Vᵀ's rows as weights.
      if (first) {
        ks.linear_f32(s + col, m, nc, n, vt + c0, t.nk, nullptr, hd, o, ldo, kern::Act::kNone, pack);
        first = false;
      } else {
        ks.linear_f32(s + col, m, nc, n, vt + c0, t.nk, nullptr, hd, pv, hd, kern::Act::kNone, pack);
        for (int64_t i = 0; i < m; ++i) ks.add_f32(o + i * ldo, pv + i * hd, o + i * ldo, hd);
      }
      col += nc;
      kt = end;
    }
  }
}

}  // namespace dtrt
