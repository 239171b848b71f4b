// Masked scaled dot-product attention for one head (fp32, scalar), two versions:
//
//   masked_attention_dense_f32   the oracle: for each query row, every score, the mask,
//                                one softmax over the allowed keys. O(nk) scratch.
//   masked_attention_tiled_f32   the kernel: flash-style online softmax over KEY TILES,
//                                with a per-tile summary of the mask fixed at init
//                                (MaskTiles), so that a fully masked tile costs nothing
//                                and a fully visible tile reads no mask at all; only
//                                "mixed" tiles test the mask element by element.
//
// Semantics (docs/model.md §6), both versions:
//   out[i, :] = Σ_j w_ij · v[j, :] / Σ_j w_ij,   w_ij = exp(s_ij − m_i) if mask(i, j) else 0,
//   s_ij = scale · q[i]·k[j],  m_i = max over the allowed j of s_ij.
// A masked pair gets weight exactly 0; a row that allows no key gives zeros, never NaN.
// Layouts: q [nq, hd], k [nk, hd], v [nk, hd], out [nq, hd], each with its own row stride
// in elements (heads are read in place from a packed [T, 3D] qkv buffer); mask is uint8
// [nq, ld_mask] row-major, 1 = may attend, 0 = masked.
//
// Tiles. Query tiles and key tiles are given by boundary arrays (q_start[0] = 0 <
// q_start[1] < … < q_start[n_qt] = nq, likewise k_start), so tiles may have different
// sizes: the decoder cuts its tiles at the boundaries of token groups so that every tile
// is clean (docs/decoder.md). summary[qt·n_kt + kt] is kTileNone (no pair allowed: the
// tile is skipped), kTileAll (every pair allowed: the mask is not read) or kTileMixed (the
// mask is read; `mask` must then be non-null). The result does not depend on the tiling
// beyond float rounding (the order in which key tiles are folded into the running sum).
//
// Scratch of the tiled kernel: masked_attention_scratch_floats(max query tile, max key
// tile, hd) floats — the running max, sum and accumulator of one query tile, and one row
// of scores. Callers that run query tiles on several workers give each its own scratch.
#pragma once
#include <cstddef>
#include <cstdint>

namespace dtrt {
namespace ref {

enum : uint8_t { kTileNone = 0, kTileAll = 1, kTileMixed = 2 };

struct MaskTiles {
  int64_t nq = 0, nk = 0;
  int32_t n_qt = 0, n_kt = 0;
  const int32_t* q_start = nullptr;  // [n_qt + 1] query tile boundaries
  const int32_t* k_start = nullptr;  // [n_kt + 1] key tile boundaries
  const uint8_t* summary = nullptr;  // [n_qt][n_kt] kTileNone / kTileAll / kTileMixed
  const uint8_t* mask = nullptr;     // [nq][ld_mask], read in mixed tiles only (may be null if none)
  int64_t ld_mask = 0;
};

// Uniform boundaries 0, t, 2t, …, n (the last tile is short when t does not divide n).
// Returns the number of tiles; `start` must hold tiles_for(n, t) + 1 entries.
inline int32_t tiles_for(int64_t n, int64_t t) { return static_cast<int32_t>((n + t - 1) / t); }
int32_t uniform_tile_starts(int64_t n, int64_t t, int32_t* start);

// Summarises a dense mask over the given boundaries: summary [n_qt][n_kt].
// Returns the number of tiles of each kind in counts[3] (none, all, mixed) when non-null.
void summarize_mask_tiles(const uint8_t* mask, int64_t ld_mask, const int32_t* q_start, int32_t n_qt,
                          const int32_t* k_start, int32_t n_kt, uint8_t* summary, int64_t counts[3]);

inline size_t masked_attention_scratch_floats(int64_t max_q_tile, int64_t max_k_tile, int64_t hd) {
  return static_cast<size_t>(max_q_tile * (hd + 2) + max_k_tile);
}

// The oracle. scores: scratch for nk floats.
void masked_attention_dense_f32(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                                int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, const uint8_t* mask,
                                int64_t ld_mask, float* scores, float* out, int64_t ldo);

// The tiled kernel over query tiles [qt_begin, qt_end) (a whole head: 0, tiles.n_qt).
void masked_attention_tiled_f32(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                                int64_t ldv, int64_t hd, float scale, const MaskTiles& tiles, int32_t qt_begin,
                                int32_t qt_end, float* scratch, float* out, int64_t ldo);

// The int8 version (an int8 model's decoder; docs/quantization.md): the arithmetic of
// attention_head_s8 (runtime/kernels/ref/attention.h) over the keys each row may see.
//   keys per row sk_j, values per channel sv_d: over all nk keys of the head (the mask
//     does not change them, so they are quantised once per head);
//   queries per block of kAttnBlockS8 rows counted from the start of each query tile:
//     sq = max|q_block|/127 (1 when 0);
//   for row i, over its allowed keys j in key order (none in kTileNone tiles, all in
//   kTileAll, mask(i, j) in kTileMixed):
//     s_ij = float(Σ_d qq_id·kq_jd)·(sq·sk_j),  e_ij = exp(s_ij·scale − max_j s_ij·scale),
//     pq_ij = quantize_s8(e_ij·127),  out_id = (float(Σ_j pq_ij·vq_jd)·sv_d)·(1/float(Σ_j pq_ij)).
// A row that allows no key, or whose scores are not finite, gives zeros.
// scratch: masked_attention_s8_scratch_floats(nk, hd) floats.
inline size_t masked_attention_s8_scratch_floats(int64_t nk, int64_t hd) {
  return static_cast<size_t>(3 * nk + hd + (2 * nk * hd + 3) / 4);
}
void masked_attention_s8(const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v, int64_t ldv,
                         int64_t hd, float scale, const MaskTiles& tiles, int32_t qt_begin, int32_t qt_end,
                         float* scratch, float* out, int64_t ldo);

}  // namespace ref
}  // namespace dtrt
