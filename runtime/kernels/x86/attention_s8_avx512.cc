// The fused int8 attention head on AVX-512 VNNI (semantics: ref::attention_head_s8,
// runtime/kernels/ref/attention.h). kern::attention_s8_composite runs the same arithmetic as
// two int8 Linears with an fp32 pass over a [64][nk] score block in between; here, per
// register tile of kMR query rows, the scores stay in L1 (kMR·nk floats) from Q·Kᵀ to the
// quantised probabilities, and P·V reads those as the u8 operand directly (0…127, no
// offset to correct). Keys and values are packed once per head (the composite repacks
// both on every block of 64 queries); the row maxima are taken over the tile's score rows
// between the two products (tile_row_max).
//
// Bit-exact with the composite over this set's own row kernels (the same vector exp, the
// same order of every rounding), hence within the composite's tolerance of the reference
// (tests/unit/attention_s8_test.cc). Scratch: kern::fused_s8_layout.
#include "runtime/kernels/x86/avx512_common.h"

#include <cmath>
#include <cstring>

#include "runtime/kernels/attention_s8_layout.h"
#include "runtime/kernels/ref/attention.h"
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

namespace {

constexpr int kMR = static_cast<int>(kFusedS8TileRows);  // query rows per register tile, in both products
constexpr int kNV = 4;  // vectors of 16 (keys in Q·Kᵀ, channels in P·V): kMR·kNV = 24 accumulators
constexpr int64_t kBlock = ref::kAttnBlockS8;

// What one query tile works on (rows r0 .. r0 + mr of the current block).
struct Tile {
  const FusedS8Layout* l;
  int64_t nk, hd;
  float scale;
};

// Q·Kᵀ over key panels p0 .. p0 + NV: s = (float(Σ(qq + 128)·kq − 128·Σkq) · (sq·sk)) · scale into the
// tile's score rows. (Their maxima are taken afterwards, tile_row_max: kept here, inside the
// vpdpbusd tiles, they cost 6 % of the head.)
// Every field it needs is read into a local first: a vector store may alias anything (the
// __m512 types are may_alias), so fields read through `t` were reloaded after every store.
__attribute__((always_inline)) inline void store_scores(const __m512i* c, int mr, int nv, const Tile& t,
                                                        int64_t p0) {
  float* const s_rows = t.l->s;
  const float* const deq_s = t.l->deq;
  const int64_t nk16 = t.l->nk16;
  const __m512 sc = _mm512_set1_ps(t.scale);
  for (int v = 0; v < nv; ++v) {
    const int64_t n = 16 * (p0 + v);
    const __m512 deq = _mm512_load_ps(deq_s + n);
    for (int r = 0; r < mr; ++r)
      _mm512_store_ps(s_rows + r * nk16 + n, _mm512_mul_ps(_mm512_mul_ps(_mm512_cvtepi32_ps(c[r * nv + v]), deq), sc));
  }
}
// The register tile's loop is written out here and in values_tile (and in gemm_s8_avx512.cc's
// tile_s8) rather than shared: through a helper that handed the sums back by pointer or to
// a lambda, GCC 12 kept all 24 accumulators in memory and stored them on every group
// (measured: the score tile then ran at a third of the value tile's rate).
template <int MR, int NV>
void scores_tile(const Tile& t, const uint8_t* qu, int64_t p0) {
  const FusedS8Layout& l = *t.l;
  const int64_t G = l.hd4 / 4;
  const int8_t* b = l.kp + p0 * G * 64;
  __m512i c[MR * NV];  // from −128·Σkq: the u8 queries' offset, subtracted before the first product
#pragma GCC unroll 24
  for (int i = 0; i < MR * NV; ++i) c[i] = _mm512_load_si512(l.neg_ksum128 + 16 * (p0 + i % NV));
  for (int64_t g = 0; g < G; ++g) {
    __m512i w[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) w[v] = _mm512_load_si512(b + (v * G + g) * 64);
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r) {
      int32_t x;
      std::memcpy(&x, qu + r * l.hd4 + 4 * g, 4);
      const __m512i xb = _mm512_set1_epi32(x);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) c[r * NV + v] = _mm512_dpbusd_epi32(c[r * NV + v], xb, w[v]);
    }
  }
  __m512i out[MR * NV];
