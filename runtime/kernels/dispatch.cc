#include "runtime/kernels/dispatch.h"

#include "runtime/kernels/quant_types.h"

#include <cstring>

#include "runtime/kernels/ref/attention.h"
#include "runtime/kernels/ref/norm_act.h"

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

namespace dtrt {
namespace kern {

namespace {

// --- The scalar set: thin wrappers around runtime/kernels/ref -------------------------

void s_linear_f32(const float* x, int64_t M, int64_t K, int64_t ldx, const float* w, int64_t ldw, const float* bias,
                  int64_t N, float* y, int64_t ldy, Act act, void*) {
  if (ldw == K) return ref::linear_act_f32(x, M, K, ldx, w, bias, N, y, ldy, act);
  for (int64_t m = 0; m < M; ++m)
    for (int64_t n = 0; n < N; ++n) {
      const float v = (bias ? bias[n] : 0.0f) + ref::dot_f32(x + m * ldx, w + n * ldw, K);
      y[m * ldy + n] = act == Act::kRelu && v < 0.0f ? 0.0f : v;
    }
}
void s_linear_bf16(const float* x, int64_t M, int64_t K, int64_t ldx, const uint16_t* w, const float* bias, int64_t N,
                   float* y, int64_t ldy, Act act, void*) {
  ref::linear_bf16(x, M, K, ldx, w, bias, N, y, ldy, act);
}
void s_linear_s8(const float* x, int64_t M, int64_t K, int64_t ldx, float in_scale, const int8_t* w, const float* deq,
                 const int32_t*, const float* bias, int64_t N, float* y, int64_t ldy, Act act, int8_t* yq,
                 float out_inv_scale, void*) {
  ref::linear_s8(x, M, K, ldx, in_scale, w, deq, bias, N, y, ldy, act, yq, out_inv_scale);
}
void s_gemm_nn_f32(const float* a, int64_t M, int64_t K, int64_t lda, const float* b, int64_t ldb, int64_t N, float* c,
                   int64_t ldc) {
  for (int64_t m = 0; m < M; ++m) {
    float* cr = c + m * ldc;
    for (int64_t n = 0; n < N; ++n) cr[n] = 0.0f;
    for (int64_t k = 0; k < K; ++k) {
      const float av = a[m * lda + k];
      const float* br = b + k * ldb;
      for (int64_t n = 0; n < N; ++n) cr[n] += av * br[n];
    }
  }
}

const KernelSet kScalar = {
    "scalar",        s_linear_f32,       s_linear_bf16,     s_linear_s8,  s_gemm_nn_f32, ref::softmax_rows_f32,
    ref::gelu_f32,   ref::layernorm_f32, ref::add_f32,      ref::msda_hm_f32,
    ref::exp_rows_f32, ref::quantize_rows_s8,
};

const KernelSet* g_active = nullptr;  // constant-initialised: no global constructor

#if defined(__x86_64__) || defined(__i386__)
char g_features[160] = {0};
struct X86Features {
  bool avx2 = false, fma = false, avx512 = false, vnni = false, bf16 = false, amx = false;
};
X86Features detect_x86() {
  X86Features f;
  unsigned a, b, c, d;
  if (!__get_cpuid(1, &a, &b, &c, &d)) return f;
  const bool osxsave = (c >> 27) & 1, avx = (c >> 28) & 1;
  f.fma = (c >> 12) & 1;
  if (!osxsave || !avx) return f;
  unsigned xlo, xhi;
  __asm__ volatile("xgetbv" : "=a"(xlo), "=d"(xhi) : "c"(0));
  const bool os_ymm = (xlo & 0x6) == 0x6, os_zmm = (xlo & 0xe6) == 0xe6;
  if (!__get_cpuid_count(7, 0, &a, &b, &c, &d)) return f;
  f.avx2 = os_ymm && ((b >> 5) & 1) && f.fma;
  const bool f512 = (b >> 16) & 1, dq = (b >> 17) & 1, bw = (b >> 30) & 1, vl = (b >> 31) & 1;
  f.avx512 = os_zmm && f512 && dq && bw && vl && f.avx2;
  f.vnni = f.avx512 && ((c >> 11) & 1);
  f.amx = ((d >> 24) & 1) && ((d >> 25) & 1);
  unsigned a1 = 0, b1, c1, d1;
  if (__get_cpuid_count(7, 1, &a1, &b1, &c1, &d1)) f.bf16 = f.avx512 && ((a1 >> 5) & 1);
  return f;
}
#endif

bool runnable(const KernelSet* ks) {
  if (ks == nullptr) return false;
#if defined(__x86_64__) || defined(__i386__)
  const X86Features f = detect_x86();
  if (ks == avx512_kernels()) return f.avx512 && f.vnni && f.bf16;
  if (ks == avx2_kernels()) return f.avx2;
#endif
  return true;
}

}  // namespace

const KernelSet* scalar_kernels() { return &kScalar; }

int available_kernels(const KernelSet** out, int max) {
  const KernelSet* all[4] = {&kScalar, avx2_kernels(), avx512_kernels(), neon_kernels()};
  int n = 0;
  for (const KernelSet* ks : all)
    if (runnable(ks) && n < max) out[n++] = ks;
  return n;
}

bool select_kernels(const char* name) {
  const KernelSet* list[4];
  const int n = available_kernels(list, 4);
  if (name == nullptr || std::strcmp(name, "auto") == 0) {
    g_active = list[n - 1];
    return true;
  }
  for (int i = 0; i < n; ++i) {
    const char* nm = list[i]->name;
    const char* dash = std::strchr(nm, '-');
    if (std::strcmp(nm, name) == 0 || (dash && std::strcmp(dash + 1, name) == 0)) {
      g_active = list[i];
      return true;
    }
  }
  return false;
}

const KernelSet& kernels() {
  if (g_active == nullptr) select_kernels("auto");
  return *g_active;
}

const char* cpu_features() {
#if defined(__x86_64__) || defined(__i386__)
  const X86Features f = detect_x86();
  g_features[0] = 0;
  const struct {
    bool on;
    const char* name;
  } list[] = {{f.avx2, "avx2"}, {f.fma, "fma"},   {f.avx512, "avx512f/bw/vl/dq"}, {f.vnni, "avx512vnni"},
              {f.bf16, "avx512bf16"}, {f.amx, "amx"}};
  for (const auto& e : list)
    if (e.on) {
      std::strncat(g_features, g_features[0] ? " " : "", sizeof g_features - std::strlen(g_features) - 1);
      std::strncat(g_features, e.name, sizeof g_features - std::strlen(g_features) - 1);
    }
  return g_features;
#elif defined(__aarch64__)
  return "aarch64 neon dotprod bf16 (build-time)";
#else
  return "generic";
#endif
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
struct S8AttnScratch {  // the layout of attention_s8's scratch, 64-byte aligned parts
  float* s;        // [B][nk]      scores, then exponentials
  float* vt;       // [hd][nk]     values transposed
  int8_t* kq;      // [nk][hd]     keys, per-row int8
  int8_t* vq;      // [hd + 1][nk] values transposed, per-channel int8; row hd all ones (Σ pq)
  float* sk;       // [nk]         key scales
  float* deq_s;    // [nk]         sq · sk
  int32_t* ksum;   // [nk]         Σ_d kq (the u8×s8 kernels' offset correction)
  float* deq_v;    // [hd + 1]     value scales, 1 for the ones row
  int32_t* vsum;   // [hd + 1]
  float* qs;       // [B]          per-row query scales of a block
  float* o;        // [B][hd + 1]
  void* pack;      // linear_pack_bytes(max(nk, hd))
  size_t bytes;
};
S8AttnScratch s8_attn_layout(void* base, int64_t nk, int64_t hd) {
  constexpr int64_t B = ref::kAttnBlockS8;
  size_t at = 0;
  auto take = [&](size_t bytes) {
    const size_t p = at;
    at += (bytes + 63) / 64 * 64;
    return base ? static_cast<uint8_t*>(base) + p : nullptr;  // null base: sizes only
  };
  const size_t f = sizeof(float), n = static_cast<size_t>(nk), h = static_cast<size_t>(hd);
  S8AttnScratch l;
  l.s = reinterpret_cast<float*>(take(B * n * f));
  l.vt = reinterpret_cast<float*>(take(h * n * f));
  l.kq = reinterpret_cast<int8_t*>(take(n * h));
  l.vq = reinterpret_cast<int8_t*>(take((h + 1) * n));
  l.sk = reinterpret_cast<float*>(take(n * f));
  l.deq_s = reinterpret_cast<float*>(take(n * f));
  l.ksum = reinterpret_cast<int32_t*>(take(n * 4));
  l.deq_v = reinterpret_cast<float*>(take((h + 1) * f));
  l.vsum = reinterpret_cast<int32_t*>(take((h + 1) * 4));
  l.qs = reinterpret_cast<float*>(take(B * f));
  l.o = reinterpret_cast<float*>(take(B * (h + 1) * f));
  l.pack = take(linear_pack_bytes(nk > hd ? nk : hd));
  l.bytes = at + 64;
  return l;
}
}  // namespace

size_t attention_s8_scratch_bytes(int64_t nk, int64_t hd) { return s8_attn_layout(nullptr, nk, hd).bytes; }

// Keys and values are quantised once per head, queries per block of kAttnBlockS8; both
// products run as int8 Linears (keys' and transposed values' rows are the weights). A row
// of ones appended to the values makes the second product also return Σ_j pq_ij, the
// normaliser, from the same integer sums.
void attention_s8(const KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk, const float* v,
                  int64_t ldv, int64_t nq, int64_t nk, int64_t hd, float scale, void* scratch, float* out,
                  int64_t ldo) {
  if (nk == 0) {
    for (int64_t r = 0; r < nq; ++r)
      for (int64_t d = 0; d < hd; ++d) out[r * ldo + d] = 0.0f;
    return;
  }
  constexpr int64_t B = ref::kAttnBlockS8;
  const S8AttnScratch l = s8_attn_layout(scratch, nk, hd);
  ks.quantize_rows_s8(k, nk, hd, ldk, l.kq, hd, l.sk);
  ref::weight_row_sums_s8(l.kq, nk, hd, l.ksum);
  for (int64_t j = 0; j < nk; ++j)
    for (int64_t d = 0; d < hd; ++d) l.vt[d * nk + j] = v[j * ldv + d];
  ks.quantize_rows_s8(l.vt, hd, nk, nk, l.vq, nk, l.deq_v);
  for (int64_t j = 0; j < nk; ++j) l.vq[hd * nk + j] = 1;
  l.deq_v[hd] = 1.0f;
  ref::weight_row_sums_s8(l.vq, hd + 1, nk, l.vsum);
  for (int64_t b0 = 0; b0 < nq; b0 += B) {
    const int64_t m = nq - b0 < B ? nq - b0 : B;
    const float* qb = q + b0 * ldq;
    ks.quantize_rows_s8(qb, m, hd, ldq, nullptr, 0, l.qs);
    float sq = 0.0f;
    for (int64_t i = 0; i < m; ++i) sq = l.qs[i] > sq ? l.qs[i] : sq;
    if (!(sq > 0.0f)) sq = 1.0f;
    for (int64_t j = 0; j < nk; ++j) l.deq_s[j] = sq * l.sk[j];
    ks.linear_s8(qb, m, hd, ldq, sq, l.kq, l.deq_s, l.ksum, nullptr, nk, l.s, nk, Act::kNone, nullptr, 0.0f, l.pack);
    ks.exp_rows_f32(l.s, m, nk, nk, scale);
    ks.linear_s8(l.s, m, nk, nk, 1.0f / 127.0f, l.vq, l.deq_v, l.vsum, nullptr, hd + 1, l.o, hd + 1, Act::kNone,
                 nullptr, 0.0f, l.pack);
    for (int64_t i = 0; i < m; ++i) {
      const float* o = l.o + i * (hd + 1);
      float* y = out + (b0 + i) * ldo;
      const float inv = o[hd] > 0.0f ? 1.0f / o[hd] : 0.0f;
      for (int64_t d = 0; d < hd; ++d) y[d] = o[hd] > 0.0f ? o[d] * inv : 0.0f;
    }
  }
}

#if !defined(__x86_64__)
const KernelSet* avx2_kernels() { return nullptr; }
const KernelSet* avx512_kernels() { return nullptr; }
#endif
#if !defined(__aarch64__)
const KernelSet* neon_kernels() { return nullptr; }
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
