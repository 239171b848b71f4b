// The x86-64 loops of the peak probe (tools/bench/peak_probe.h): inline asm, so that every
// accumulator stays in its register and nothing is folded or reordered. 24 independent zmm
// accumulators (zmm0–23) against two constant sources (zmm30, zmm31): at 2 instructions
// per cycle that covers a latency of up to 12 cycles (vpdpbusd, vfmadd231ps and vdpbf16ps
// take 3–6). Without AVX-512, the AVX2 loops have 14 ymm accumulators (16 registers in all).
// The target attributes only let the compiler accept the zmm16+ clobbers; what runs is
// chosen from cpuid (runtime/kernels/cpu_features.h).
#if defined(__x86_64__)
#include <cstdint>
#include <cstring>

#include "runtime/kernels/cpu_features.h"
#include "tools/bench/peak_probe_loops.h"

namespace dtrt {
namespace bench {
namespace {

#define DT_ACC14(X) X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13)
#define DT_ACC24(X) DT_ACC14(X) X(14) X(15) X(16) X(17) X(18) X(19) X(20) X(21) X(22) X(23)
#define DT_ZERO_ZMM(i) "vpxord %%zmm" #i ", %%zmm" #i ", %%zmm" #i "\n\t"
#define DT_ZERO_YMM(i) "vpxor %%ymm" #i ", %%ymm" #i ", %%ymm" #i "\n\t"
#define DT_VPDPBUSD(i) "vpdpbusd %%zmm31, %%zmm30, %%zmm" #i "\n\t"
#define DT_VFMADD_ZMM(i) "vfmadd231ps %%zmm31, %%zmm30, %%zmm" #i "\n\t"
#define DT_VDPBF16PS(i) "vdpbf16ps %%zmm31, %%zmm30, %%zmm" #i "\n\t"
#define DT_VFMADD_YMM(i) "vfmadd231ps %%ymm15, %%ymm14, %%ymm" #i "\n\t"
#define DT_VPMADDWD_YMM(i) "vpmaddwd %%ymm15, %%ymm14, %%ymm" #i "\n\t"
#define DT_ZMM_CLOBBERS                                                                                           \
  "xmm0", "xmm1", "xmm2", "xmm3", "xmm4", "xmm5", "xmm6", "xmm7", "xmm8", "xmm9", "xmm10", "xmm11", "xmm12",     \
      "xmm13", "xmm14", "xmm15", "xmm16", "xmm17", "xmm18", "xmm19", "xmm20", "xmm21", "xmm22", "xmm23", "xmm30", \
      "xmm31"

// Sources: two dwords broadcast to every lane (values that keep the fp accumulators normal:
// no denormal or infinite result however long the loop runs).
#define DT_ZMM_LOOP(BODY, a_bits, b_bits, n)                                                      \
  asm volatile("vpbroadcastd %[a], %%zmm30\n\t"                                                   \
               "vpbroadcastd %[b], %%zmm31\n\t" DT_ACC24(DT_ZERO_ZMM) "1:\n\t" DT_ACC24(BODY)     \
               "dec %[n]\n\t"                                                                     \
               "jnz 1b\n\t"                                                                       \
               "vzeroupper\n\t"                                                                   \
               : [n] "+r"(n)                                                                      \
               : [a] "m"(a_bits), [b] "m"(b_bits)                                                 \
               : "cc", DT_ZMM_CLOBBERS)

__attribute__((target("avx512f,avx512vnni"))) void vpdpbusd_loop(int64_t n) {
  const uint32_t a = 0x03030303u, b = 0xfefefefeu;  // u8 3 × s8 -2
  DT_ZMM_LOOP(DT_VPDPBUSD, a, b, n);
}
__attribute__((target("avx512f"))) void vfmadd_zmm_loop(int64_t n) {
  const uint32_t a = 0x3f800000u, b = 0x33d6bf95u;  // 1.0f × 1e-7f
  DT_ZMM_LOOP(DT_VFMADD_ZMM, a, b, n);
}
__attribute__((target("avx512f,avx512bf16"))) void vdpbf16ps_loop(int64_t n) {
  const uint32_t a = 0x3f803f80u, b = 0x33d633d6u;  // bf16 pairs 1.0 × 1e-7
  DT_ZMM_LOOP(DT_VDPBF16PS, a, b, n);
}
// AVX2: 14 ymm outputs against ymm14, ymm15 (16 registers in all).
#define DT_YMM_LOOP(BODY, a_bits, b_bits, n)                                                                    \
  asm volatile("vpbroadcastd %[a], %%ymm14\n\t"                                                                \
               "vpbroadcastd %[b], %%ymm15\n\t" DT_ACC14(DT_ZERO_YMM) "1:\n\t" DT_ACC14(BODY)                 \
               "dec %[n]\n\t"                                                                                  \
               "jnz 1b\n\t"                                                                                    \
               "vzeroupper\n\t"                                                                                \
               : [n] "+r"(n)                                                                                   \
               : [a] "m"(a_bits), [b] "m"(b_bits)                                                              \
               : "cc", "xmm0", "xmm1", "xmm2", "xmm3", "xmm4", "xmm5", "xmm6", "xmm7", "xmm8", "xmm9", "xmm10", \
                 "xmm11", "xmm12", "xmm13", "xmm14", "xmm15")

void vfmadd_ymm_loop(int64_t n) {
  const uint32_t a = 0x3f800000u, b = 0x33d6bf95u;
  DT_YMM_LOOP(DT_VFMADD_YMM, a, b, n);
}
// The AVX2 int8 kernels multiply sign-extended pairs with vpmaddwd (16 multiply-adds per
// ymm, then a vpaddd): its rate alone bounds them. Not accumulating, so the outputs carry
// no chain; renaming makes them independent anyway.
void vpmaddwd_ymm_loop(int64_t n) {
  const uint32_t a = 0x00030003u, b = 0xfffefffeu;
  DT_YMM_LOOP(DT_VPMADDWD_YMM, a, b, n);
}

#define DT_ADD10 "add %[one], %[x]\n\t" "add %[one], %[x]\n\t" "add %[one], %[x]\n\t" "add %[one], %[x]\n\t" \
  "add %[one], %[x]\n\t" "add %[one], %[x]\n\t" "add %[one], %[x]\n\t" "add %[one], %[x]\n\t" "add %[one], %[x]\n\t" \
  "add %[one], %[x]\n\t"
// 100 dependent register adds per iteration (register, not immediate: some cores fold
// small immediate adds at rename, which would make the chain faster than the clock).
void add_chain(int64_t n) {
  uint64_t x = 0;
  const uint64_t one = 1;
  asm volatile("1:\n\t" DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10
               "dec %[n]\n\t"
               "jnz 1b\n\t"
               : [n] "+r"(n), [x] "+r"(x)
               : [one] "r"(one)
               : "cc");
}

}  // namespace

int arch_probe_loops(ProbeLoop* out, int max) {
  const uint32_t f = kern::cpu_feature_bits();
  const bool zmm = (f & kern::kCpuAvx512) != 0;
  int n = 0;
  auto add = [&](const ProbeLoop& l) {
    if (n < max) out[n++] = l;
  };
  if (zmm && (f & kern::kCpuAvx512Vnni)) add({"vpdpbusd zmm", "int8", 2.0 * 64, 24, vpdpbusd_loop});
  if (zmm && (f & kern::kCpuAvx512Bf16)) add({"vdpbf16ps zmm", "bf16", 2.0 * 32, 24, vdpbf16ps_loop});
  if (zmm) add({"vfmadd231ps zmm", "fp32", 2.0 * 16, 24, vfmadd_zmm_loop});
  if (!zmm && (f & kern::kCpuAvx2)) {
    add({"vpmaddwd ymm", "int8", 2.0 * 16, 14, vpmaddwd_ymm_loop});
    add({"vfmadd231ps ymm", "fp32", 2.0 * 8, 14, vfmadd_ymm_loop});
  }
  return n;
}

ClockLoop arch_clock_loop() { return {100, add_chain}; }

}  // namespace bench
}  // namespace dtrt
#endif  // __x86_64__