#pragma GCC unroll 24
  for (int i = 0; i < MR * NV; ++i) out[i] = c[i];
  store_scores(out, MR, NV, t, p0);
}

// P·V over channel panels p0 .. p0 + NV: out = (float(Σ pq·vq) · sv) · (1 / Σ pq), zeros
// for a row whose Σ pq is 0 (scores that are not finite).
// Locals first, as store_scores.
__attribute__((always_inline)) inline void store_values(const __m512i* c, int mr, int nv, const Tile& t,
                                                        const int32_t* psum, int64_t p0, float* out, int64_t ldo) {
  const float* const sv_all = t.l->sv;
  const int64_t hd = t.hd;
  __m512 inv[kMR];
  bool zero[kMR];
  for (int r = 0; r < mr; ++r) {
    zero[r] = psum[r] <= 0;
    inv[r] = _mm512_set1_ps(zero[r] ? 0.0f : 1.0f / static_cast<float>(psum[r]));
  }
  for (int v = 0; v < nv; ++v) {
    const int64_t d = 16 * (p0 + v);
    const __mmask16 live = mask16(hd - d);
    const __m512 sv = _mm512_load_ps(sv_all + d);
    for (int r = 0; r < mr; ++r) {
      const __m512 y = _mm512_mul_ps(_mm512_mul_ps(_mm512_cvtepi32_ps(c[r * nv + v]), sv), inv[r]);
      _mm512_mask_storeu_ps(out + r * ldo + d, live, zero[r] ? _mm512_setzero_ps() : y);
    }
  }
}
template <int MR, int NV>
void values_tile(const Tile& t, const int32_t* psum, int64_t p0, float* out, int64_t ldo) {
  const FusedS8Layout& l = *t.l;
  const int64_t G = l.nk4 / 4, gstride = l.hd16 * 4;
  const int8_t* b = l.vp + p0 * 64;
  __m512i c[MR * NV];
#pragma GCC unroll 24
  for (int i = 0; i < MR * NV; ++i) c[i] = _mm512_setzero_si512();
  for (int64_t g = 0; g < G; ++g) {
    __m512i w[NV];
#pragma GCC unroll 4
    for (int v = 0; v < NV; ++v) w[v] = _mm512_load_si512(b + g * gstride + v * 64);
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r) {
      int32_t x;
      std::memcpy(&x, l.pq + r * l.nk4 + 4 * g, 4);
      const __m512i xb = _mm512_set1_epi32(x);
#pragma GCC unroll 4
      for (int v = 0; v < NV; ++v) c[r * NV + v] = _mm512_dpbusd_epi32(c[r * NV + v], xb, w[v]);
    }
  }
  __m512i acc[MR * NV];
#pragma GCC unroll 24
  for (int i = 0; i < MR * NV; ++i) acc[i] = c[i];
  store_values(acc, MR, NV, t, psum, p0, out, ldo);
}

using ScoresFn = void (*)(const Tile&, const uint8_t*, int64_t);
using ValuesFn = void (*)(const Tile&, const int32_t*, int64_t, float*, int64_t);

template <int MR>
ScoresFn scores_for(int nv) {
  return nv >= 4 ? scores_tile<MR, 4> : nv == 3 ? scores_tile<MR, 3> : nv == 2 ? scores_tile<MR, 2> : scores_tile<MR, 1>;
}
template <int MR>
ValuesFn values_for(int nv) {
  return nv >= 4 ? values_tile<MR, 4> : nv == 3 ? values_tile<MR, 3> : nv == 2 ? values_tile<MR, 2> : values_tile<MR, 1>;
}
static_assert(kMR == 6 && kNV == 4, "scores_fn / values_fn list the tile shapes");
ScoresFn scores_fn(int mr, int nv) {
  switch (mr) {
    case 1: return scores_for<1>(nv);
    case 2: return scores_for<2>(nv);
    case 3: return scores_for<3>(nv);
    case 4: return scores_for<4>(nv);
    case 5: return scores_for<5>(nv);
    default: return scores_for<6>(nv);
  }
}
ValuesFn values_fn(int mr, int nv) {
  switch (mr) {
    case 1: return values_for<1>(nv);
    case 2: return values_for<2>(nv);
    case 3: return values_for<3>(nv);
    case 4: return values_for<4>(nv);
    case 5: return values_for<5>(nv);
    default: return values_for<6>(nv);
  }
}

