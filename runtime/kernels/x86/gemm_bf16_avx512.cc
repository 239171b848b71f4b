// The native bf16 Linear on AVX-512 BF16 (vdpbf16ps), and the per-CPU choice between it
// and the widening tile of gemm_avx512.cc (avx512::linear_bf16_widen). Both compute
// ref::linear_bf16 (runtime/kernels/ref/gemm.h): the input rounded to bf16 (RNE,
// vcvtne2ps2bf16), bf16 × bf16 products, fp32 sums.
//
// vdpbf16ps: acc[i] += a[2i]·b[2i] + a[2i+1]·b[2i+1], one fp32 lane per bf16 pair. A
// bf16 × bf16 product is exact in fp32, so the result differs from the reference only by
// the order of the fp32 sums — except that the instruction always runs with DAZ and FTZ
// (Intel SDM: denormal bf16 inputs count as zero, denormal results are flushed; MXCSR is
// neither read nor written). The widening tile keeps denormals (the runtime never sets
// MXCSR.DAZ/FTZ). The difference per output is at most Σ_k 1.2e-38·(|x_k| + |w_k|) over
// the denormal operands, plus 1.2e-38 per flushed partial sum: below the unit tests'
// absolute floor (1e-7) for any |x|, |w| < 1e30. NaN and ±Inf propagate as in fp32
// arithmetic (Inf·0 = NaN): same classes as the reference. docs/quantization.md.
//
// Scheme: the input is packed per 64-row chunk into 16-row panels of bf16 pairs,
// [K2][16][2] (K2 = ⌈K/2⌉, an odd K padded with a zero), one zmm per pair index; the
// weights stay row-major bf16 as the model file stores them, and one weight PAIR (32 bits)
// of one output row is broadcast per vdpbf16ps, so a lane is an input row, as in the fp32
// and int8 tiles. The tile is 2 panels × 12 channels (2 input loads and 12 broadcasts per
// 24 vdpbf16ps, 24 fp32 accumulators), 1 × 12 for an odd last panel. The int8 kernel's
// 4 × 6 tile for full chunks measured 8 % slower here (173 against 188 G multiply-adds/s at
// the fc1 shape, one thread): its 4-panel input (49 KB at K = 384) does not stay in L1,
// and it transposes 4 panels per 6 output channels in the epilogue.
#include "runtime/kernels/x86/avx512_common.h"
#include <x86intrin.h>

#include <cstring>

#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

