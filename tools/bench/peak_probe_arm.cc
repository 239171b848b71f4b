// The aarch64 loops of the peak probe (tools/bench/peak_probe.h): inline asm with 24
// independent accumulators (v0–v23) against two constant sources (v30, v31), enough for
// a 4-cycle latency on 4 pipes (Neoverse V2) or 2 pipes at up to 12 cycles. Chosen from
// HWCAP (runtime/kernels/cpu_features.h).
// SDOT, SMMLA, BFDOT and BFMMLA are written as their encodings (.inst): the file is built
// for the armv8-a baseline like the rest of the tools, and the assembler rejects those
// mnemonics there (`.arch_extension` does not lift it for all of them in binutils 2.40);
// `aarch64-linux-gnu-objdump -d` shows the mnemonics.
#if defined(__aarch64__)
#include <cstdint>

#include "runtime/kernels/cpu_features.h"
#include "tools/bench/peak_probe_loops.h"

namespace dtrt {
namespace bench {
namespace {

#define DT_ACC24(X)                                                                                               \
  X(0) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15) X(16) X(17) X(18) X(19) \
      X(20) X(21) X(22) X(23)
#define DT_ZERO(i) "movi v" #i ".16b, #0\n\t"
// Vd += f(v30, v31): the base encoding | Rm = 31 << 16 | Rn = 30 << 5 | Rd.
#define DT_INST(base, i) ".inst " base " | (31 << 16) | (30 << 5) | " #i "\n\t"
#define DT_SDOT(i) DT_INST("0x4e809400", i)    // sdot   vi.4s, v30.16b, v31.16b
#define DT_SMMLA(i) DT_INST("0x4e80a400", i)   // smmla  vi.4s, v30.16b, v31.16b
#define DT_BFDOT(i) DT_INST("0x6e40fc00", i)   // bfdot  vi.4s, v30.8h, v31.8h
#define DT_BFMMLA(i) DT_INST("0x6e40ec00", i)  // bfmmla vi.4s, v30.8h, v31.8h
#define DT_FMLA(i) "fmla v" #i ".4s, v30.4s, v31.4s\n\t"

// Sources: a word in every lane (values that keep the fp accumulators normal however long
// the loop runs).
#define DT_NEON_LOOP(BODY, a_bits, b_bits, n)                                                                    \
  asm volatile("dup v30.4s, %w[a]\n\t"                                                                          \
               "dup v31.4s, %w[b]\n\t" DT_ACC24(DT_ZERO) "1:\n\t" DT_ACC24(BODY) "subs %[n], %[n], #1\n\t"      \
               "b.ne 1b\n\t"                                                                                    \
               : [n] "+r"(n)                                                                                    \
               : [a] "r"(a_bits), [b] "r"(b_bits)                                                               \
               : "cc", "v0", "v1", "v2", "v3", "v4", "v5", "v6", "v7", "v8", "v9", "v10", "v11", "v12", "v13", \
                 "v14", "v15", "v16", "v17", "v18", "v19", "v20", "v21", "v22", "v23", "v30", "v31")

void sdot_loop(int64_t n) { DT_NEON_LOOP(DT_SDOT, 0x03030303u, 0xfefefefeu, n); }
void smmla_loop(int64_t n) { DT_NEON_LOOP(DT_SMMLA, 0x03030303u, 0xfefefefeu, n); }
void bfdot_loop(int64_t n) { DT_NEON_LOOP(DT_BFDOT, 0x3f803f80u, 0x33d633d6u, n); }   // bf16 1.0 × 1e-7
void bfmmla_loop(int64_t n) { DT_NEON_LOOP(DT_BFMMLA, 0x3f803f80u, 0x33d633d6u, n); }
void fmla_loop(int64_t n) { DT_NEON_LOOP(DT_FMLA, 0x3f800000u, 0x33d6bf95u, n); }     // 1.0f × 1e-7f

#define DT_ADD10                                                                                                  \
  "add %[x], %[x], %[one]\n\t" "add %[x], %[x], %[one]\n\t" "add %[x], %[x], %[one]\n\t" "add %[x], %[x], %[one]\n\t" \
  "add %[x], %[x], %[one]\n\t" "add %[x], %[x], %[one]\n\t" "add %[x], %[x], %[one]\n\t" "add %[x], %[x], %[one]\n\t" \
  "add %[x], %[x], %[one]\n\t" "add %[x], %[x], %[one]\n\t"
// 100 dependent register adds per iteration: 1 per cycle.
void add_chain(int64_t n) {
  uint64_t x = 0;
  const uint64_t one = 1;
  asm volatile("1:\n\t" DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10 DT_ADD10
               "subs %[n], %[n], #1\n\t"
               "b.ne 1b\n\t"
               : [n] "+r"(n), [x] "+r"(x)
               : [one] "r"(one)
               : "cc");
}

}  // namespace

int arch_probe_loops(ProbeLoop* out, int max) {
  const uint32_t f = kern::cpu_feature_bits();
  int n = 0;
  auto add = [&](const ProbeLoop& l) {
    if (n < max) out[n++] = l;
  };
  // SMMLA: a 2×8 by 8×2 int8 block, 32 multiply-adds; SDOT: 4 × 4, 16; BFMMLA: 2×4 by 4×2,
  // 16; BFDOT: 4 × 2, 8; FMLA: 4.
  if (f & kern::kCpuI8mm) add({"smmla", "int8", 2.0 * 32, 24, smmla_loop});
  if (f & kern::kCpuDotprod) add({"sdot", "int8", 2.0 * 16, 24, sdot_loop});
  if (f & kern::kCpuBf16) add({"bfmmla", "bf16", 2.0 * 16, 24, bfmmla_loop});
  if (f & kern::kCpuBf16) add({"bfdot", "bf16", 2.0 * 8, 24, bfdot_loop});
  if (f & kern::kCpuAsimd) add({"fmla .4s", "fp32", 2.0 * 4, 24, fmla_loop});
  return n;
}

ClockLoop arch_clock_loop() { return {100, add_chain}; }

}  // namespace bench
}  // namespace dtrt
#endif  // __aarch64__
