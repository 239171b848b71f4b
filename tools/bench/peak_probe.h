// The instruction peak of this CPU, measured: the ceiling every roofline figure of dt-bench
// is divided by, so it must be one a kernel cannot beat.
//
// For each multiply-add instruction the CPU has (x86: vpdpbusd, vdpbf16ps, vfmadd231ps;
// aarch64: SDOT, SMMLA, BFDOT, BFMMLA, FMLA; cpuid / HWCAP say which), an inline-asm loop
// of 24 independent accumulators (enough to cover any of these latencies at 2 per cycle;
// the compiler cannot fold, spill or reorder asm) runs on 1 thread and on N threads at
// once. A dependent chain of register adds (1 per cycle on every core we know) gives the
// clock, so each rate is also reported as instructions per cycle. Best of several
// repetitions: load on a shared machine only lowers a rate, so the maximum is the
// estimate closest to the hardware's. Where no asm loop exists (another architecture), a
// C++ loop stands in and the note says so.
#pragma once
#include <string>
#include <vector>

namespace dtrt {
namespace bench {

struct InstructionPeak {
  std::string instruction;     // "vpdpbusd zmm"
  std::string precision;       // "int8", "bf16" or "fp32": what a stage of that precision runs on
  double ops_per_instruction;  // 2 per multiply-add (vpdpbusd zmm: 64 multiply-adds = 128)
  double gops_1t = 0, ipc_1t = 0;  // one thread: GOP/s and instructions per cycle
  double gops = 0, ipc = 0;        // `threads` threads at once: total GOP/s, IPC per thread
};

struct PeakProbe {
  int threads = 1;
  double clock_ghz = 0;      // one thread, from the dependent add chain
  double clock_ghz_all = 0;  // per thread, every thread running the chain at once
  bool plausible = true;     // false: clock or IPC outside what hardware does (an emulator?)
  std::string note;          // why the figures are not the hardware's, or ""
  std::vector<InstructionPeak> peaks;

  // The ceiling of a stage of `precision` ("int8", "bf16", "fp32") at 1 or `threads`
  // threads: its best instruction, or the fp32 FMA when that is faster (a kernel that
  // widens its inputs runs on FMAs). 0 when the probe measured nothing.
  double ceiling_gops(const std::string& precision, bool all_threads) const;
  // The best instruction of exactly `precision` (nullptr: none on this CPU).
  const InstructionPeak* best(const std::string& precision, bool all_threads) const;
};

// Takes about 0.2 s per instruction on real hardware (longer under an emulator, which the
// loop calibration adapts to).
PeakProbe measure_peaks(int threads);

}  // namespace bench
}  // namespace dtrt
