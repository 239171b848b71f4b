// What an architecture's probe file (peak_probe_x86.cc, peak_probe_arm.cc) gives the
// portable driver (peak_probe.cc): its asm loops, the ones this CPU runs.
#pragma once
#include <cstdint>

namespace dtrt {
namespace bench {

struct ProbeLoop {
  const char* instruction;
  const char* precision;
  double ops_per_instruction;      // 2 per multiply-add
  int instructions_per_iteration;  // of `run`'s loop body
  void (*run)(int64_t iterations);
};

// The loops of the instructions this CPU has, into out[0..max); returns how many (0 on an
// architecture without asm loops: the driver's C++ fallback stands in).
int arch_probe_loops(ProbeLoop* out, int max);
// A dependent chain of adds_per_iteration register adds per iteration (1 add per cycle);
// nullptr where there is none.
struct ClockLoop {
  int adds_per_iteration;
  void (*run)(int64_t iterations);
};
ClockLoop arch_clock_loop();

}  // namespace bench
}  // namespace dtrt
