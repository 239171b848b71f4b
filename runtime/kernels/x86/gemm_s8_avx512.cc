// AVX-512 VNNI int8 Linear (vpdpbusd) and the per-row int8 quantiser. Bit-exact with the
// scalar references of runtime/kernels/ref/gemm.h (tests/unit/gemm_simd_test.cc,
// kernel_branches_test.cc): int32 core, then the same fp32 epilogue per output.
//
// Scheme (docs/performance.md, "How the Linear kernels work"): per block of kMB input rows
// the input is quantised once into u8 rows [kMB][K4] (q + 128, K padded to K4 with q = 0),
// and per column of kNT = 48 output channels the row-major weights are repacked into the
// VNNI layout [K4/4][16 channels][4 k] (units of 16 rows × 64 k: lane loads from the rows
// and an in-lane 4×4 transpose), both in the call's pack scratch; the model's weights stay
// as the file stores them. The weights are then the vector operand (lanes = output
// channels) and 4 input bytes of one row the broadcast: a register tile is kMR rows × kNV
// vectors (8 × 48 channels, 24 accumulators), per group of 4 k 3 weight loads and 8
// broadcasts from memory for 24 vpdpbusd. Lanes are channels, so the epilogue (subtract
// 128·Σw, convert, fma with deq and bias, ReLU, requantise) loads deq / wsum / bias as
// vectors and stores whole rows: no transpose. u8×s8: Σ(q+128)·w = Σq·w + 128·Σw.
#include "runtime/kernels/x86/avx512_common.h"

#include <cstring>

#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

