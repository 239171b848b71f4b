// AVX-512 Linear kernels: fp32 (FMA), bf16 widened into the FMA tile (the vdpbf16ps tile
// is gemm_bf16_avx512.cc), and the plain product c = a·b used by attention (the int8 Linear
// is in gemm_s8_avx512.cc). They must match the scalar references of
// runtime/kernels/ref/gemm.h within the float tolerance of tests/unit/gemm_simd_test.cc.
//
// Scheme: the input x is packed per 64-row chunk into panels of 16 rows (fp32 [K][16]; the
// bf16 Linear uses the fp32 panel of bf16-rounded inputs and widened weights, see
// linear_bf16_widen); the weights stay row-major as the model file stores them and are
// BROADCAST, one value of one output row at a time. A register tile is 2 panels (32 rows) ×
// 12 output channels = 24 zmm accumulators, whose lanes are rows: the epilogue (bias, ReLU)
// runs per output channel on whole vectors, then the tile is transposed into y in registers.
#include "runtime/kernels/x86/avx512_common.h"

#include <cstring>

#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/x86/kernels_x86.h"

namespace dtrt {
namespace kern {
namespace avx512 {

namespace {

constexpr int kNR = 12;  // output channels per register tile
constexpr int kP = 16;   // rows per panel

inline int64_t panels(int64_t m) { return (m + kP - 1) / kP; }

// --- Input packing ---------------------------------------------------------------------

// fp32 panel [K][16]: 16×16 blocks loaded row-wise and transposed in registers.
inline __m512 round_bf16(__m512 v) {  // fp32 → nearest-even bf16 → fp32 (vcvtneps2bf16)
  return _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32((__m256i)_mm512_cvtneps_pbh(v)), 16));
}

void pack_f32(const float* x, int64_t mc, int64_t K, int64_t ldx, float* pk, bool to_bf16 = false) {
  for (int64_t p = 0; p < panels(mc); ++p) {
    float* dst = pk + p * K * kP;
    const int64_t rows = mc - p * kP < kP ? mc - p * kP : kP;
    const float* src = x + p * kP * ldx;
    for (int64_t k0 = 0; k0 < K; k0 += 16) {
      const int64_t left = K - k0;
      const __mmask16 mk = mask16(left);
      __m512 r[16];
      for (int i = 0; i < 16; ++i) r[i] = i < rows ? _mm512_maskz_loadu_ps(mk, src + i * ldx + k0) : _mm512_setzero_ps();
      if (to_bf16)
        for (int i = 0; i < 16; ++i) r[i] = round_bf16(r[i]);
      transpose16(r);
      const int64_t n = left < 16 ? left : 16;
      for (int64_t j = 0; j < n; ++j) _mm512_store_ps(dst + (k0 + j) * kP, r[j]);
    }
  }
}

}  // namespace

namespace {

// --- Epilogue: a tile of up to 2 panels × 12 channels, lanes = rows ----------------------

struct Store {
  float* y;
  int8_t* yq;
  int64_t ldy;
  float out_inv;
  Act act;
};

inline void store_tile(const __m512* v, int np, int nr, int64_t m0, int64_t mc, int64_t n0, const Store& s) {
  if (s.yq == nullptr) {  // fp32 out: transpose each 16-row panel in registers, one masked store per row
    const __mmask16 cols = static_cast<__mmask16>((1u << nr) - 1u);
    for (int p = 0; p < np; ++p) {
      __m512 r[16];
      for (int j = 0; j < 16; ++j) {
        r[j] = j < nr ? v[p * kNR + j] : _mm512_setzero_ps();
        if (s.act == Act::kRelu) r[j] = _mm512_max_ps(r[j], _mm512_setzero_ps());  // = (x > 0 ? x : 0)
      }
      transpose16(r);
      for (int i = 0; i < 16; ++i) {
        const int64_t m = m0 + p * 16 + i;
        if (m >= mc) break;
        _mm512_mask_storeu_ps(s.y + m * s.ldy + n0, cols, r[i]);
      }
    }
    return;
  }
  alignas(64) float t[2][kNR][16];
  for (int p = 0; p < np; ++p)
    for (int j = 0; j < nr; ++j) {
      __m512 x = v[p * kNR + j];
      if (s.act == Act::kRelu) x = _mm512_max_ps(x, _mm512_setzero_ps());
      _mm512_store_ps(t[p][j], x);
    }
  for (int p = 0; p < np; ++p)
    for (int r = 0; r < 16; ++r) {
      const int64_t m = m0 + p * 16 + r;
      if (m >= mc) break;
      if (s.yq) {
        int8_t* o = s.yq + m * s.ldy + n0;
        for (int j = 0; j < nr; ++j) o[j] = quantize_s8(t[p][j][r], s.out_inv);
      } else {
        float* o = s.y + m * s.ldy + n0;
        for (int j = 0; j < nr; ++j) o[j] = t[p][j][r];
      }
    }
}

// --- fp32 ------------------------------------------------------------------------------

// Register tile over packed panel(s) `pk` and kNR weight rows. Rows are either kNR
// consecutive rows `ldw` apart from w0 (the fast path: three base pointers and the stride
// keep the addressing in registers) or, for the last tile of N, the row pointers wr[].
template <int NP, bool kStrided>
void tile_f32(const float* pk, int64_t K, const float* w0, int64_t ldw, const float* const* wr, __m512* out) {
  __m512 c[NP * kNR];
#pragma GCC unroll 24
  for (int i = 0; i < NP * kNR; ++i) c[i] = _mm512_setzero_ps();
  const float* a0 = pk;
  const float* a1 = pk + K * kP;
  const float* rb[3] = {w0, w0 + 4 * ldw, w0 + 8 * ldw};
  for (int64_t k = 0; k < K; ++k) {
    const __m512 x0 = _mm512_load_ps(a0 + k * kP);
    const __m512 x1 = NP == 2 ? _mm512_load_ps(a1 + k * kP) : x0;
#pragma GCC unroll 12
    for (int j = 0; j < kNR; ++j) {
      const __m512 b = _mm512_set1_ps(kStrided ? rb[j / 4][(j % 4) * ldw + k] : wr[j][k]);
      c[j] = _mm512_fmadd_ps(x0, b, c[j]);
      if (NP == 2) c[kNR + j] = _mm512_fmadd_ps(x1, b, c[kNR + j]);
    }
  }
#pragma GCC unroll 24
  for (int i = 0; i < NP * kNR; ++i) out[i] = c[i];
}

}  // namespace

void linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, int64_t ldw, const float* bias,
                int64_t N, float* y, int64_t ldy, Act act, void* pack) {
  float* pk = static_cast<float*>(pack);
  const Store st{y, nullptr, ldy, 0.0f, act};
  for (int64_t c0 = 0; c0 < M; c0 += kLinearChunkM) {
    const int64_t mc = M - c0 < kLinearChunkM ? M - c0 : kLinearChunkM;
    pack_f32(x + c0 * ldx, mc, K, ldx, pk);
    const Store sc{y + c0 * ldy, nullptr, ldy, 0.0f, act};
    for (int64_t n0 = 0; n0 < N; n0 += kNR) {
      const int nr = N - n0 < kNR ? static_cast<int>(N - n0) : kNR;
      const float* wr[kNR];
      for (int j = 0; j < kNR; ++j) wr[j] = w + (n0 + (j < nr ? j : nr - 1)) * ldw;
      const float* w0 = w + n0 * ldw;
      for (int64_t p = 0; p < panels(mc); p += 2) {
        __m512 acc[2 * kNR];
        const int np = panels(mc) - p >= 2 ? 2 : 1;
        const float* a = pk + p * K * kP;
        if (nr == kNR) {
          if (np == 2) tile_f32<2, true>(a, K, w0, ldw, wr, acc);
          else tile_f32<1, true>(a, K, w0, ldw, wr, acc);
        } else {
          if (np == 2) tile_f32<2, false>(a, K, w0, ldw, wr, acc);
          else tile_f32<1, false>(a, K, w0, ldw, wr, acc);
        }
        for (int q = 0; q < np; ++q)
          for (int j = 0; j < nr; ++j)
            if (bias) acc[q * kNR + j] = _mm512_add_ps(acc[q * kNR + j], _mm512_set1_ps(bias[n0 + j]));
        store_tile(acc, np, nr, p * kP, mc, n0, sc);
      }
    }
  }
  (void)st;
}

