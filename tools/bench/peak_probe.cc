// The portable half of the peak probe (tools/bench/peak_probe.h): loop calibration,
// threads, best-of timing, IPC from the measured clock, and the C++ fallback for an
// architecture without asm loops (peak_probe_x86.cc, peak_probe_arm.cc give those).
#include "tools/bench/peak_probe.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <thread>

#include "tools/bench/peak_probe_loops.h"

namespace dtrt {
namespace bench {

#if !defined(__x86_64__) && !defined(__aarch64__)
int arch_probe_loops(ProbeLoop*, int) { return 0; }
ClockLoop arch_clock_loop() { return {0, nullptr}; }
#endif

namespace {

constexpr int kRepeats = 15;
constexpr double kLoopSeconds = 0.004;  // one timed run: short, so that some run in a scheduler slice of its own

double seconds_now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// The fallback: 8 independent fp32 multiply-add chains in C++ (the compiler may vectorise
// or not; the note says the figure is not an instruction peak).
void scalar_loop(int64_t n) {
  float acc[8] = {0, 1, 2, 3, 4, 5, 6, 7};
  volatile float src = 1e-7f;
  const float b = src;
  for (int64_t i = 0; i < n; ++i)
    for (float& a : acc) a = a * 0.9999999f + b;
  volatile float sink = acc[0] + acc[7];
  (void)sink;
}

// Iterations for one run of about kLoopSeconds (an emulator runs fewer).
int64_t calibrate(void (*run)(int64_t)) {
  int64_t n = 256;
  for (;;) {
    const double t0 = seconds_now();
    run(n);
    const double dt = seconds_now() - t0;
    if (dt > kLoopSeconds / 4 || n > (int64_t(1) << 40)) return std::max<int64_t>(1, int64_t(n * kLoopSeconds / dt));
    n *= 4;
  }
}

// Iterations per second of `run` on each of `threads` threads started together, each
// thread's best of kRepeats, summed (load only slows a thread, so its best run is the
// closest to the hardware).
double iterations_per_second(void (*run)(int64_t), int64_t n, int threads) {
  std::vector<double> best(threads, 0);
  for (int rep = 0; rep < kRepeats; ++rep) {
    std::atomic<int> ready{0};
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t)
      pool.emplace_back([&, t] {
        ready.fetch_add(1);
        while (ready.load() < threads) std::this_thread::yield();
        const double t0 = seconds_now();
        run(n);
        best[t] = std::max(best[t], n / (seconds_now() - t0));
      });
    for (std::thread& th : pool) th.join();
  }
  double sum = 0;
  for (double b : best) sum += b;
  return sum;
}

void check_plausible(PeakProbe* p) {
  if (p->clock_ghz <= 0) {
    p->plausible = false;
    p->note = "no clock loop on this architecture: no IPC; GOP/s only";
    return;
  }
  if (p->clock_ghz < 0.3 || p->clock_ghz > 7) {
    p->plausible = false;
    p->note = "the add chain gives an implausible clock (an emulator?): IPC and GOP/s are not the hardware's";
    return;
  }
  for (const InstructionPeak& i : p->peaks)
    if (i.ipc_1t < 0.05 || i.ipc_1t > 8) {
      p->plausible = false;
      p->note = "implausible instructions per cycle (an emulator?): the figures are not the hardware's";
      return;
    }
}

}  // namespace

const InstructionPeak* PeakProbe::best(const std::string& precision, bool all_threads) const {
  const InstructionPeak* b = nullptr;
  for (const InstructionPeak& i : peaks)
    if (i.precision == precision && (!b || (all_threads ? i.gops > b->gops : i.gops_1t > b->gops_1t))) b = &i;
  return b;
}

double PeakProbe::ceiling_gops(const std::string& precision, bool all_threads) const {
  double c = 0;
  for (const char* p : {precision.c_str(), "fp32"})
    if (const InstructionPeak* i = best(p, all_threads)) c = std::max(c, all_threads ? i->gops : i->gops_1t);
  return c;
}

PeakProbe measure_peaks(int threads) {
  PeakProbe p;
  p.threads = std::max(1, threads);
  const ClockLoop clock = arch_clock_loop();
  if (clock.run) {
    const int64_t n = calibrate(clock.run);
    p.clock_ghz = iterations_per_second(clock.run, n, 1) * clock.adds_per_iteration / 1e9;
    p.clock_ghz_all = iterations_per_second(clock.run, n, p.threads) * clock.adds_per_iteration / p.threads / 1e9;
  }
  ProbeLoop loops[8];
  int n_loops = arch_probe_loops(loops, 8);
  if (n_loops == 0) {
    loops[0] = {"C++ fp32 multiply-add (fallback)", "fp32", 2.0, 8, scalar_loop};
    n_loops = 1;
    p.note = "no asm loops for this architecture: a C++ loop stands in and may under-read";
  }
  for (int l = 0; l < n_loops; ++l) {
    const ProbeLoop& loop = loops[l];
    const int64_t n = calibrate(loop.run);
    const double per_iteration = loop.instructions_per_iteration * loop.ops_per_instruction;
    InstructionPeak ip{loop.instruction, loop.precision, loop.ops_per_instruction};
    ip.gops_1t = iterations_per_second(loop.run, n, 1) * per_iteration / 1e9;
    ip.gops = p.threads == 1 ? ip.gops_1t : iterations_per_second(loop.run, n, p.threads) * per_iteration / 1e9;
    if (p.clock_ghz > 0) {
      ip.ipc_1t = ip.gops_1t / loop.ops_per_instruction / p.clock_ghz;
      const double clock_all = p.threads == 1 ? p.clock_ghz : p.clock_ghz_all;
      ip.ipc = clock_all > 0 ? ip.gops / p.threads / loop.ops_per_instruction / clock_all : 0;
    }
    p.peaks.push_back(ip);
  }
  if (p.note.empty()) check_plausible(&p);
  else p.plausible = false;
  return p;
}

}  // namespace bench
}  // namespace dtrt