namespace {

constexpr int kP = 16;  // rows per panel

inline int64_t panels(int64_t m) { return (m + kP - 1) / kP; }

// --- Input packing: [K2][16] 32-bit bf16 pairs per panel ---------------------------------

// Per row, 32 inputs become 16 pairs (vcvtne2ps2bf16: element 2j in the low half of dword
// j, as vdpbf16ps reads it); 16 rows × 16 pairs are then transposed like fp32, so dword
// vector j holds pair j of all 16 rows. Masked loads zero the K tail and the rows past mc.
void pack_bf16(const float* x, int64_t mc, int64_t K, int64_t ldx, uint32_t* pk) {
  const int64_t K2 = (K + 1) / 2;
  for (int64_t p = 0; p < panels(mc); ++p) {
    uint32_t* dst = pk + p * K2 * kP;
    const int64_t rows = mc - p * kP < kP ? mc - p * kP : kP;
    const float* src = x + p * kP * ldx;
    for (int64_t k0 = 0; k0 < K; k0 += 32) {
      const __mmask16 lo = mask16(K - k0), hi = mask16(K - k0 - 16);
      __m512 r[16];
      for (int i = 0; i < 16; ++i) {
        if (i >= rows) {
          r[i] = _mm512_setzero_ps();
          continue;
        }
        const float* s = src + i * ldx + k0;
        const __m512bh b = _mm512_cvtne2ps_pbh(_mm512_maskz_loadu_ps(hi, s + 16), _mm512_maskz_loadu_ps(lo, s));
        r[i] = _mm512_castsi512_ps((__m512i)b);
      }
      transpose16(r);
      const int64_t n = K2 - k0 / 2 < 16 ? K2 - k0 / 2 : 16;
      for (int64_t j = 0; j < n; ++j) _mm512_store_ps(dst + (k0 / 2 + j) * kP, r[j]);
    }
  }
}

// --- The vdpbf16ps tile -------------------------------------------------------------------

// Weight pair g of a row as 32 bits; for an odd K the last pair has only its low half
// (the high half 0, never the next row's first weight: 0·Inf would be NaN).
inline uint32_t weight_pair(const uint16_t* row, int64_t g, int64_t K) {
  uint32_t v = 0;
  std::memcpy(&v, row + 2 * g, 2 * g + 2 <= K ? 4 : 2);
  return v;
}

// NP panels × NR channels of fp32 accumulators (lanes = rows). Weight rows are NR
// consecutive rows from w0 (kStrided: a few base pointers and the row stride K keep the
// addressing in registers) or, for the last tile of N, the row pointers wr[]. Every c[]
// index is a compile-time constant after unrolling, so the accumulators stay in registers.
template <int NP, int NR, bool kStrided>
void tile_dot(const uint32_t* pk, int64_t K2, int64_t K, const uint16_t* w0, const uint16_t* const* wr, __m512* out) {
  static_assert(NP * NR <= 24, "24 accumulators + NP inputs + a broadcast fit the 32 zmm");
  constexpr int kRowsPerBase = NR % 4 == 0 ? 4 : 3;
  __m512 c[NP * NR];
#pragma GCC unroll 24
  for (int i = 0; i < NP * NR; ++i) c[i] = _mm512_setzero_ps();
  const uint16_t* rb[NR / kRowsPerBase];
  for (int b = 0; b < NR / kRowsPerBase; ++b) rb[b] = w0 + b * kRowsPerBase * K;
  auto row = [&](int j) { return kStrided ? rb[j / kRowsPerBase] + (j % kRowsPerBase) * K : wr[j]; };
  const int64_t G = K / 2;  // full pairs; an odd K leaves one half pair
  for (int64_t g = 0; g < K2; ++g) {
    __m512bh xv[NP];
#pragma GCC unroll 4
    for (int p = 0; p < NP; ++p) xv[p] = (__m512bh)_mm512_load_si512(pk + (p * K2 + g) * kP);
#pragma GCC unroll 12
    for (int j = 0; j < NR; ++j) {
      uint32_t q;
      if (g < G) std::memcpy(&q, row(j) + 2 * g, 4);
      else q = weight_pair(row(j), g, K);
      const __m512bh b = (__m512bh)_mm512_set1_epi32(static_cast<int>(q));
#pragma GCC unroll 4
      for (int p = 0; p < NP; ++p) c[p * NR + j] = _mm512_dpbf16_ps(c[p * NR + j], xv[p], b);
    }
  }
#pragma GCC unroll 24
  for (int i = 0; i < NP * NR; ++i) out[i] = c[i];
}

// Bias, ReLU, then per panel a 16×16 transpose (channels past nr are zero) and one masked
// store per row: y[m][n0 .. n0+nr).
template <int NP, int NR>
void store_dot(__m512* acc, int nr, int64_t m0, int64_t mc, int64_t n0, const float* bias, Act act, float* y,
               int64_t ldy) {
  const __mmask16 cols = mask16(nr);
  for (int p = 0; p < NP; ++p) {
    __m512 r[16];
    for (int j = 0; j < 16; ++j) {
      r[j] = j < nr ? acc[p * NR + j] : _mm512_setzero_ps();
      if (j < nr && bias) r[j] = _mm512_add_ps(r[j], _mm512_set1_ps(bias[n0 + j]));
      if (act == Act::kRelu) r[j] = _mm512_max_ps(r[j], _mm512_setzero_ps());  // = (x > 0 ? x : 0)
    }
    transpose16(r);
    for (int i = 0; i < 16; ++i) {
      const int64_t m = m0 + p * kP + i;
      if (m >= mc) break;
      _mm512_mask_storeu_ps(y + m * ldy + n0, cols, r[i]);
    }
  }
}

// All N for NP panels starting at panel p0 of the packed chunk, NR channels at a time.
template <int NP, int NR>
void strip_dot(const uint32_t* pk, int64_t K2, int64_t K, int64_t p0, int64_t mc, const uint16_t* w,
               const float* bias, int64_t N, float* y, int64_t ldy, Act act) {
  const uint32_t* a = pk + p0 * K2 * kP;
  for (int64_t n0 = 0; n0 < N; n0 += NR) {
    const int nr = N - n0 < NR ? static_cast<int>(N - n0) : NR;
    __m512 acc[NP * NR];
    if (nr == NR) {
      tile_dot<NP, NR, true>(a, K2, K, w + n0 * K, nullptr, acc);
    } else {
      const uint16_t* wr[NR];
      for (int j = 0; j < NR; ++j) wr[j] = w + (n0 + (j < nr ? j : nr - 1)) * K;  // repeat the last row
      tile_dot<NP, NR, false>(a, K2, K, nullptr, wr, acc);
    }
    store_dot<NP, NR>(acc, nr, p0 * kP, mc, n0, bias, act, y, ldy);
  }
}

}  // namespace