namespace {

constexpr int kMR = 8;     // input rows per register tile (the broadcasts)
constexpr int kNV = 3;     // weight vectors (16 output channels each) per register tile
constexpr int kNT = 16 * kNV;
constexpr int64_t kMB = 4 * kLinearChunkM;  // input rows quantised per block
// The block's rows and one column of tile weights fit in the scratch the planner gives
// every Linear: kMB·K4 + kNT·K4 bytes.
static_assert(kMB + kNT <= (kLinearChunkM + 16) * static_cast<int64_t>(sizeof(float)),
              "the int8 blocks must fit kern::linear_pack_bytes(K)");

inline __mmask64 mask64(int64_t left) {
  return left >= 64 ? ~static_cast<__mmask64>(0) : (left > 0 ? (static_cast<__mmask64>(1) << left) - 1 : 0);
}


// --- Packing ---------------------------------------------------------------------------

// In-register transpose of a 16×16 matrix of 32-bit elements (unpack, 128-bit lane shuffles).
__attribute__((always_inline)) inline void transpose16x16_epi32(__m512i* r) {
  __m512i t[16];
#pragma GCC unroll 8
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_epi32(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_epi32(r[2 * i], r[2 * i + 1]);
  }
#pragma GCC unroll 4
  for (int i = 0; i < 4; ++i) {
    r[4 * i] = _mm512_unpacklo_epi64(t[4 * i], t[4 * i + 2]);
    r[4 * i + 1] = _mm512_unpackhi_epi64(t[4 * i], t[4 * i + 2]);
    r[4 * i + 2] = _mm512_unpacklo_epi64(t[4 * i + 1], t[4 * i + 3]);
    r[4 * i + 3] = _mm512_unpackhi_epi64(t[4 * i + 1], t[4 * i + 3]);
  }
  for (int h = 0; h < 2; ++h)
  #pragma GCC unroll 4
  for (int i = 0; i < 4; ++i) {
      t[8 * h + i] = _mm512_shuffle_i32x4(r[8 * h + i], r[8 * h + 4 + i], 0x88);
      t[8 * h + 4 + i] = _mm512_shuffle_i32x4(r[8 * h + i], r[8 * h + 4 + i], 0xdd);
    }
#pragma GCC unroll 8
  for (int i = 0; i < 8; ++i) {
    r[i] = _mm512_shuffle_i32x4(t[i], t[8 + i], 0x88);
    r[8 + i] = _mm512_shuffle_i32x4(t[i], t[8 + i], 0xdd);
  }
}

// One register tile's weights, channels n0 .. n0 + nc (nc ≤ kNT), as [G][nv][16][4]: group
// g of vector v at dst + (g·nv + v)·64, so the tile streams one pointer. Channels past nc
// and k past K are 0 (they add nothing; their outputs are never stored).
// 16 rows × 64 bytes (K apart) → 16 vectors of [16 channels][4 k], group j at dst + j·NV·64.
// Vector S(p, b) takes its 128-bit lane a from row 4a + b at byte 16p (one load and three
// lane inserts from memory, no cross-lane shuffles); the 4×4 in-lane transpose of S(p, 0..3)
// then gives groups 4p .. 4p + 3: 32 unpacks instead of 64 shuffles.
template <int NV>
__attribute__((always_inline)) inline void transpose_unit_loads(const int8_t* src, int64_t K, int8_t* dst) {
#pragma GCC unroll 4
  for (int p = 0; p < 4; ++p) {
    __m512i S[4];
#pragma GCC unroll 4
    for (int b = 0; b < 4; ++b) {
      const int8_t* r0 = src + b * K + 16 * p;
      __m512i v = _mm512_castsi128_si512(_mm_loadu_si128(reinterpret_cast<const __m128i*>(r0)));
      v = _mm512_inserti32x4(v, _mm_loadu_si128(reinterpret_cast<const __m128i*>(r0 + 4 * K)), 1);
      v = _mm512_inserti32x4(v, _mm_loadu_si128(reinterpret_cast<const __m128i*>(r0 + 8 * K)), 2);
      S[b] = _mm512_inserti32x4(v, _mm_loadu_si128(reinterpret_cast<const __m128i*>(r0 + 12 * K)), 3);
    }
    const __m512i t0 = _mm512_unpacklo_epi32(S[0], S[1]), t1 = _mm512_unpackhi_epi32(S[0], S[1]);
    const __m512i t2 = _mm512_unpacklo_epi32(S[2], S[3]), t3 = _mm512_unpackhi_epi32(S[2], S[3]);
    int8_t* d = dst + 4 * p * NV * 64;
    _mm512_store_si512(d, _mm512_unpacklo_epi64(t0, t2));
    _mm512_store_si512(d + NV * 64, _mm512_unpackhi_epi64(t0, t2));
    _mm512_store_si512(d + 2 * NV * 64, _mm512_unpacklo_epi64(t1, t3));
    _mm512_store_si512(d + 3 * NV * 64, _mm512_unpackhi_epi64(t1, t3));
  }
}

// NV a template argument: the 16 store offsets are then constants.
template <int NV>
void pack_weights_nv(const int8_t* w, int64_t K, int64_t G, int64_t nc, int8_t* dst) {
  for (int v = 0; v < NV; ++v) {
    const int64_t rows = nc - 16 * v < 16 ? nc - 16 * v : 16;
    const int8_t* src = w + 16 * v * K;
    for (int64_t k0 = 0; k0 < K; k0 += 64) {
      if (rows == 16 && K - k0 >= 64) {  // a whole unit: the cross-lane half of the transpose in the loads
        transpose_unit_loads<NV>(src + k0, K, dst + (k0 / 4 * NV + v) * 64);
        continue;
      }
      const __mmask64 mk = mask64(K - k0);
      // Fully unrolled and branch-free (rows past nc load nothing through a zero mask), so
      // r[] stays in registers through the transpose.
      __m512i r[16];
#pragma GCC unroll 16
      for (int i = 0; i < 16; ++i) r[i] = _mm512_maskz_loadu_epi8(i < rows ? mk : 0, src + i * K + k0);
      transpose16x16_epi32(r);  // r[j] = group k0/4 + j of the 16 channels
      const int64_t g0 = k0 / 4;
      int8_t* d = dst + (g0 * NV + v) * 64;
      if (G - g0 >= 16) {
#pragma GCC unroll 16
        for (int j = 0; j < 16; ++j) _mm512_store_si512(d + j * NV * 64, r[j]);
      } else {
        for (int64_t j = 0; j < G - g0; ++j) _mm512_store_si512(d + j * NV * 64, r[j]);
      }
    }
  }
}
void pack_tile_weights(const int8_t* w, int64_t K, int64_t G, int64_t nc, int nv, int8_t* dst) {
  static_assert(kNV == 3, "one pack_weights_nv per vector count");
  if (nv == 3) pack_weights_nv<3>(w, K, G, nc, dst);
  else if (nv == 2) pack_weights_nv<2>(w, K, G, nc, dst);
  else pack_weights_nv<1>(w, K, G, nc, dst);
}

// --- Register tile and epilogue --------------------------------------------------------

struct Out {
  const float* deq;
  const int32_t* wsum;
  const float* bias;  // may be null
  float* y;           // fp32 out (when yq is null)
  int8_t* yq;         // int8 out, quantize_s8(·, out_inv)
  int64_t ldy;
  float out_inv;
  Act act;
};

// What a tile asks the memory system for before its compute, so that the misses overlap
// with vpdpbusd work instead of stalling the packing and the epilogue (measured: each of
// them otherwise waits on memory): its share of the next column's raw weights, in the
// first column the next tile's input rows (quantised just before that tile), and for
// writing the output lines its own epilogue stores.
struct Prefetch {
  const char* w_next;  // this tile's part of the next column's weights
  int64_t w_bytes;
  const float* x_next;  // the next tile's input rows, or null
  int x_rows;
  int64_t ldx, K;