// --- Per head: the packed keys and values -----------------------------------------------

// −128·Σ_d kq per key from the packed panels (a dot product with a vector of ones).
void key_sums(const FusedS8Layout& l) {
  const int64_t G = l.hd4 / 4;
  const __m512i ones = _mm512_set1_epi8(1);
  for (int64_t p = 0; p < l.nk16 / 16; ++p) {
    __m512i sum = _mm512_setzero_si512();
    for (int64_t g = 0; g < G; ++g) sum = _mm512_dpbusd_epi32(sum, ones, _mm512_load_si512(l.kp + (p * G + g) * 64));
    _mm512_store_si512(l.neg_ksum128 + 16 * p, _mm512_sub_epi32(_mm512_setzero_si512(), _mm512_slli_epi32(sum, 7)));
  }
}

// Key j's int8 row, as krow holds it (hd4 bytes, 0 past hd), as its 4-byte groups in its panel.
void scatter_key_row(int64_t j, const FusedS8Layout& l) {
  const int64_t G = l.hd4 / 4;
  int8_t* dst = l.kp + (j / 16) * G * 64 + (j % 16) * 4;
  for (int64_t g = 0; g < G; ++g) std::memcpy(dst + g * 64, l.krow + 4 * g, 4);
}

// Channels c0 .. c0 + 63 of one key row quantised (4 × 16 bytes; 0 past hd and in the
// lanes a zero mask leaves out).
inline __m512i key_chunk_s8(const float* row, int64_t left, __m512 inv, bool live) {
  // The lane index of an insert must be a constant expression (clang checks it before unrolling).
  auto part = [&](int t) { return quant16(row + 16 * t, inv, live ? mask16(left - 16 * t) : 0); };
  __m512i v = _mm512_castsi128_si512(part(0));
  v = _mm512_inserti32x4(v, part(1), 1);
  v = _mm512_inserti32x4(v, part(2), 2);
  return _mm512_inserti32x4(v, part(3), 3);
}

// Keys per row (ref::quantize_rows_s8: scale max|k| / 127), a panel of 16 at a time: their
// maxima together (row_abs_max16), then per 64 channels the 16 quantised rows transposed as
// 32-bit groups in registers, which is the panel's [group][16 keys][4 d] order; then the
// sums (key_sums). Keys past nk in the last panel are 0 with scale 0: their score lanes are
// masked out of the row maximum and their probabilities are 0.
void pack_keys(const float* k, int64_t ldk, int64_t nk, int64_t hd, const FusedS8Layout& l) {
  const int64_t G = l.hd4 / 4;
  for (int64_t j0 = 0; j0 < l.nk16; j0 += 16) {
    const int64_t live = nk - j0 < 16 ? nk - j0 : 16;
    const float* rows = k + j0 * ldk;
    const __m512 mx = row_abs_max16(rows, live, hd, ldk);
    const S8Scales sc = s8_scales(mx);
    _mm512_store_ps(l.sk + j0, sc.scale);
    alignas(64) float inv[16];
    _mm512_store_ps(inv, sc.inv);
    int8_t* panel = l.kp + (j0 / 16) * G * 64;
    for (int64_t c0 = 0; c0 < hd; c0 += 64) {
      __m512 r[16];
#pragma GCC unroll 16
      for (int i = 0; i < 16; ++i)
        r[i] = _mm512_castsi512_ps(key_chunk_s8(rows + i * ldk + c0, hd - c0, _mm512_set1_ps(inv[i]), i < live));
      transpose16(r);  // r[g]: group c0/4 + g of the 16 keys
      const int64_t groups = G - c0 / 4 < 16 ? G - c0 / 4 : 16;
      for (int64_t g = 0; g < groups; ++g) _mm512_store_ps(reinterpret_cast<float*>(panel + (c0 / 4 + g) * 64), r[g]);
    }
  }
  key_sums(l);
}