// --- bf16 ---------------------------------------------------------------------------

// The widening bf16 tile, for CPUs where vdpbf16ps issues at half the fp32 FMA rate (the
// Intel host of docs/performance.md): the input rounded to bf16 (vcvtneps2bf16, as the
// reference), each 12-row weight strip widened to fp32 once per 64-row chunk (exact), and
// the fp32 FMA tile. Same products, fp32 sums: within the float tolerance. The native
// vdpbf16ps tile and the per-CPU choice between the two: gemm_bf16_avx512.cc.
void linear_bf16_widen(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias, int64_t N,
                 float* y, int64_t ldy, Act act, void* pack) {
  float* pk = static_cast<float*>(pack);
  float* strip = pk + kLinearChunkM * K;  // [kNR][K] widened weights (room for 16 rows in the pack scratch)
  for (int64_t c0 = 0; c0 < M; c0 += kLinearChunkM) {
    const int64_t mc = M - c0 < kLinearChunkM ? M - c0 : kLinearChunkM;
    pack_f32(x + c0 * ldx, mc, K, ldx, pk, true);
    const Store sc{y + c0 * ldy, nullptr, ldy, 0.0f, act};
    for (int64_t n0 = 0; n0 < N; n0 += kNR) {
      const int nr = N - n0 < kNR ? static_cast<int>(N - n0) : kNR;
      for (int j = 0; j < kNR; ++j) {
        const uint16_t* src = w + (n0 + (j < nr ? j : nr - 1)) * K;
        float* dst = strip + j * K;
        for (int64_t k = 0; k < K; k += 16) {
          const int64_t left = K - k;
          const __mmask16 mk = mask16(left);
          const __m512i h = _mm512_cvtepu16_epi32(_mm256_maskz_loadu_epi16(mk, src + k));
          _mm512_mask_storeu_ps(dst + k, mk, _mm512_castsi512_ps(_mm512_slli_epi32(h, 16)));
        }
      }
      for (int64_t p = 0; p < panels(mc); p += 2) {
        __m512 acc[2 * kNR];
        const int np = panels(mc) - p >= 2 ? 2 : 1;
        const float* a = pk + p * K * kP;
        if (np == 2) tile_f32<2, true>(a, K, strip, K, nullptr, acc);
        else tile_f32<1, true>(a, K, strip, K, nullptr, acc);
        for (int q = 0; q < np; ++q)
          for (int j = 0; j < nr; ++j)
            if (bias) acc[q * kNR + j] = _mm512_add_ps(acc[q * kNR + j], _mm512_set1_ps(bias[n0 + j]));
        store_tile(acc, np, nr, p * kP, mc, n0, sc);
      }
    }
  }
}

