#include "runtime/kernels/dispatch.h"

#include "runtime/kernels/quant_types.h"

#include <cstring>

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
void s_softmax_f32(float* x, int64_t rows, int64_t n, int64_t ld, float scale) {
  for (int64_t r = 0; r < rows; ++r) {
    float* xr = x + r * ld;
    if (scale != 1.0f)
      for (int64_t i = 0; i < n; ++i) xr[i] *= scale;
    ref::softmax_f32(xr, 1, n);
  }
}

const KernelSet kScalar = {
    "scalar",        s_linear_f32,       s_linear_bf16,     s_linear_s8,  s_gemm_nn_f32, s_softmax_f32,
    ref::gelu_f32,   ref::layernorm_f32, ref::add_f32,      ref::msda_hm_f32,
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