  // Always inlined: as a call GCC's IPA finds it free of side effects (prefetches do not
  // count) and deletes it.
  __attribute__((always_inline)) void issue(int64_t m0, int mr, int64_t n0, int64_t nc, const Out& o) const {
    for (int64_t i = 0; i < w_bytes; i += 64) _mm_prefetch(w_next + i, _MM_HINT_T0);
    for (int r = 0; r < x_rows; ++r) {
      const char* row = reinterpret_cast<const char*>(x_next + r * ldx);
      for (int64_t i = 0; i < K * static_cast<int64_t>(sizeof(float)); i += 64) _mm_prefetch(row + i, _MM_HINT_T0);
      _mm_prefetch(row + K * static_cast<int64_t>(sizeof(float)) - 1, _MM_HINT_T0);
    }
    for (int r = 0; r < mr; ++r) {
      const char* row = o.yq ? reinterpret_cast<const char*>(o.yq + (m0 + r) * o.ldy + n0)
                             : reinterpret_cast<const char*>(o.y + (m0 + r) * o.ldy + n0);
      const int64_t len = o.yq ? nc : nc * static_cast<int64_t>(sizeof(float));
      for (int64_t i = 0; i < len; i += 64) _mm_prefetch(row + i, _MM_HINT_ET0);
      _mm_prefetch(row + len - 1, _MM_HINT_ET0);
    }
  }
};

// The epilogue of a tile, per vector of 16 channels (channels n0 .. n0 + nc, rows m0 ..
// m0 + mr): y = act(fma(float(acc − 128·Σw), deq, bias)), stored as fp32 or requantised.
__attribute__((always_inline)) inline void store_tile(const __m512i* c, int mr, int nv, int64_t m0, int64_t n0,
                                                      int64_t nc, const Out& o) {
  for (int v = 0; v < nv; ++v) {
    const int64_t n = n0 + 16 * v;
    const __mmask16 mk = mask16(nc - 16 * v);
    const __m512i w128 = _mm512_slli_epi32(_mm512_maskz_loadu_epi32(mk, o.wsum + n), 7);
    const __m512 deq = _mm512_maskz_loadu_ps(mk, o.deq + n);
    const __m512 bias = o.bias ? _mm512_maskz_loadu_ps(mk, o.bias + n) : _mm512_setzero_ps();
    for (int r = 0; r < mr; ++r) {
      __m512 y = _mm512_fmadd_ps(_mm512_cvtepi32_ps(_mm512_sub_epi32(c[r * nv + v], w128)), deq, bias);
      if (o.act == Act::kRelu) y = _mm512_max_ps(y, _mm512_setzero_ps());  // = (y > 0 ? y : 0), NaN → 0
      const int64_t m = m0 + r;
      if (o.yq)
        _mm_mask_storeu_epi8(o.yq + m * o.ldy + n, mk, quant16v(_mm512_mul_ps(y, _mm512_set1_ps(o.out_inv))));
      else
        _mm512_mask_storeu_ps(o.y + m * o.ldy + n, mk, y);
    }
  }
}

// MR rows (u8, K4 apart from a) × NV weight vectors (bw, [G][NV][16][4]) accumulated over
// all G groups in registers, then the epilogue. Every accumulator index is a compile-time
// constant and the sums leave the registers once, after the loop (an epilogue on c itself
// made GCC keep c in memory and store it every group).
template <int MR, int NV>
void tile_s8(const uint8_t* a, int64_t K4, const int8_t* bw, int64_t G, int64_t m0, int64_t n0, int64_t nc,
             const Out& o, const Prefetch& pf) {
  pf.issue(m0, MR, n0, nc, o);
  __m512i c[MR * NV];
#pragma GCC unroll 24
  for (int i = 0; i < MR * NV; ++i) c[i] = _mm512_setzero_si512();
  for (int64_t g = 0; g < G; ++g) {
    __m512i b[NV];
#pragma GCC unroll 3
    for (int v = 0; v < NV; ++v) b[v] = _mm512_load_si512(bw + (g * NV + v) * 64);
#pragma GCC unroll 8
    for (int r = 0; r < MR; ++r) {
      int32_t q;
      std::memcpy(&q, a + r * K4 + 4 * g, 4);
      const __m512i x = _mm512_set1_epi32(q);
#pragma GCC unroll 3
      for (int v = 0; v < NV; ++v) c[r * NV + v] = _mm512_dpbusd_epi32(c[r * NV + v], x, b[v]);
    }
  }
  __m512i out[MR * NV];
#pragma GCC unroll 24
  for (int i = 0; i < MR * NV; ++i) out[i] = c[i];
  store_tile(out, MR, NV, m0, n0, nc, o);
}

using TileFn = void (*)(const uint8_t*, int64_t, const int8_t*, int64_t, int64_t, int64_t, int64_t, const Out&,
                        const Prefetch&);

template <int NV>
TileFn tile_for_rows(int mr) {
  switch (mr) {
    case 1: return tile_s8<1, NV>;
    case 2: return tile_s8<2, NV>;
    case 3: return tile_s8<3, NV>;
    case 4: return tile_s8<4, NV>;
    case 5: return tile_s8<5, NV>;
    case 6: return tile_s8<6, NV>;
    case 7: return tile_s8<7, NV>;
    default: return tile_s8<8, NV>;
  }
}
static_assert(kMR == 8 && kNV == 3, "tile_for_rows / tile_fn list the tile shapes");

TileFn tile_fn(int mr, int nv) {
  return nv == 3 ? tile_for_rows<3>(mr) : nv == 2 ? tile_for_rows<2>(mr) : tile_for_rows<1>(mr);
}

}  // namespace

