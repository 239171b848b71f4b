// The kernels the graph calls, as one table of function pointers per instruction set:
//   scalar       runtime/kernels/ref/         (the oracle; every platform)
//   x86-avx2     runtime/kernels/x86/*_avx2.cc   (AVX2 + FMA)          } chosen at RUN time
//   x86-avx512   runtime/kernels/x86/*_avx512.cc (AVX-512 F/BW/VL, VNNI, BF16) } from cpuid
//   arm-neon     runtime/kernels/arm/*_neon.cc   (NEON + dotprod + bf16; chosen at BUILD time)
// select_kernels("auto") picks the best the CPU has; a name forces one (tests, benchmarks).
// kernels().name says which set runs (dt-bench, dt-unit-tests and drivetok print it).
// Every entry matches its scalar reference: int8 bit-exactly, float within the tolerance
// stated in tests/unit/gemm_simd_test.cc and msda_simd_test.cc.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/msda.h"

namespace dtrt {
namespace kern {

using ref::Act;

// Fast Linear kernels pack their input in chunks of this many rows.
constexpr int64_t kLinearChunkM = 64;
// Scratch bytes a linear_* call with inner size K needs for its packed input (any format):
// one chunk of fp32 panels plus 16 rows of room for a kernel's widened weight strip.
inline size_t linear_pack_bytes(int64_t K) {
  return static_cast<size_t>(kLinearChunkM + 16) * static_cast<size_t>((K + 3) / 4 * 4) * sizeof(float) + 64;
}

struct KernelSet {
  const char* name;
  // y[M,N] = act(x[M,K] · W[N,K]ᵀ + bias) with W row stride ldw (fp32 only; = K elsewhere).
  // pack: 64-byte aligned scratch of linear_pack_bytes(K).
  void (*linear_f32)(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, int64_t ldw,
                     const float* bias, int64_t N, float* y, int64_t ldy, Act act, void* pack);
  void (*linear_bf16)(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias,
                      int64_t N, float* y, int64_t ldy, Act act, void* pack);
  // wsum[n] = Σ_k w[n,k] (ref::weight_row_sums_s8), precomputed once; deq[n] = in_scale·w_scale[n].
  void (*linear_s8)(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w,
                    const float* deq, const int32_t* wsum, const float* bias, int64_t N, float* y, int64_t ldy,
                    Act act, int8_t* yq, float out_inv_scale, void* pack);
  // c[M,N] = a[M,K] · b[K,N] (attention's P·V).
  void (*gemm_nn_f32)(const float* a, int64_t M, int64_t K, int64_t lda, const float* b, int64_t ldb, int64_t N,
                      float* c, int64_t ldc);
  // Row softmax of x·scale, rows of n floats `ld` apart, in place.
  void (*softmax_f32)(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
  void (*gelu_f32)(float* x, int64_t n);
  void (*layernorm_f32)(const float* x, int64_t rows, int64_t C, const float* gamma, const float* beta, float eps,
                        float* y);
  void (*add_f32)(const float* a, const float* b, float* y, int64_t n);
  // Multi-scale deformable attention over head-major values (ref::msda_hm_f32).
  void (*msda_hm_f32)(const float* value_hm, int64_t n_keys, const ref::MsdaLevels& levels, int64_t heads,
                      int64_t hd, const float* loc, const float* aw, int64_t nq, int64_t P, float* out,
                      bool accumulate);
  // Row exponentials before softmax's normalisation (ref::exp_rows_f32) and symmetric
  // per-row int8 quantisation (ref::quantize_rows_s8): the int8 attention's row kernels.
  void (*exp_rows_f32)(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
  void (*quantize_rows_s8)(const float* x, int64_t rows, int64_t n, int64_t ldx, int8_t* q, int64_t ldq,
                           float* scale);
};

// The active set (selects "auto" on first use).
const KernelSet& kernels();
// "auto", "scalar", "avx2", "avx512", "neon". Returns false (and changes nothing) when the
// named set is not built in or the CPU lacks it. Call before work starts, not during.
bool select_kernels(const char* name);
// The sets this build and CPU can run, best last; n ≤ 4.
int available_kernels(const KernelSet** out, int max);
// CPU features seen (x86: "avx2 fma avx512f avx512bw avx512vl avx512vnni avx512bf16 amx"...).
const char* cpu_features();

// One attention head with the active kernels (the ViT's hot loop besides the Linears):
// out[i] = Σ_j softmax_j(q_i·k_j · scale) v_j. scratch: attention_scratch_bytes(nk, hd).
size_t attention_scratch_bytes(int64_t nk, int64_t hd);
void attention_f32(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                   int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                   int64_t ldo);
// The same head in int8 (semantics: ref::attention_head_s8, runtime/kernels/ref/attention.h),
// both products through ks.linear_s8. scratch: attention_s8_scratch_bytes(nk, hd).
size_t attention_s8_scratch_bytes(int64_t nk, int64_t hd);
void attention_s8(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                  int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                  int64_t ldo);

// The per-ISA tables (defined in their own files; null when not built for this target).
const KernelSet* scalar_kernels();
const KernelSet* avx2_kernels();    // runtime/kernels/x86/kernels_avx2.cc
const KernelSet* avx512_kernels();  // runtime/kernels/x86/kernels_avx512.cc
const KernelSet* neon_kernels();    // runtime/kernels/arm/kernels_neon.cc

}  // namespace kern
}  // namespace dtrt
