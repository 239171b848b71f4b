#include "runtime/graph/decoder_attention.h"

#include <cstring>

#include "runtime/core/arena.h"
#include "runtime/kernels/ref/attention.h"
#include "runtime/kernels/ref/gemm.h"
#if defined(__x86_64__)
#include "runtime/kernels/x86/kernels_x86.h"
#endif

namespace dtrt {

size_t masked_attention_gemm_scratch_bytes(int64_t max_q_tile, int64_t max_k_tile, int64_t nk, int64_t hd) {
  const size_t s = align_up(static_cast<size_t>(max_q_tile * nk) * sizeof(float));       // scores
  const size_t o = align_up(static_cast<size_t>(max_q_tile * hd) * sizeof(float));       // one run's P·V
  const size_t r = align_up(ref::masked_attention_scratch_floats(max_q_tile, max_k_tile, hd) * sizeof(float));
  const size_t vt = align_up(static_cast<size_t>(hd * nk) * sizeof(float));                 // Vᵀ
  return s + o + r + vt + align_up(kern::linear_pack_bytes(hd > nk ? hd : nk));
}

namespace {
// What a query tile's row of the summary allows: a mixed tile (then the scalar kernel runs
// it), and how many keys its all-tiles hold.
struct RowKeys {
  bool mixed = false;
  int64_t allowed = 0;
};
RowKeys row_keys(const ref::MaskTiles& t, const uint8_t* row) {
  RowKeys r;
  for (int32_t kt = 0; kt < t.n_kt; ++kt) {
    r.mixed = r.mixed || row[kt] == ref::kTileMixed;
    if (row[kt] == ref::kTileAll) r.allowed += t.k_start[kt + 1] - t.k_start[kt];
  }
  return r;
}

// Calls fn(c0, nc, col) for each run of consecutive all-tiles in a row of the summary: keys
// [c0, c0 + nc), which land at column `col` when the runs are laid side by side.
template <typename Fn>
void for_each_allowed_run(const ref::MaskTiles& t, const uint8_t* row, Fn fn) {
  int64_t col = 0;
  for (int32_t kt = 0; kt < t.n_kt;) {
    if (row[kt] != ref::kTileAll) {
      ++kt;
      continue;
    }
    int32_t end = kt;
    while (end < t.n_kt && row[end] == ref::kTileAll) ++end;
    const int64_t c0 = t.k_start[kt], nc = t.k_start[end] - c0;
    fn(c0, nc, col);
    col += nc;
    kt = end;
  }
}

void zero_rows(float* out, int64_t ldo, int64_t r0, int64_t r1, int64_t hd) {
  for (int64_t i = r0; i < r1; ++i)
    for (int64_t d = 0; d < hd; ++d) out[i * ldo + d] = 0.0f;
}

int64_t largest_tile(const int32_t* start, int32_t n_tiles) {
  int64_t mx = 0;
  for (int32_t i = 0; i < n_tiles; ++i) mx = start[i + 1] - start[i] > mx ? start[i + 1] - start[i] : mx;
  return mx;
}
}  // namespace

void masked_attention_gemm_f32(const kern::KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk,
                               const float* v, int64_t ldv, int64_t hd, float scale, const ref::MaskTiles& t,
                               int32_t qt_begin, int32_t qt_end, void* scratch, float* out, int64_t ldo) {
  const int64_t max_q = largest_tile(t.q_start, t.n_qt), max_k = largest_tile(t.k_start, t.n_kt);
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
    const RowKeys keys = row_keys(t, row);
    const int64_t n = keys.allowed;
    if (keys.mixed) {  // not the decoder's case: the scalar kernel reads the mask
      ref::masked_attention_tiled_f32(q, ldq, k, ldk, v, ldv, hd, scale, t, qt, qt + 1, ref_scratch, out, ldo);
      continue;
    }
    if (n == 0) {
      zero_rows(out, ldo, r0, r0 + m, hd);
      continue;
    }
    float* o = out + r0 * ldo;
    // Scores of the allowed runs, side by side in s [m][n].
    for_each_allowed_run(t, row, [&](int64_t c0, int64_t nc, int64_t col) {
      ks.linear_f32(q + r0 * ldq, m, hd, ldq, k + c0 * ldk, ldk, nullptr, nc, s + col, n, kern::Act::kNone, pack);
    });
    ks.softmax_f32(s, m, n, n, scale);
    // O = Σ_runs P_run · V_run: P_run [m][nc] · V_run = P_run · (Vᵀ[:, c0:c0+nc])ᵀ, a Linear
    // with Vᵀ's rows as weights; the first run writes o, the others add to it.
    for_each_allowed_run(t, row, [&](int64_t c0, int64_t nc, int64_t col) {
      if (col == 0) {
        ks.linear_f32(s, m, nc, n, vt + c0, t.nk, nullptr, hd, o, ldo, kern::Act::kNone, pack);
        return;
      }
      ks.linear_f32(s + col, m, nc, n, vt + c0, t.nk, nullptr, hd, pv, hd, kern::Act::kNone, pack);
      for (int64_t i = 0; i < m; ++i) ks.add_f32(o + i * ldo, pv + i * hd, o + i * ldo, hd);
    });
  }
}