// Per-row symmetric int8 (ref::quantize_rows_s8, bit-exact): max|x| with NaN ignored
// (max_ps returns its second operand when the first is NaN), then quant16. Sixteen rows at
// a time find their maxima together (row_abs_max16: one fold of 16 vectors instead of a
// horizontal reduction per row, which dominated rows as short as an attention head's 64).
void quantize_rows_s8(const float* x, int64_t rows, int64_t n, int64_t ldx, int8_t* q, int64_t ldq, float* scale) {
  for (int64_t r0 = 0; r0 < rows; r0 += 16) {
    const int64_t nr = rows - r0 < 16 ? rows - r0 : 16;
    const __m512 mx = row_abs_max16(x + r0 * ldx, nr, n, ldx);
    const S8Scales s = s8_scales(mx);
    _mm512_mask_storeu_ps(scale + r0, mask16(nr), s.scale);
    if (!q) continue;
    alignas(64) float inv[16];  // 1 / scale, 0 for a row whose maximum is 0
    _mm512_store_ps(inv, s.inv);
    for (int64_t r = 0; r < nr; ++r) {
      const float* xr = x + (r0 + r) * ldx;
      int8_t* qr = q + (r0 + r) * ldq;
      const __m512 vinv = _mm512_set1_ps(inv[r]);
      for (int64_t i = 0; i < n; i += 16)
        _mm_mask_storeu_epi8(qr + i, mask16(n - i), quant16(xr + i, vinv, mask16(n - i)));
    }
  }
}

