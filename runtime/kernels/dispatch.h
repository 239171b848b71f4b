// The kernels the graph and the camera preprocessing call, as one table of function
// pointers per instruction set. Each set is declared in ONE file, filled by field name:
//
//   set           table file                           kernels it names                 needs (cpu_feature_bits)
//   scalar        runtime/kernels/ref/kernels_scalar.cc  ref/*.cc (the oracle)          nothing
//   x86-avx2      runtime/kernels/x86/kernels_avx2.cc    x86/*_avx2.cc + references    AVX2, FMA
//   x86-avx512    runtime/kernels/x86/kernels_avx512.cc  x86/*_avx512.cc, *_avx2.cc    AVX-512 F/BW/VL/DQ, VNNI, BF16
//   arm-neon      runtime/kernels/arm/kernels_neon.cc    arm/*_neon.cc (Armv8.0)       ASIMD
//   arm-dotprod   runtime/kernels/arm/kernels_dotprod.cc arm/*_dotprod.cc + neon       + SDOT/UDOT
//   arm-i8mm      runtime/kernels/arm/kernels_i8mm.cc    arm/*_i8mm.cc + neon          + dotprod, SMMLA
//   arm-bf16      runtime/kernels/arm/kernels_bf16.cc    arm/*_bf16.cc + i8mm + neon   + dotprod, i8mm, BFDOT
//
// One op has one file name on every platform: ref/gemm.cc, x86/gemm_avx512.cc,
// arm/gemm_neon.cc (likewise msda, norm_act, preprocess). Files named *_<isa>.cc are
// compiled with that ISA's flags and refuse to build without them (#error); everything
// else, tables included, is built for the baseline (x86-64, armv8-a).
//
// The CPU is looked at once, in one place (runtime/kernels/cpu_features.h: cpuid + XGETBV
// on x86, getauxval(AT_HWCAP/AT_HWCAP2) on aarch64). select_kernels("auto") picks the best
// set the CPU runs (the last runnable one in the table order above); a name forces one and
// fails, changing nothing, when the set is not built in or the CPU lacks what it needs:
// nothing ever falls back to another set silently. kernels().name says which set runs.
// Every entry matches its scalar reference: int8 bit-exactly, float within the tolerance
// stated in tests/unit/gemm_simd_test.cc and msda_simd_test.cc; tests/unit/kernel_table_test.cc
// checks that every set fills every entry. How to add a kernel: docs/architecture.md.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/kernels/ref/gemm.h"
#include "runtime/kernels/ref/msda.h"