// Four keys' int8 of 16 channels (one __m128i per key) as [16 channels][4 keys].
inline void store_interleaved(__m128i a, __m128i b, __m128i c, __m128i d, int8_t* dst) {
  const __m128i ab0 = _mm_unpacklo_epi8(a, b), ab1 = _mm_unpackhi_epi8(a, b);
  const __m128i cd0 = _mm_unpacklo_epi8(c, d), cd1 = _mm_unpackhi_epi8(c, d);
  __m128i* o = reinterpret_cast<__m128i*>(dst);
  _mm_store_si128(o, _mm_unpacklo_epi16(ab0, cd0));
  _mm_store_si128(o + 1, _mm_unpackhi_epi16(ab0, cd0));
  _mm_store_si128(o + 2, _mm_unpacklo_epi16(ab1, cd1));
  _mm_store_si128(o + 3, _mm_unpackhi_epi16(ab1, cd1));
}

// The value scales of channels [d0, d0 + 16) (lanes md) over all nk keys, as
// ref::quantize_value_channels_s8 finds them: sv = max|v| / 127 stored (lanes md), and
// 1 / sv returned (0 for a channel whose values are all zero or NaN).
__m512 value_channel_inverses(const float* v, int64_t ldv, int64_t nk, int64_t d0, __mmask16 md, float* sv) {
  const __m512 abs_mask = _mm512_castsi512_ps(_mm512_set1_epi32(0x7fffffff));
  __m512 mx = _mm512_setzero_ps();
  for (int64_t j = 0; j < nk; ++j)
    mx = _mm512_max_ps(_mm512_and_ps(_mm512_maskz_loadu_ps(md, v + j * ldv + d0), abs_mask), mx);  // NaN ignored
  const S8Scales s = s8_scales(mx);
  _mm512_mask_storeu_ps(sv + d0, md, s.scale);
  return s.inv;
}

// Values per channel (ref::quantize_value_channels_s8), 16 channels at a time, packed as
// [nk4/4][hd16][4 keys]; keys past nk are 0.
void pack_values(const float* v, int64_t ldv, int64_t nk, int64_t hd, const FusedS8Layout& l) {
  for (int64_t d0 = 0; d0 < l.hd16; d0 += 16) {
    const __mmask16 md = mask16(hd - d0);
    _mm512_store_ps(l.sv + d0, _mm512_setzero_ps());  // the lanes past hd: 0
    const __m512 inv = value_channel_inverses(v, ldv, nk, d0, md, l.sv);
    auto row = [&](int64_t j) {
      return j < nk ? quant16(v + j * ldv + d0, inv, md) : _mm_setzero_si128();
    };
    for (int64_t j = 0; j < nk; j += 4)
      store_interleaved(row(j), row(j + 1), row(j + 2), row(j + 3), l.vp + (j / 4 * l.hd16 + d0) * 4);
  }
}

// r[i] byte c ↔ r[c] byte i: four rounds of interleaves, each doubling the width of what
// moves together (bytes, 2, 4, 8 bytes).
void transpose16x16_u8(__m128i r[16]) {
  __m128i t[16];
  for (int i = 0; i < 8; ++i) {  // t[2i], t[2i+1]: rows 2i, 2i+1 byte-interleaved, columns 0–7 / 8–15
    t[2 * i] = _mm_unpacklo_epi8(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm_unpackhi_epi8(r[2 * i], r[2 * i + 1]);
  }
  __m128i u[16];  // u[4g + q]: rows 4g..4g+3 of columns 4q..4q+3, 4 bytes per column
  for (int g = 0; g < 4; ++g)
    for (int h = 0; h < 2; ++h) {
      u[4 * g + 2 * h] = _mm_unpacklo_epi16(t[4 * g + h], t[4 * g + 2 + h]);
      u[4 * g + 2 * h + 1] = _mm_unpackhi_epi16(t[4 * g + h], t[4 * g + 2 + h]);
    }
  __m128i w[16];  // w[8e + 2q + k]: rows 8e..8e+7 of columns 4q + 2k, 4q + 2k + 1, 8 bytes per column
  for (int e = 0; e < 2; ++e)
    for (int q = 0; q < 4; ++q) {
      w[8 * e + 2 * q] = _mm_unpacklo_epi32(u[8 * e + q], u[8 * e + 4 + q]);
      w[8 * e + 2 * q + 1] = _mm_unpackhi_epi32(u[8 * e + q], u[8 * e + 4 + q]);
    }
  for (int c = 0; c < 8; ++c) {  // column 2c and 2c + 1: the two halves of the rows
    r[2 * c] = _mm_unpacklo_epi64(w[c], w[8 + c]);
    r[2 * c + 1] = _mm_unpackhi_epi64(w[c], w[8 + c]);
  }
}

// Keys quantised beforehand (kq [n][hd], scales sk) into the panels of pack_keys. With hd a
// multiple of 4, a panel's 16 keys × one 4-byte group are one masked gather (keys past n: 0);
// otherwise row by row through krow, which pads each row with zeros to hd4.
void pack_quantized_keys(const int8_t* kq, const float* sk, int64_t n, int64_t hd, const FusedS8Layout& l) {
  const int64_t G = l.hd4 / 4;
  std::memcpy(l.sk, sk, static_cast<size_t>(n) * sizeof(float));
  for (int64_t j = n; j < l.nk16; ++j) l.sk[j] = 0.0f;
  if (hd % 4 == 0) {
    const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    const __m512i rows = _mm512_mullo_epi32(lane, _mm512_set1_epi32(static_cast<int32_t>(hd)));
    for (int64_t p = 0; p < l.nk16 / 16; ++p) {
      const __mmask16 live = mask16(n - 16 * p);
      const int8_t* base = kq + 16 * p * hd;
      for (int64_t g = 0; g < G; ++g)
        _mm512_store_si512(l.kp + (p * G + g) * 64,
                           _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), live, rows, base + 4 * g, 1));
    }
  } else {
    std::memset(l.kp, 0, static_cast<size_t>(l.nk16 * l.hd4));
    std::memset(l.krow, 0, static_cast<size_t>(l.hd4));
    for (int64_t j = 0; j < n; ++j) {
      std::memcpy(l.krow, kq + j * hd, static_cast<size_t>(hd));
      scatter_key_row(j, l);
    }
  }
  key_sums(l);
}

