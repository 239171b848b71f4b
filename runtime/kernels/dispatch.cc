// The kernel-set registry and selection (runtime/kernels/dispatch.h), and the attention
// heads built on a set's entries.
#include "runtime/kernels/dispatch.h"

#include <cstring>

#include "runtime/kernels/attention_s8_layout.h"
#include "runtime/kernels/cpu_features.h"
#include "runtime/kernels/quant_types.h"
#include "runtime/kernels/ref/attention.h"
#include "runtime/kernels/ref/msda.h"
#if defined(__x86_64__)
#include "runtime/kernels/x86/kernels_x86.h"
#endif

namespace dtrt {
namespace kern {

namespace {

const KernelSet* g_active = nullptr;  // constant-initialised: no global constructor

// Every set, baseline first and best last within each architecture (null: not built here).
int all_sets(const KernelSet** out) {
  const KernelSet* sets[] = {scalar_kernels(),  avx2_kernels(), avx512_kernels(), neon_kernels(),
                             dotprod_kernels(), i8mm_kernels(), bf16_kernels()};
  static_assert(sizeof sets / sizeof sets[0] <= kMaxKernelSets, "raise kMaxKernelSets");
  int n = 0;
  for (const KernelSet* ks : sets)
    if (ks != nullptr) out[n++] = ks;
  return n;
}

bool name_matches(const KernelSet& ks, const char* name) {
  const char* dash = std::strchr(ks.name, '-');
  return std::strcmp(ks.name, name) == 0 || (dash && std::strcmp(dash + 1, name) == 0);
}

}  // namespace

int built_kernels(const KernelSet** out, int max) {
  const KernelSet* sets[kMaxKernelSets];
  const int n = all_sets(sets);
  int k = 0;
  for (int i = 0; i < n && k < max; ++i) out[k++] = sets[i];
  return k;
}

int available_kernels(const KernelSet** out, int max) {
  const KernelSet* sets[kMaxKernelSets];
  const int n = all_sets(sets);
  const uint32_t have = cpu_feature_bits();
  int k = 0;
  for (int i = 0; i < n && k < max; ++i)
    if ((sets[i]->needs & have) == sets[i]->needs) out[k++] = sets[i];
  return k;
}

const KernelSet* find_kernels(const char* name) {
  const KernelSet* list[kMaxKernelSets];
  const int n = available_kernels(list, kMaxKernelSets);  // ≥ 1: scalar needs nothing
  if (name == nullptr || std::strcmp(name, "auto") == 0) return list[n - 1];
  for (int i = 0; i < n; ++i)
    if (name_matches(*list[i], name)) return list[i];
  return nullptr;
}

bool select_kernels(const char* name) {
  const KernelSet* ks = find_kernels(name);
  if (ks == nullptr) return false;
  g_active = ks;
  if (ks == avx512_kernels()) bf16_linear_tile();  // measure the bf16 tile now, not in a frame
  return true;
}

#if defined(__x86_64__)
namespace {
// True when the x86-avx512 set (and so the code that measures and runs its tiles) runs here.
bool have_avx512_set() {
  const KernelSet* ks = avx512_kernels();
  return ks != nullptr && (ks->needs & cpu_feature_bits()) == ks->needs;
}
}  // namespace
#endif

const char* bf16_linear_tile() {
#if defined(__x86_64__)
  if (have_avx512_set()) return avx512::bf16_tile() == avx512::Bf16Tile::kDot ? "vdpbf16ps" : "widen";
#endif
  return "";
}

bool select_bf16_linear_tile(const char* name) {
#if defined(__x86_64__)
  if (!have_avx512_set() || name == nullptr) return false;
  if (std::strcmp(name, "auto") == 0) avx512::set_bf16_tile(avx512::Bf16Tile::kAuto);
  else if (std::strcmp(name, "vdpbf16ps") == 0) avx512::set_bf16_tile(avx512::Bf16Tile::kDot);
  else if (std::strcmp(name, "widen") == 0) avx512::set_bf16_tile(avx512::Bf16Tile::kWiden);
  else return false;
  bf16_linear_tile();  // "auto": measure now
  return true;
#else
  (void)name;
  return false;
#endif
}

const KernelSet& kernels() {
  if (g_active == nullptr) select_kernels("auto");
  return *g_active;
}

const char* cpu_features() {
  static char text[128];  // constant-initialised; rewritten on every call
  return cpu_feature_names(cpu_feature_bits(), text, static_cast<int>(sizeof text));
}

size_t attention_scratch_bytes(int64_t nk, int64_t hd) {
  const size_t scores = (static_cast<size_t>(kLinearChunkM * nk) * sizeof(float) + 63) / 64 * 64;
  const size_t vt = (static_cast<size_t>(hd * nk) * sizeof(float) + 63) / 64 * 64;
  return scores + vt + linear_pack_bytes(nk > hd ? nk : hd) + 64;
}

// Scores S = Q·Kᵀ and the output O = P·V both run as Linears (K's rows are the weights of
// the first; Vᵀ, transposed once per head, those of the second), so attention gets the
// packed-panel GEMM of the active set. Queries in tiles of kLinearChunkM.
void attention_f32(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                   int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                   int64_t ldo) {
  uint8_t* base = static_cast<uint8_t*>(scratch);
  float* s = reinterpret_cast<float*>(base);  // [kLinearChunkM][nk] scores
  base += (static_cast<size_t>(kLinearChunkM * nk) * sizeof(float) + 63) / 64 * 64;
  float* vt = reinterpret_cast<float*>(base);  // [hd][nk]
  base += (static_cast<size_t>(hd * nk) * sizeof(float) + 63) / 64 * 64;
  void* pack = base;
  if (nk == 0) {
    for (int64_t r = 0; r < nq; ++r)
      for (int64_t d = 0; d < hd; ++d) out[r * ldo + d] = 0.0f;
    return;
  }
  for (int64_t j = 0; j < nk; ++j)
    for (int64_t d = 0; d < hd; ++d) vt[d * nk + j] = v[j * ldv + d];
  for (int64_t i = 0; i < nq; i += kLinearChunkM) {
    const int64_t m = nq - i < kLinearChunkM ? nq - i : kLinearChunkM;
    ks.linear_f32(q + i * ldq, m, hd, ldq, k, ldk, nullptr, nk, s, nk, Act::kNone, pack);
    ks.softmax_f32(s, m, nk, nk, scale);
    ks.linear_f32(s, m, nk, nk, vt, nk, nullptr, hd, out + i * ldo, ldo, Act::kNone, pack);
  }
}

namespace {
// Consecutive 64-byte aligned parts of one buffer (null base: sizes only).
struct Carve {
  void* base;
  size_t at = 0;
  uint8_t* take(size_t bytes) {
    const size_t p = at;
    at += (bytes + 63) / 64 * 64;
    return base ? static_cast<uint8_t*>(base) + p : nullptr;
  }
};

struct S8BlockScratch {  // attention_s8_prequantized_composite's scratch
  int32_t* ksum;   // [n]          the keys' row sums, when the caller gives none
  int32_t* vsum;   // [hd + 1]     the values', likewise
  float* s;        // [B][n]       scores, then exponentials
  float* deq_s;    // [n]          sq · sk
  float* qs;       // [B]          per-row query scales of the block
  float* o;        // [B][hd + 1]
  void* pack;      // linear_pack_bytes(max(n, hd))
  size_t bytes;
};
S8BlockScratch s8_block_layout(void* base, int64_t nk, int64_t hd) {
  constexpr int64_t B = ref::kAttnBlockS8;
  Carve c{base};
  const size_t f = sizeof(float), n = static_cast<size_t>(nk), h = static_cast<size_t>(hd);
  S8BlockScratch l;
  l.ksum = reinterpret_cast<int32_t*>(c.take(n * sizeof(int32_t)));
  l.vsum = reinterpret_cast<int32_t*>(c.take((h + 1) * sizeof(int32_t)));
  l.s = reinterpret_cast<float*>(c.take(B * n * f));
  l.deq_s = reinterpret_cast<float*>(c.take(n * f));
  l.qs = reinterpret_cast<float*>(c.take(B * f));
  l.o = reinterpret_cast<float*>(c.take(B * (h + 1) * f));
  l.pack = c.take(linear_pack_bytes(nk > hd ? nk : hd));
  l.bytes = c.at + 64;
  return l;
}

struct S8AttnScratch {  // attention_s8_composite's: the head's quantised operands, then a block's
  float* vt;       // [hd][nk]     values transposed
  int8_t* kq;      // [nk][hd]     keys, per-row int8
  int8_t* vq;      // [hd + 1][nk] values transposed, per-channel int8; row hd all ones (Σ pq)
  float* sk;       // [nk]         key scales
  int32_t* ksum;   // [nk]         Σ_d kq (the u8×s8 kernels' offset correction)
  float* deq_v;    // [hd + 1]     value scales, 1 for the ones row
  int32_t* vsum;   // [hd + 1]
  void* block;     // s8_block_layout(nk, hd)
  size_t bytes;
};
S8AttnScratch s8_attn_layout(void* base, int64_t nk, int64_t hd) {
  Carve c{base};
  const size_t f = sizeof(float), n = static_cast<size_t>(nk), h = static_cast<size_t>(hd);
  S8AttnScratch l;
  l.vt = reinterpret_cast<float*>(c.take(h * n * f));
  l.kq = reinterpret_cast<int8_t*>(c.take(n * h));
  l.vq = reinterpret_cast<int8_t*>(c.take((h + 1) * n));
  l.sk = reinterpret_cast<float*>(c.take(n * f));
  l.ksum = reinterpret_cast<int32_t*>(c.take(n * 4));
  l.deq_v = reinterpret_cast<float*>(c.take((h + 1) * f));
  l.vsum = reinterpret_cast<int32_t*>(c.take((h + 1) * 4));
  l.block = c.take(s8_block_layout(nullptr, nk, hd).bytes);
  l.bytes = c.at + 64;
  return l;
}
}  // namespace

void pack_weights_s8_rows(const int8_t* w, int64_t K, int64_t N, int64_t n0, int64_t n1, int8_t* packed) {
  if (n1 > N) n1 = N;
  if (n1 > n0) std::memcpy(packed + n0 * K, w + n0 * K, static_cast<size_t>((n1 - n0) * K));
}

// The larger of the composite's and the fused kernel's.
size_t attention_s8_prequantized_scratch_bytes(int64_t nk, int64_t hd) {
  const size_t composite = s8_block_layout(nullptr, nk, hd).bytes;
  const size_t fused = fused_s8_layout(nullptr, nk, hd, ref::kAttnBlockS8, kFusedS8TileRows).bytes;
  return composite > fused ? composite : fused;
}

// The larger of the composite's and the fused kernel's.
size_t attention_s8_scratch_bytes(int64_t nk, int64_t hd) {
  const size_t composite = s8_attn_layout(nullptr, nk, hd).bytes;
  const size_t fused = fused_s8_layout(nullptr, nk, hd, ref::kAttnBlockS8, kFusedS8TileRows).bytes;
  return composite > fused ? composite : fused;
}

// max over the rows' scales = max|q| / 127, as the reference computes it.
float query_block_scale_s8(const KernelSet& ks, const float* q, int64_t ldq, int64_t rows, int64_t hd,
                           float* row_scales) {
  ks.quantize_rows_s8(q, rows, hd, ldq, nullptr, 0, row_scales);
  float sq = 0.0f;
  for (int64_t i = 0; i < rows; ++i) sq = row_scales[i] > sq ? row_scales[i] : sq;
  return sq > 0.0f ? sq : 1.0f;
}

// Keys and values are quantised once per head, queries per block of kAttnBlockS8; both
// products run as int8 Linears (keys' and transposed values' rows are the weights). A row
// of ones appended to the values makes the second product also return Σ_j pq_ij, the
// normaliser, from the same integer sums.
void attention_s8(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                  int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                  int64_t ldo) {
  ks.attention_s8(ks, q, ldq, k, ldk, v, ldv, nq, nk, hd, scale, scratch, out, ldo);
}

void attention_s8_composite(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk,
                            const float* v, int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale,
                            void* scratch, float* out, int64_t ldo) {
  if (nk == 0) {
    for (int64_t r = 0; r < nq; ++r)
      for (int64_t d = 0; d < hd; ++d) out[r * ldo + d] = 0.0f;
    return;
  }
  const S8AttnScratch l = s8_attn_layout(scratch, nk, hd);
  ks.quantize_rows_s8(k, nk, hd, ldk, l.kq, hd, l.sk);
  ref::weight_row_sums_s8(l.kq, nk, hd, l.ksum);
  for (int64_t j = 0; j < nk; ++j)
    for (int64_t d = 0; d < hd; ++d) l.vt[d * nk + j] = v[j * ldv + d];
  ks.quantize_rows_s8(l.vt, hd, nk, nk, l.vq, nk, l.deq_v);
  for (int64_t j = 0; j < nk; ++j) l.vq[hd * nk + j] = 1;
  l.deq_v[hd] = 1.0f;
  ref::weight_row_sums_s8(l.vq, hd + 1, nk, l.vsum);
  attention_s8_prequantized_composite(ks, q, ldq, nq, l.kq, l.sk, l.ksum, l.vq, l.deq_v, l.vsum, nk, hd, scale, true,
                                      l.block, out, ldo);
}

// Per block of queries: both products as int8 Linears over the operands as given.
void attention_s8_prequantized_composite(const KernelSet& ks, const float* q, int64_t ldq, int64_t nq,
                                         const int8_t* kq, const float* sk, const int32_t* ksum, const int8_t* vt,
                                         const float* sv, const int32_t* vsum, int64_t n, int64_t hd, float scale,
                                         bool prepare, void* scratch, float* out, int64_t ldo) {
  if (n == 0) {
    for (int64_t r = 0; r < nq; ++r)
      for (int64_t d = 0; d < hd; ++d) out[r * ldo + d] = 0.0f;
    return;
  }
  constexpr int64_t B = ref::kAttnBlockS8;
  // Aligned up (the layout's bytes leave room): the Linears' pack scratch must be.
  void* base = reinterpret_cast<void*>((reinterpret_cast<uintptr_t>(scratch) + 63) / 64 * 64);
  const S8BlockScratch l = s8_block_layout(base, n, hd);
  if (!ksum) {  // found once per operands, kept in the scratch for the calls without `prepare`
    if (prepare) ref::weight_row_sums_s8(kq, n, hd, l.ksum);
    ksum = l.ksum;
  }
  if (!vsum) {
    if (prepare) ref::weight_row_sums_s8(vt, hd + 1, n, l.vsum);
    vsum = l.vsum;
  }
  for (int64_t b0 = 0; b0 < nq; b0 += B) {
    const int64_t m = nq - b0 < B ? nq - b0 : B;
    const float* qb = q + b0 * ldq;
    const float sq = query_block_scale_s8(ks, qb, ldq, m, hd, l.qs);
    for (int64_t j = 0; j < n; ++j) l.deq_s[j] = sq * sk[j];
    ks.linear_s8(qb, m, hd, ldq, sq, kq, l.deq_s, ksum, nullptr, n, l.s, n, Act::kNone, nullptr, 0.0f, l.pack);
    ks.exp_probs_rows_f32(l.s, m, n, n, scale);
    ks.linear_s8(l.s, m, n, n, 1.0f / 127.0f, vt, sv, vsum, nullptr, hd + 1, l.o, hd + 1, Act::kNone, nullptr, 0.0f,
                 l.pack);
    ref::divide_by_weight_sum(l.o, m, hd, out + b0 * ldo, ldo);
  }
}

void ca_locations(const KernelSet& ks, const float* ref_pts, int64_t Z, const float* off, int64_t H, int64_t L,
                  int64_t P, const float* inv_wh, float* loc) {
#if defined(__x86_64__)
  if (&ks == avx512_kernels()) return avx512::ca_locations_f32(ref_pts, Z, off, H, L, P, inv_wh, loc);
#endif
  (void)ks;
  ref::ca_locations(ref_pts, Z, off, H, L, P, inv_wh, loc);
}

#if !defined(__x86_64__)
const KernelSet* avx2_kernels() { return nullptr; }
const KernelSet* avx512_kernels() { return nullptr; }
#endif
#if !defined(__aarch64__)
const KernelSet* neon_kernels() { return nullptr; }
const KernelSet* dotprod_kernels() { return nullptr; }
const KernelSet* i8mm_kernels() { return nullptr; }
const KernelSet* bf16_kernels() { return nullptr; }
#endif

}  // namespace kern
}  // namespace dtrt

namespace dtrt {

const WeightFormat* weight_format(DType t) {
  static constexpr WeightFormat kFormats[] = {
      {DType::kF32, "fp32", 4, 1, 4, false},
      {DType::kBF16, "bf16", 2, 2, 2, false},
      {DType::kI8, "int8", 1, 4, 1, true},
  };
  for (const WeightFormat& f : kFormats)
    if (f.dtype == t) return &f;
  return nullptr;
}

}  // namespace dtrt