namespace dtrt {

struct PreprocessPlan;
struct ImageRef;

namespace kern {

using ref::Act;

// Fast Linear kernels pack their input in chunks of this many rows.
constexpr int64_t kLinearChunkM = 64;
// Scratch bytes a linear_* call with inner size K needs for its packed input (any format):
// one chunk of fp32 panels plus 16 rows of room for a kernel's widened weight strip.
inline size_t linear_pack_bytes(int64_t K) {
  return static_cast<size_t>(kLinearChunkM + 16) * static_cast<size_t>((K + 3) / 4 * 4) * sizeof(float) + 64;
}

// int8 weights packed ahead (KernelSet::pack_weights_s8): a pack call's column range starts
// on a multiple of this, and W[N][K] packed takes at most packed_weights_s8_bytes(K, N) in
// every set's layout (the planner sizes scratch without knowing the set).
constexpr int64_t kS8PackColumns = 48;
inline size_t packed_weights_s8_bytes(int64_t K, int64_t N) {
  return static_cast<size_t>((N + 15) / 16 * 16) * static_cast<size_t>((K + 3) / 4 * 4);
}

struct KernelSet {
  const char* name;  // "scalar", "x86-avx2", … (select_kernels also takes the part after '-')
  uint32_t needs;    // CpuFeature bits the CPU must have (runtime/kernels/cpu_features.h)
  // True when the set's int8 Linear reads its weights in a layout of its own: a caller that
  // runs one weight on many row chunks then packs it once (pack_weights_s8) and calls
  // linear_s8_packed, instead of linear_s8 repacking it on every call. False: the layout is
  // the file's rows, pack_weights_s8 copies them and linear_s8_packed is linear_s8.
  bool packs_s8_weights;
  // --- From here on every field is a function pointer, and every set fills every one. ---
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
  // Output channels [n0, n1) of W[N][K] (n0 a multiple of kS8PackColumns; n1 the same or N)
  // into the set's layout at `packed`, 64-byte aligned, of packed_weights_s8_bytes(K, N):
  // ranges may be packed by different threads. linear_s8_packed is linear_s8 on the result.
  void (*pack_weights_s8)(const int8_t* w, int64_t K, int64_t N, int64_t n0, int64_t n1, int8_t* packed);
  void (*linear_s8_packed)(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* packed,
                           const float* deq, const int32_t* wsum, const float* bias, int64_t N, float* y,
                           int64_t ldy, Act act, int8_t* yq, float out_inv_scale, void* pack);
  // c[M,N] = a[M,K] · b[K,N] (attention's P·V).
  void (*gemm_nn_f32)(const float* a, int64_t M, int64_t K, int64_t lda, const float* b, int64_t ldb, int64_t N,
                      float* c, int64_t ldc);
  // Row softmax of x·scale, rows of n floats `ld` apart, in place.
  void (*softmax_f32)(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
  void (*gelu_f32)(float* x, int64_t n);
  void (*layernorm_f32)(const float* x, int64_t rows, int64_t C, const float* gamma, const float* beta, float eps,
                        float* y);
  void (*add_f32)(const float* a, const float* b, float* y, int64_t n);
  // The ViT's LayerScale residual y = x + γ ⊙ t over rows of C (ref::layerscale_add_f32; y may
  // be x) and DINOv3's RoPE in place (ref::rope_rotate_half_f32): both bit-exact.
  void (*layerscale_add_f32)(const float* x, const float* t, const float* gamma, int64_t rows, int64_t C, float* y);
  void (*rope_rotate_half_f32)(float* x, int64_t rows, int64_t ldx, int64_t heads, int64_t hd, const float* cos_t,
                               const float* sin_t, int64_t ldcs);
  // Multi-scale deformable attention over head-major values (ref::msda_hm_f32).
  void (*msda_hm_f32)(const float* value_hm, int64_t n_keys, const ref::MsdaLevels& levels, int64_t heads,
                      int64_t hd, const float* loc, const float* aw, int64_t nq, int64_t P, float* out,
                      bool accumulate);
  // Row exponentials before softmax's normalisation (ref::exp_rows_f32; the vector sets'
  // within 3e-7 relative).
  void (*exp_rows_f32)(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
  // The same exponentials as the int8 attentions use them (attention_s8_composite, and the
  // fused heads alike): only as exact as P = round(127·e) needs, within 1e-5 relative of
  // ref::exp_rows_f32 and exactly 1 at the row's maximum. exp_rows_f32 itself on the sets
  // without a shorter one; x86-avx512's is a degree-5 2^f polynomial (exp_poly.h, exp2_probs).
  void (*exp_probs_rows_f32)(float* x, int64_t rows, int64_t n, int64_t ld, float scale);
  // Symmetric per-row int8 quantisation (ref::quantize_rows_s8): the int8 attentions' keys
  // and query scales.
  void (*quantize_rows_s8)(const float* x, int64_t rows, int64_t n, int64_t ldx, int8_t* q, int64_t ldq,
                           float* scale);
  // One int8 attention head (ref::attention_head_s8; call it as kern::attention_s8 below):
  // attention_s8_composite, two linear_s8 calls over `ks` (the set itself), or a fused
  // kernel that keeps the scores in L1 (x86-avx512). scratch: attention_s8_scratch_bytes.
  void (*attention_s8)(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                       int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                       int64_t ldo);
  // int8 attention of nq queries over operands quantised beforehand (the decoder's masked
  // attention: a query tile's allowed keys side by side; call it as
  // kern::attention_s8_prequantized below): keys kq [n][hd] (per-row int8, scales sk, row sums
  // ksum), values vt [hd + 1][n] (per-channel int8 over all of the head's keys, scales sv; row
  // hd all ones with sv[hd] = 1, its sums vsum [hd + 1]); queries per block of
  // ref::kAttnBlockS8 from q. The arithmetic of ref::masked_attention_s8 for those keys.
  // ksum and vsum may both be null: a kernel that needs them then finds them itself on
  // `prepare` (the composite, into its scratch; the fused kernel does not read them).
  // `prepare`: the operands differ from the last call's on this scratch (false: the same
  // operands, which a set may keep packed in the scratch). attention_s8_prequantized_composite,
  // or a fused kernel (x86-avx512). scratch: attention_s8_prequantized_scratch_bytes(n, hd).
  void (*attention_s8_prequantized)(const KernelSet& ks, const float* q, int64_t ldq, int64_t nq, const int8_t* kq,
                                    const float* sk, const int32_t* ksum, const int8_t* vt, const float* sv,
                                    const int32_t* vsum, int64_t n, int64_t hd, float scale, bool prepare,
                                    void* scratch, float* out, int64_t ldo);
  // Camera frame → model input, output rows [v0, v1) of a plan (ref::preprocess_rows,
  // runtime/kernels/ref/preprocess.h).
  void (*preprocess_rows)(const PreprocessPlan& plan, const ImageRef& image, float* out, uint32_t v0, uint32_t v1);
};

// The active set (selects "auto" on first use).
const KernelSet& kernels();
// Makes `name` the active set: "auto" (or null), a full name ("arm-dotprod") or the part
// after the dash ("dotprod"). Returns false, changing nothing, when the named set is not
// built in or the CPU lacks what it needs. Call before work starts, not during.
bool select_kernels(const char* name);
// The set select_kernels(name) would activate, or null; changes nothing.
const KernelSet* find_kernels(const char* name);
// The sets this build and CPU can run, in table order (best last); at most kMaxKernelSets.
constexpr int kMaxKernelSets = 8;
int available_kernels(const KernelSet** out, int max);
// Every set built into this binary, runnable here or not (tests, --version).
int built_kernels(const KernelSet** out, int max);
// The x86-avx512 set's bf16 Linear has two tiles (docs/performance.md): "vdpbf16ps"
// (native bf16 dot products) and "widen" (bf16 widened into the fp32 FMA tile). Which one
// runs is chosen once per process by a measured issue rate of the two instructions (a few
// microseconds, no allocation; select_kernels measures when it activates the set).
// bf16_linear_tile() names the tile that set runs here, or "" when this CPU/build has no
// x86-avx512 set. select_bf16_linear_tile forces "vdpbf16ps" / "widen" ("auto": measure
// again); false, changing nothing, for another name or without the set. Both tiles match
// ref::linear_bf16 within the float tolerance; tests and dt-bench force each one.
const char* bf16_linear_tile();
bool select_bf16_linear_tile(const char* name);
// The CPU features seen, as text ("avx2 fma avx512f/bw/vl/dq …", "asimd dotprod i8mm bf16").
const char* cpu_features();

// One attention head with the active kernels (the ViT's hot loop besides the Linears):
// out[i] = Σ_j softmax_j(q_i·k_j · scale) v_j. scratch: attention_scratch_bytes(nk, hd).
size_t attention_scratch_bytes(int64_t nk, int64_t hd);
void attention_f32(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                   int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                   int64_t ldo);
// The same head in int8 (semantics: ref::attention_head_s8, runtime/kernels/ref/attention.h):
// ks.attention_s8. scratch: attention_s8_scratch_bytes(nk, hd), enough for every set's.
size_t attention_s8_scratch_bytes(int64_t nk, int64_t hd);
// The int8 attentions' query scale of one block (ref::query_block_scale_s8) on ks's row
// quantiser; row_scales: `rows` floats of scratch.
float query_block_scale_s8(const KernelSet& ks, const float* q, int64_t ldq, int64_t rows, int64_t hd,
                           float* row_scales);
void attention_s8(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                  int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                  int64_t ldo);
// The composite the sets without a fused head use (their KernelSet::attention_s8): both
// products through ks.linear_s8, the exponentials through ks.exp_probs_rows_f32, over a [64][nk]
// fp32 score block.
void attention_s8_composite(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk,
                            const float* v, int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale,
                            void* scratch, float* out, int64_t ldo);

// One block loop of int8 attention over quantised operands (KernelSet::attention_s8_prequantized)
// on ks, and the composite the sets without a fused head use: both products through
// ks.linear_s8 with the operands as weights, the exponentials through ks.exp_probs_rows_f32.
size_t attention_s8_prequantized_scratch_bytes(int64_t n, int64_t hd);
inline void attention_s8_prequantized(const KernelSet& ks, const float* q, int64_t ldq, int64_t nq, const int8_t* kq,
                                      const float* sk, const int32_t* ksum, const int8_t* vt, const float* sv,
                                      const int32_t* vsum, int64_t n, int64_t hd, float scale, bool prepare,
                                      void* scratch, float* out, int64_t ldo) {
  ks.attention_s8_prequantized(ks, q, ldq, nq, kq, sk, ksum, vt, sv, vsum, n, hd, scale, prepare, scratch, out, ldo);
}
void attention_s8_prequantized_composite(const KernelSet& ks, const float* q, int64_t ldq, int64_t nq,
                                         const int8_t* kq, const float* sk, const int32_t* ksum, const int8_t* vt,
                                         const float* sv, const int32_t* vsum, int64_t n, int64_t hd, float scale,
                                         bool prepare, void* scratch, float* out, int64_t ldo);

// The cross-attention's sampling locations of one camera-cell pair (ref::ca_locations) on
// ks: a vector kernel on x86-avx512 (bit-exact), the reference on every other set.
void ca_locations(const KernelSet& ks, const float* ref_pts, int64_t Z, const float* off, int64_t H, int64_t L,
                  int64_t P, const float* inv_wh, float* loc);

// pack_weights_s8 of the sets whose int8 weights stay in the file's layout: copies the rows.
void pack_weights_s8_rows(const int8_t* w, int64_t K, int64_t N, int64_t n0, int64_t n1, int8_t* packed);

// The per-ISA tables, each defined in its table file above; the ones a target does not
// build return null (runtime/kernels/dispatch.cc).
const KernelSet* scalar_kernels();
const KernelSet* avx2_kernels();
const KernelSet* avx512_kernels();
const KernelSet* neon_kernels();
const KernelSet* dotprod_kernels();
const KernelSet* i8mm_kernels();
const KernelSet* bf16_kernels();

}  // namespace kern
}  // namespace dtrt