namespace {
struct MaskedS8Scratch {  // the layout of masked_attention_gemm_s8's scratch, 64-byte aligned parts
  float* ref;      // the scalar kernel's scratch for a mixed query tile
  float* sk;       // [nk]         key scales
  int8_t* kq;      // [nk][hd]     keys, per-row int8
  int8_t* kg;      // [nk][hd]     a query tile's allowed keys of kq, side by side
  float* skg;      // [nk]         their scales
  int8_t* vq;      // [hd][nk]     values transposed, per-channel int8
  int8_t* vg;      // [hd + 1][nk] a query tile's allowed columns of vq; row hd all ones (Σ pq)
  float* deq_v;    // [hd + 1]     value scales, 1 for the ones row
  void* attn;      // kern::attention_s8_prequantized's scratch (the row sums, where it needs them)
  size_t bytes;
};

MaskedS8Scratch masked_s8_layout(void* base, int64_t nk, int64_t hd) {
  size_t at = 0;
  auto take = [&](size_t bytes) {
    const size_t p = at;
    at += align_up(bytes);
    return base ? static_cast<uint8_t*>(base) + p : nullptr;  // null base: sizes only
  };
  const size_t f = sizeof(float), n = static_cast<size_t>(nk), h = static_cast<size_t>(hd);
  MaskedS8Scratch l;
  l.ref = reinterpret_cast<float*>(take(ref::masked_attention_s8_scratch_floats(nk, hd) * f));
  l.sk = reinterpret_cast<float*>(take(n * f));
  l.kq = reinterpret_cast<int8_t*>(take(n * h));
  l.kg = reinterpret_cast<int8_t*>(take(n * h));
  l.skg = reinterpret_cast<float*>(take(n * f));
  l.vq = reinterpret_cast<int8_t*>(take(h * n));
  l.vg = reinterpret_cast<int8_t*>(take((h + 1) * n));
  l.deq_v = reinterpret_cast<float*>(take((h + 1) * f));
  l.attn = take(kern::attention_s8_prequantized_scratch_bytes(nk, hd));
  l.bytes = at;
  return l;
}

// The allowed keys (rows of kq and their scales) and the allowed columns of Vᵀ for one
// row of the summary, side by side, and a row of ones: the operands of
// kern::attention_s8_prequantized for every query tile with that row.
void gather_allowed(const MaskedS8Scratch& l, const ref::MaskTiles& t, const uint8_t* row, int64_t hd, int64_t n) {
  for_each_allowed_run(t, row, [&](int64_t c0, int64_t nc, int64_t col) {
    std::memcpy(l.kg + col * hd, l.kq + c0 * hd, static_cast<size_t>(nc * hd));
    std::memcpy(l.skg + col, l.sk + c0, static_cast<size_t>(nc) * sizeof(float));
    for (int64_t d = 0; d < hd; ++d) std::memcpy(l.vg + d * n + col, l.vq + d * t.nk + c0, static_cast<size_t>(nc));
  });
  std::memset(l.vg + hd * n, 1, static_cast<size_t>(n));
}
}  // namespace

void masked_quantize_values_s8(const kern::KernelSet& ks, const float* v, int64_t ldv, int64_t nk, int64_t hd,
                               int8_t* vt, float* sv) {
#if defined(__x86_64__)
  if (&ks == kern::avx512_kernels()) return kern::avx512::quantize_value_channels_t_s8(v, ldv, nk, hd, vt, sv);
#endif
  (void)ks;
  ref::quantize_value_channels_s8(v, ldv, nk, hd, vt, 1, nk, sv);
}

size_t masked_attention_gemm_s8_scratch_bytes(int64_t, int64_t nk, int64_t hd) {
  return masked_s8_layout(nullptr, nk, hd).bytes;
}

void masked_attention_gemm_s8(const kern::KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk,
                              const float* v, int64_t ldv, int64_t hd, float scale, const ref::MaskTiles& t,
                              int32_t qt_begin, int32_t qt_end, void* scratch, float* out, int64_t ldo) {
  const int64_t nk = t.nk;
  if (nk == 0) {
    zero_rows(out, ldo, t.q_start[qt_begin], t.q_start[qt_end], hd);
    return;
  }
  const MaskedS8Scratch l = masked_s8_layout(scratch, nk, hd);
  ks.quantize_rows_s8(k, nk, hd, ldk, l.kq, hd, l.sk);
  // Straight into Vᵀ's int8 (kern::attention_s8_composite transposes to fp32 first; that is
  // T·hd more floats of scratch here).
  masked_quantize_values_s8(ks, v, ldv, nk, hd, l.vq, l.deq_v);
  l.deq_v[hd] = 1.0f;
  const uint8_t* gathered = nullptr;  // the summary row whose allowed keys and values kg, vg hold
  for (int32_t qt = qt_begin; qt < qt_end; ++qt) {
    const int64_t r0 = t.q_start[qt], r1 = t.q_start[qt + 1];
    const uint8_t* row = t.summary + static_cast<int64_t>(qt) * t.n_kt;
    const RowKeys keys = row_keys(t, row);
    const int64_t n = keys.allowed;
    if (keys.mixed) {  // not the decoder's case: the scalar kernel reads the mask
      ref::masked_attention_s8(q, ldq, k, ldk, v, ldv, hd, scale, t, qt, qt + 1, l.ref, out, ldo);
      continue;
    }
    if (n == 0) {
      zero_rows(out, ldo, r0, r1, hd);
      continue;
    }
    // Query tiles of one token group have the same row: gather (and let the kernel pack) once.
    const bool prepare = !gathered || std::memcmp(gathered, row, static_cast<size_t>(t.n_kt)) != 0;
    if (prepare) {
      gather_allowed(l, t, row, hd, n);
      gathered = row;
    }
    // The query blocks of ref::kAttnBlockS8 count from the tile's start, as the reference's.
    // No row sums: a kernel that needs them finds them on `prepare` (the fused one does not).
    kern::attention_s8_prequantized(ks, q + r0 * ldq, ldq, r1 - r0, l.kg, l.skg, nullptr, l.vg, l.deq_v, nullptr, n,
                                    hd, scale, prepare, l.attn, out + r0 * ldo, ldo);
  }
}

}  // namespace dtrt