// Values quantised beforehand (vt [hd + 1][n], channel-major; scales sv) into the layout of
// pack_values, [n4/4][hd16][4 keys]: 16 channels × 4 keys are one masked gather of 4-byte
// groups (channels past hd: 0; bytes of keys past n masked to 0, as pack_values leaves them,
// although their probabilities are 0 too). The reads stay inside vt: the last group of
// channel hd − 1 ends in row hd, the ones row.
void pack_quantized_values(const int8_t* vt, const float* sv, int64_t n, int64_t hd, const FusedS8Layout& l) {
  for (int64_t d = 0; d < l.hd16; ++d) l.sv[d] = d < hd ? sv[d] : 0.0f;
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  const __m512i rows = _mm512_mullo_epi32(lane, _mm512_set1_epi32(static_cast<int32_t>(n)));
  const int64_t tail = n % 4;  // keys in the last, partial group
  const __m512i tail_bytes = _mm512_set1_epi32(tail == 0 ? -1 : static_cast<int32_t>((1u << (8 * tail)) - 1));
  for (int64_t d0 = 0; d0 < l.hd16; d0 += 16) {
    const __mmask16 md = mask16(hd - d0);
    const int8_t* base = vt + d0 * n;
    for (int64_t j = 0; j < l.nk4; j += 4) {
      __m512i g = _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), md, rows, base + j, 1);
      if (j + 4 > n) g = _mm512_and_si512(g, tail_bytes);
      _mm512_store_si512(l.vp + (j / 4 * l.hd16 + d0) * 4, g);
    }
  }
}

// --- Per block of queries and per tile ----------------------------------------------------

// The block's queries as u8 rows (q + 128; 128 past hd) at the block's scale, and deq = sq·sk.
void quantize_block(const KernelSet& ks, const float* q, int64_t ldq, int64_t m, int64_t hd, const FusedS8Layout& l) {
  const float sq = query_block_scale_s8(ks, q, ldq, m, hd, l.qs);
  pack_rows_s8(q, m, hd, l.hd4, ldq, 1.0f / sq, l.qu);
  const __m512 vsq = _mm512_set1_ps(sq);
  for (int64_t j = 0; j < l.nk16; j += 16) _mm512_store_ps(l.deq + j, _mm512_mul_ps(vsq, _mm512_load_ps(l.sk + j)));
}