// The int8 Linear and quantize_rows_s8 are in gemm_s8_avx512.cc.

// --- c = a·b (attention P·V), vector over the output columns ---------------------------

namespace {
// MR rows × 4 vectors (64 columns) of c, accumulated over K in registers.
template <int MR>
void nn_tile(const float* a, int64_t lda, const float* b, int64_t ldb, int64_t K, const __mmask16* mk, float* c,
             int64_t ldc, int mr) {
  __m512 acc[MR * 4];
#pragma GCC unroll 24
  for (int i = 0; i < MR * 4; ++i) acc[i] = _mm512_setzero_ps();
  for (int64_t k = 0; k < K; ++k) {
    const float* br = b + k * ldb;
    const __m512 b0 = _mm512_maskz_loadu_ps(mk[0], br), b1 = _mm512_maskz_loadu_ps(mk[1], br + 16);
    const __m512 b2 = _mm512_maskz_loadu_ps(mk[2], br + 32), b3 = _mm512_maskz_loadu_ps(mk[3], br + 48);
#pragma GCC unroll 6
    for (int i = 0; i < MR; ++i) {
      const __m512 av = _mm512_set1_ps(a[(i < mr ? i : 0) * lda + k]);
      acc[4 * i] = _mm512_fmadd_ps(av, b0, acc[4 * i]);
      acc[4 * i + 1] = _mm512_fmadd_ps(av, b1, acc[4 * i + 1]);
      acc[4 * i + 2] = _mm512_fmadd_ps(av, b2, acc[4 * i + 2]);
      acc[4 * i + 3] = _mm512_fmadd_ps(av, b3, acc[4 * i + 3]);
    }
  }
  for (int i = 0; i < mr; ++i)
    for (int v = 0; v < 4; ++v)
      if (mk[v]) _mm512_mask_storeu_ps(c + i * ldc + v * 16, mk[v], acc[4 * i + v]);
}
}  // namespace

void gemm_nn_f32(const float* a, int64_t M, int64_t K, int64_t lda, const float* b, int64_t ldb, int64_t N, float* c,
                 int64_t ldc) {
  constexpr int MR = 4;
  for (int64_t n0 = 0; n0 < N; n0 += 64) {
    const int64_t nn = N - n0 < 64 ? N - n0 : 64;
    __mmask16 mk[4];
    for (int v = 0; v < 4; ++v) {
      const int64_t left = nn - v * 16;
      mk[v] = mask16(left);
    }
    for (int64_t m0 = 0; m0 < M; m0 += MR) {
      const int mr = M - m0 < MR ? static_cast<int>(M - m0) : MR;
      nn_tile<MR>(a + m0 * lda, lda, b + n0, ldb, K, mk, c + m0 * ldc + n0, ldc, mr);
    }
  }
}

}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