namespace {

// Blocks of kMB input rows, each quantised once, while the first column of tiles runs
// (tile by tile, the next tile's rows prefetched); columns of kNT output channels, each
// repacked once per block (prefetched during the previous column) unless `packed` holds
// them already (pack_weights_s8). Within a column the rows run fastest, so its weights
// (kNT·K4 bytes) stay in L1 while the block streams past.
void linear_s8_blocks(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w,
                      const int8_t* packed, const Out& o, int64_t N, void* pack) {
  const int64_t K4 = (K + 3) / 4 * 4, G = K4 / 4;
  uint8_t* rows = static_cast<uint8_t*>(pack);                 // [kMB][K4]
  int8_t* col_buf = reinterpret_cast<int8_t*>(rows + kMB * K4);  // [G][nv][16][4], 64-byte aligned
  const float inv = 1.0f / in_scale;
  for (int64_t mb0 = 0; mb0 < M; mb0 += kMB) {
    const int64_t mb = M - mb0 < kMB ? M - mb0 : kMB;
    const int64_t tiles = (mb + kMR - 1) / kMR;
    for (int64_t n0 = 0; n0 < N; n0 += kNT) {
      const int64_t nc = N - n0 < kNT ? N - n0 : kNT;
      const int nv = static_cast<int>((nc + 15) / 16);
      const int64_t next_nc = N - n0 - nc < kNT ? N - n0 - nc : kNT;
      const int8_t* col = packed ? packed + n0 * K4 : col_buf;
      const char* next;  // the next column's weights, in the layout this call reads
      int64_t next_bytes;
      if (packed) {
        next = reinterpret_cast<const char*>(packed + (n0 + nc) * K4);
        next_bytes = (next_nc + 15) / 16 * 16 * K4;
      } else {
        pack_tile_weights(w + n0 * K, K, G, nc, nv, col_buf);
        next = reinterpret_cast<const char*>(w + (n0 + nc) * K);
        next_bytes = next_nc * K;
      }
      const int64_t share = (next_bytes + tiles - 1) / tiles;
      for (int64_t m0 = 0, t = 0; m0 < mb; m0 += kMR, ++t) {
        const int mr = mb - m0 < kMR ? static_cast<int>(mb - m0) : kMR;
        const bool first = n0 == 0;
        if (first) pack_rows_s8(x + (mb0 + m0) * ldx, mr, K, K4, ldx, inv, rows + m0 * K4);
        const int64_t from = t * share < next_bytes ? t * share : next_bytes;
        const int64_t to = from + share < next_bytes ? from + share : next_bytes;
        const int64_t x_rows = first ? (mb - m0 - mr < kMR ? mb - m0 - mr : kMR) : 0;
        const float* x_next = x_rows ? x + (mb0 + m0 + mr) * ldx : nullptr;  // (no pointer past x's end)
        const Prefetch pf{next + from, to - from, x_next, static_cast<int>(x_rows), ldx, K};
        tile_fn(mr, nv)(rows + m0 * K4, K4, col, G, mb0 + m0, n0, nc, o, pf);
      }
    }
  }
}

}  // namespace

void linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w, const float* deq,
               const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy, Act act, int8_t* yq,
               float out_inv_scale, void* pack) {
  const Out o{deq, wsum, bias, y, yq, ldy, out_inv_scale, act};
  linear_s8_blocks(x, M, K, ldx, in_scale, w, nullptr, o, N, pack);
}

// The layout linear_s8 packs each column into, for the whole weight: column c (kNT output
// channels from n = c·kNT) at packed + n·K4, as [G][nv][16][4] (the tail column's channels
// padded to nv·16 with zeros), so it fits packed_weights_s8_bytes(K, N).
void pack_weights_s8(const int8_t* w, int64_t K, int64_t N, int64_t n0, int64_t n1, int8_t* packed) {
  static_assert(kNT == kS8PackColumns, "pack ranges start on a column of the tile");
  const int64_t K4 = (K + 3) / 4 * 4, G = K4 / 4;
  for (int64_t n = n0; n < n1 && n < N; n += kNT) {
    const int64_t nc = N - n < kNT ? N - n : kNT;
    pack_tile_weights(w + n * K, K, G, nc, static_cast<int>((nc + 15) / 16), packed + n * K4);
  }
}

void linear_s8_packed(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* packed,
                      const float* deq, const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy,
                      Act act, int8_t* yq, float out_inv_scale, void* pack) {
  const Out o{deq, wsum, bias, y, yq, ldy, out_inv_scale, act};
  linear_s8_blocks(x, M, K, ldx, in_scale, nullptr, packed, o, N, pack);
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