// A tile row's exponentials exp(s − max) quantised as e·127 (the exponential of
// KernelSet::exp_probs_rows_f32, exp_probability_ps, and the u8 pack's rounding), 0 past nk;
// returns Σ pq. quantize_s8's NaN test and clamps are left out because they cannot fire:
// exp_probability_ps maps NaN to 2^-126 (its max_ps(t, −126) returns the second operand
// for NaN) and s − max ≤ 0 gives e ≤ 1, so e·127 is a number in [0, 127].
int32_t probabilities_row(const float* s, int64_t nk, int64_t nk4, float mx, uint8_t* pq) {
  const __m512 vm = _mm512_set1_ps(mx), e_inv = _mm512_set1_ps(1.0f / (1.0f / 127.0f));
  __m512i sum = _mm512_setzero_si512();
  int64_t j = 0;
  for (; j + 16 <= nk; j += 16) {  // whole vectors: no masks
    const __m512 e = exp_probability_ps(_mm512_sub_ps(_mm512_load_ps(s + j), vm));
    const __m512i p = _mm512_cvtps_epi32(_mm512_mul_ps(e, e_inv));
    sum = _mm512_add_epi32(sum, p);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(pq + j), _mm512_cvtepi32_epi8(p));
  }
  if (j < nk4) {  // the tail, up to the 4-key padding
    const __m512 e = _mm512_maskz_mov_ps(mask16(nk - j), exp_probability_ps(_mm512_sub_ps(_mm512_load_ps(s + j), vm)));
    const __m512i p = _mm512_cvtps_epi32(_mm512_mul_ps(e, e_inv));
    sum = _mm512_add_epi32(sum, p);
    _mm_mask_storeu_epi8(pq + j, mask16(nk4 - j), _mm512_cvtepi32_epi8(p));
  }
  return _mm512_reduce_add_epi32(sum);
}

void query_tile(const Tile& t, const uint8_t* qu, int mr, float* out, int64_t ldo);

// The maxima of the tile's MR score rows (lanes past nk count as −∞): per row one running
// maximum over its vectors in key order, as the scores were written (so that NaN scores meet
// max_ps's operands in the order they did when the maxima were kept in the score tiles); the
// rows side by side, so their chains overlap.
template <int MR>
void tile_row_max(const FusedS8Layout& l, int64_t nk, float* mx) {
  const __m512 neg_inf = _mm512_set1_ps(-INFINITY);
  __m512 m[MR];
#pragma GCC unroll 6
  for (int r = 0; r < MR; ++r) m[r] = neg_inf;
  for (int64_t j = 0; j < l.nk16; j += 16) {
    const bool whole = j + 16 <= nk;
    const __mmask16 live = mask16(nk - j);
#pragma GCC unroll 6
    for (int r = 0; r < MR; ++r) {
      const __m512 s = _mm512_load_ps(l.s + r * l.nk16 + j);
      m[r] = _mm512_max_ps(m[r], whole ? s : _mm512_mask_mov_ps(neg_inf, live, s));
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < MR; ++r) mx[r] = _mm512_reduce_max_ps(m[r]);
}
static_assert(kMR == 6, "row_max lists the tile's row counts");
void row_max(const FusedS8Layout& l, int mr, int64_t nk, float* mx) {
  switch (mr) {
    case 1: return tile_row_max<1>(l, nk, mx);
    case 2: return tile_row_max<2>(l, nk, mx);
    case 3: return tile_row_max<3>(l, nk, mx);
    case 4: return tile_row_max<4>(l, nk, mx);
    case 5: return tile_row_max<5>(l, nk, mx);
    default: return tile_row_max<6>(l, nk, mx);
  }
}

// Every block of queries over the packed keys and values of l.
void run_queries(const KernelSet& ks, const float* q, int64_t ldq, int64_t nq, int64_t nk, int64_t hd, float scale,
                 const FusedS8Layout& l, float* out, int64_t ldo) {
  const Tile t{&l, nk, hd, scale};
  for (int64_t b0 = 0; b0 < nq; b0 += kBlock) {
    const int64_t m = nq - b0 < kBlock ? nq - b0 : kBlock;
    quantize_block(ks, q + b0 * ldq, ldq, m, hd, l);
    for (int64_t r0 = 0; r0 < m; r0 += kMR) {
      const int mr = static_cast<int>(m - r0 < kMR ? m - r0 : kMR);
      query_tile(t, l.qu + r0 * l.hd4, mr, out + (b0 + r0) * ldo, ldo);
    }
  }
}

void query_tile(const Tile& t, const uint8_t* qu, int mr, float* out, int64_t ldo) {
  const FusedS8Layout& l = *t.l;
  const int64_t key_panels = l.nk16 / 16;
  for (int64_t p0 = 0; p0 < key_panels; p0 += kNV) {
    const int nv = static_cast<int>(key_panels - p0 < kNV ? key_panels - p0 : kNV);
    scores_fn(mr, nv)(t, qu, p0);
  }
  float mx[kMR];
  row_max(l, mr, t.nk, mx);
  int32_t psum[kMR];
  for (int r = 0; r < mr; ++r) psum[r] = probabilities_row(l.s + r * l.nk16, t.nk, l.nk4, mx[r], l.pq + r * l.nk4);
  const int64_t value_panels = l.hd16 / 16;
  for (int64_t p0 = 0; p0 < value_panels; p0 += kNV) {
    const int nv = static_cast<int>(value_panels - p0 < kNV ? value_panels - p0 : kNV);
    values_fn(mr, nv)(t, psum, p0, out, ldo);
  }
}

// With no keys or no channels every output is 0 (as the composite); true when so.
bool no_keys_zeros(int64_t nq, int64_t nk, int64_t hd, float* out, int64_t ldo) {
  if (nk != 0 && hd != 0) return false;
  for (int64_t r = 0; r < nq; ++r)
    for (int64_t d = 0; d < hd; ++d) out[r * ldo + d] = 0.0f;
  return true;
}

// The head's layout on the scratch, its start aligned up to 64 bytes (the size leaves room).
FusedS8Layout layout_on(void* scratch, int64_t nk, int64_t hd) {
  void* base = reinterpret_cast<void*>((reinterpret_cast<uintptr_t>(scratch) + 63) / 64 * 64);
  return fused_s8_layout(base, nk, hd, kBlock, kMR);
}

}  // namespace