void linear_bf16_dot(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias,
                     int64_t N, float* y, int64_t ldy, Act act, void* pack) {
  uint32_t* pk = static_cast<uint32_t*>(pack);  // 64 rows × K2 pairs × 4 bytes ≤ linear_pack_bytes(K)
  const int64_t K2 = (K + 1) / 2;
  for (int64_t c0 = 0; c0 < M; c0 += kLinearChunkM) {
    const int64_t mc = M - c0 < kLinearChunkM ? M - c0 : kLinearChunkM;
    pack_bf16(x + c0 * ldx, mc, K, ldx, pk);
    float* yc = y + c0 * ldy;
    const int64_t np = panels(mc);
    int64_t p = 0;
    for (; np - p >= 2; p += 2) strip_dot<2, 12>(pk, K2, K, p, mc, w, bias, N, yc, ldy, act);
    if (np - p == 1) strip_dot<1, 12>(pk, K2, K, p, mc, w, bias, N, yc, ldy, act);
  }
}

// --- Choosing the tile per CPU ------------------------------------------------------------

namespace {

// TSC ticks for `iters` rounds of 24 independent vdpbf16ps (kDot) or vfmadd231ps zmm on
// constant operands: the issue rate, as the peak probe of dt-bench measures it (24 chains
// cover a latency of 12 cycles at 2 per cycle). The loop is one asm block on fixed
// registers (zmm0-23 accumulators, zmm24/25 operands), so nothing is folded or spilled.
#define DT_OP4(op, a, b, c, d)                                                                      \
  op " %%zmm24, %%zmm25, %%zmm" #a "\n\t" op " %%zmm24, %%zmm25, %%zmm" #b "\n\t" op              \
     " %%zmm24, %%zmm25, %%zmm" #c "\n\t" op " %%zmm24, %%zmm25, %%zmm" #d "\n\t"
#define DT_OP24(op)                                                                                 \
  DT_OP4(op, 0, 1, 2, 3) DT_OP4(op, 4, 5, 6, 7) DT_OP4(op, 8, 9, 10, 11) DT_OP4(op, 12, 13, 14, 15) \
  DT_OP4(op, 16, 17, 18, 19) DT_OP4(op, 20, 21, 22, 23)
#define DT_RATE_LOOP(op)                                                                            \
  asm volatile(                                                                                     \
      "vmovaps %1, %%zmm24\n\tvmovaps %1, %%zmm25\n\t"                                             \
      "vpxord %%zmm0, %%zmm0, %%zmm0\n\tvmovaps %%zmm0, %%zmm1\n\tvmovaps %%zmm0, %%zmm2\n\t"         \
      "vmovaps %%zmm0, %%zmm3\n\tvmovaps %%zmm0, %%zmm4\n\tvmovaps %%zmm0, %%zmm5\n\t"               \
      "vmovaps %%zmm0, %%zmm6\n\tvmovaps %%zmm0, %%zmm7\n\tvmovaps %%zmm0, %%zmm8\n\t"               \
      "vmovaps %%zmm0, %%zmm9\n\tvmovaps %%zmm0, %%zmm10\n\tvmovaps %%zmm0, %%zmm11\n\t"             \
      "vmovaps %%zmm0, %%zmm12\n\tvmovaps %%zmm0, %%zmm13\n\tvmovaps %%zmm0, %%zmm14\n\t"            \
      "vmovaps %%zmm0, %%zmm15\n\tvmovaps %%zmm0, %%zmm16\n\tvmovaps %%zmm0, %%zmm17\n\t"            \
      "vmovaps %%zmm0, %%zmm18\n\tvmovaps %%zmm0, %%zmm19\n\tvmovaps %%zmm0, %%zmm20\n\t"            \
      "vmovaps %%zmm0, %%zmm21\n\tvmovaps %%zmm0, %%zmm22\n\tvmovaps %%zmm0, %%zmm23\n\t"            \
      "1:\n\t" DT_OP24(op) "dec %0\n\tjnz 1b\n\t"                                                   \
      : "+r"(n)                                                                                     \
      : "v"(a)                                                                                      \
      : "zmm0", "zmm1", "zmm2", "zmm3", "zmm4", "zmm5", "zmm6", "zmm7", "zmm8", "zmm9", "zmm10",     \
        "zmm11", "zmm12", "zmm13", "zmm14", "zmm15", "zmm16", "zmm17", "zmm18", "zmm19", "zmm20",   \
        "zmm21", "zmm22", "zmm23", "zmm24", "zmm25", "cc")

template <bool kDot>
uint64_t rate_ticks(int iters) {
  int64_t n = iters > 0 ? iters : 1;
  const __m512 a = _mm512_set1_ps(1e-3f);  // small: no overflow, no denormal
  _mm_lfence();
  const uint64_t t0 = __rdtsc();
  if (kDot) DT_RATE_LOOP("vdpbf16ps");
  else DT_RATE_LOOP("vfmadd231ps");
  _mm_lfence();
  return __rdtsc() - t0;
}
#undef DT_RATE_LOOP
#undef DT_OP24
#undef DT_OP4

// Bf16Tile::kAuto (0): not chosen yet. Read and written with relaxed atomics (the choice is
// one word; a race between two first calls only measures twice).
int g_tile = 0;

Bf16Tile measure_tile() {
  constexpr int kIters = 64;  // 1536 instructions ≈ 800 cycles each at 2 per cycle
  uint64_t dot = ~0ull, fma = ~0ull;
  rate_ticks<true>(kIters);  // warm-up: the 512-bit units, the frequency licence on Intel
  rate_ticks<false>(kIters);
  for (int rep = 0; rep < 3; ++rep) {  // the fastest of interleaved runs: a preemption only slows one
    const uint64_t d = rate_ticks<true>(kIters), f = rate_ticks<false>(kIters);
    dot = d < dot ? d : dot;
    fma = f < fma ? f : fma;
  }
  // A vdpbf16ps does 32 multiply-adds, an FMA 16. Where it issues at the FMA rate (Zen 4,
  // Zen 5: dot ≈ fma) the native tile does twice the work per instruction; where it issues
  // at half the rate (the Intel host of docs/performance.md: dot ≈ 2·fma) both tiles have
  // the same multiply-add peak and the widening tile, proven there, stays. 1.5 splits them.
  return 2 * dot < 3 * fma ? Bf16Tile::kDot : Bf16Tile::kWiden;
}

}  // namespace

Bf16Tile bf16_tile() {
  int t = __atomic_load_n(&g_tile, __ATOMIC_RELAXED);
  if (t == static_cast<int>(Bf16Tile::kAuto)) {
    t = static_cast<int>(measure_tile());
    __atomic_store_n(&g_tile, t, __ATOMIC_RELAXED);
  }
  return static_cast<Bf16Tile>(t);
}

void set_bf16_tile(Bf16Tile t) { __atomic_store_n(&g_tile, static_cast<int>(t), __ATOMIC_RELAXED); }

void linear_bf16(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias, int64_t N,
                 float* y, int64_t ldy, Act act, void* pack) {
  if (bf16_tile() == Bf16Tile::kDot) linear_bf16_dot(x, M, K, ldx, w, bias, N, y, ldy, act, pack);
  else linear_bf16_widen(x, M, K, ldx, w, bias, N, y, ldy, act, pack);
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