void attention_s8(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                  int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                  int64_t ldo) {
  if (no_keys_zeros(nq, nk, hd, out, ldo)) return;
  const FusedS8Layout l = layout_on(scratch, nk, hd);
  pack_keys(k, ldk, nk, hd, l);
  pack_values(v, ldv, nk, hd, l);
  run_queries(ks, q, ldq, nq, nk, hd, scale, l, out, ldo);
}

// The same head over keys and values quantised by the caller (the decoder's masked
// attention): only their packing differs; bit-exact with attention_s8_prequantized_composite.
void attention_s8_prequantized(const KernelSet& ks, const float* q, int64_t ldq, int64_t nq, const int8_t* kq,
                               const float* sk, const int32_t*, const int8_t* vt, const float* sv, const int32_t*,
                               int64_t n, int64_t hd, float scale, bool prepare, void* scratch, float* out,
                               int64_t ldo) {
  if (no_keys_zeros(nq, n, hd, out, ldo)) return;
  const FusedS8Layout l = layout_on(scratch, n, hd);
  if (prepare) {
    pack_quantized_keys(kq, sk, n, hd, l);
    pack_quantized_values(vt, sv, n, hd, l);
  }
  run_queries(ks, q, ldq, nq, n, hd, scale, l, out, ldo);
}

// ref::quantize_value_channels_s8 into Vᵀ (vt [hd][nk], sj 1, sd nk), bit-exact: 16 channels
// at a time, their values quantised 16 keys at a time and transposed in registers.
void quantize_value_channels_t_s8(const float* v, int64_t ldv, int64_t nk, int64_t hd, int8_t* vt, float* sv) {
  for (int64_t d0 = 0; d0 < hd; d0 += 16) {
    const __mmask16 md = mask16(hd - d0);
    const int64_t nd = hd - d0 < 16 ? hd - d0 : 16;
    const __m512 inv = value_channel_inverses(v, ldv, nk, d0, md, sv);
    for (int64_t j0 = 0; j0 < nk; j0 += 16) {
      __m128i r[16];
      for (int64_t i = 0; i < 16; ++i) r[i] = j0 + i < nk ? quant16(v + (j0 + i) * ldv + d0, inv, md) : _mm_setzero_si128();
      transpose16x16_u8(r);
      const __mmask16 mj = mask16(nk - j0);
      for (int64_t d = 0; d < nd; ++d) _mm_mask_storeu_epi8(vt + (d0 + d) * nk + j0, mj, r[d]);
    }
  }
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
