// dt-bench-micro: Google Benchmark micro benchmarks of the hot kernels, every kernel set
// this CPU runs (scalar, x86-avx2, x86-avx512 / arm-neon), at the ecu shapes:
//   Linear f32 / bf16 / int8 at the ViT fc1 shape (M=256 rows of 4224, K=384, N=1536),
//   one attention head (704 tokens, hd 64; fp32 and int8), softmax rows, GELU, LayerNorm, MSDA (64 cells).
// Counters: items = multiply-adds (or elements), so "items/s" ×2 is GOP/s for the GEMMs.
//   dt-bench-micro [--benchmark_filter=REGEX] [--benchmark_format=json] (any --benchmark_* option)
// Built without Google Benchmark, it prints a note and exits 0: on non-x86 targets unless
// -DDTRT_GBENCH (the aarch64 cross compiler sees the host's benchmark header, not its library).
#if __has_include(<benchmark/benchmark.h>) && (defined(__x86_64__) || defined(DTRT_GBENCH))
#include <benchmark/benchmark.h>

#include <cstring>
#include <string>
#include <vector>

#include "host/cli.h"
#include "host/seeded_init.h"
#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/quant_types.h"

using namespace dtrt;

namespace {

struct Buf {
  std::vector<uint8_t> s;
  void* p;
  explicit Buf(size_t n) : s(n + 64) { p = s.data() + (64 - reinterpret_cast<uintptr_t>(s.data()) % 64) % 64; }
};

std::vector<float> rnd(size_t n, uint64_t seed) {
  SplitMix64 r{seed};
  std::vector<float> v(n);
  for (float& x : v) x = r.uniform(-1, 1);
  return v;
}

constexpr int64_t kM = 256, kK = 384, kN = 1536;

void linear_f32(benchmark::State& st, const kern::KernelSet* ks) {
  auto x = rnd(kM * kK, 1), w = rnd(kN * kK, 2), b = rnd(kN, 3);
  std::vector<float> y(kM * kN);
  Buf pack(kern::linear_pack_bytes(kK));
  for (auto _ : st) ks->linear_f32(x.data(), kM, kK, kK, w.data(), kK, b.data(), kN, y.data(), kN, kern::Act::kNone, pack.p);
  st.SetItemsProcessed(st.iterations() * kM * kK * kN);
}
// tile: "" runs the set's bf16 Linear as chosen; "vdpbf16ps" / "widen" forces x86-avx512's tile.
void linear_bf16(benchmark::State& st, const kern::KernelSet* ks, const char* tile) {
  if (*tile && !kern::select_bf16_linear_tile(tile)) {
    st.SkipWithError("this CPU has no x86-avx512 bf16 tile choice");
    return;
  }
  auto x = rnd(kM * kK, 1), wf = rnd(kN * kK, 2), b = rnd(kN, 3);
  std::vector<uint16_t> w(wf.size());
  for (size_t i = 0; i < w.size(); ++i) w[i] = f32_to_bf16(wf[i]);
  std::vector<float> y(kM * kN);
  Buf pack(kern::linear_pack_bytes(kK));
  for (auto _ : st) ks->linear_bf16(x.data(), kM, kK, kK, w.data(), b.data(), kN, y.data(), kN, kern::Act::kNone, pack.p);
  st.SetItemsProcessed(st.iterations() * kM * kK * kN);
  if (*tile) kern::select_bf16_linear_tile("auto");
}
void linear_s8(benchmark::State& st, const kern::KernelSet* ks) {
  auto x = rnd(kM * kK, 1), wf = rnd(kN * kK, 2), b = rnd(kN, 3);
  std::vector<int8_t> w(wf.size());
  std::vector<float> sc(kN), deq(kN);
  ref::quantize_weight_s8(wf.data(), kN, kK, w.data(), sc.data());
  for (int64_t n = 0; n < kN; ++n) deq[n] = sc[n] * 0.01f;
  std::vector<int32_t> wsum(kN);
  ref::weight_row_sums_s8(w.data(), kN, kK, wsum.data());
  std::vector<float> y(kM * kN);
  Buf pack(kern::linear_pack_bytes(kK));
  for (auto _ : st)
    ks->linear_s8(x.data(), kM, kK, kK, 0.01f, w.data(), deq.data(), wsum.data(), b.data(), kN, y.data(), kN,
                  kern::Act::kNone, nullptr, 0, pack.p);
  st.SetItemsProcessed(st.iterations() * kM * kK * kN);
}
// One ViT head: fp32 (kern::attention_f32), int8 (kern::attention_s8, quantisation
// included) or int8 through the composite of two int8 Linears (the same arithmetic as a
// fused set's kernel: their ratio in one run).
enum class Head { kF32, kS8, kS8Composite };
void attention(benchmark::State& st, const kern::KernelSet* ks, Head head) {
  const int64_t n = 704, hd = 64, ld = 3 * 384;
  auto qkv = rnd(n * ld, 4);
  std::vector<float> o(n * 384);
  const bool s8 = head != Head::kF32;
  Buf scratch(s8 ? kern::attention_s8_scratch_bytes(n, hd) : kern::attention_scratch_bytes(n, hd));
  auto fn = head == Head::kF32 ? kern::attention_f32 : head == Head::kS8 ? kern::attention_s8
                                                                         : kern::attention_s8_composite;
  for (auto _ : st)
    fn(*ks, qkv.data(), ld, qkv.data() + 384, ld, qkv.data() + 768, ld, n, n, hd, 0.125f, scratch.p, o.data(), 384);
  st.SetItemsProcessed(st.iterations() * 2 * n * n * hd);
}
void softmax(benchmark::State& st, const kern::KernelSet* ks) {
  auto x = rnd(64 * 704, 5);
  for (auto _ : st) ks->softmax_f32(x.data(), 64, 704, 704, 0.125f);
  st.SetItemsProcessed(st.iterations() * 64 * 704);
}
void gelu(benchmark::State& st, const kern::KernelSet* ks) {
  auto x = rnd(64 * 1536, 6);
  for (auto _ : st) {
    std::vector<float> y = x;
    ks->gelu_f32(y.data(), static_cast<int64_t>(y.size()));
    benchmark::DoNotOptimize(y.data());
  }
  st.SetItemsProcessed(st.iterations() * 64 * 1536);
}
void layernorm(benchmark::State& st, const kern::KernelSet* ks) {
  auto x = rnd(64 * 384, 7), g = rnd(384, 8), b = rnd(384, 9);
  std::vector<float> y(x.size());
  for (auto _ : st) ks->layernorm_f32(x.data(), 64, 384, g.data(), b.data(), 1e-5f, y.data());
  st.SetItemsProcessed(st.iterations() * 64 * 384);
}
void msda(benchmark::State& st, const kern::KernelSet* ks) {
  const int32_t hw[8] = {32, 88, 16, 44, 8, 22, 4, 11};
  const int64_t start[4] = {0, 2816, 3520, 3696}, keys = 3740, H = 8, hd = 32, L = 4, P = 8, nq = 64;
  auto v = rnd(keys * H * hd, 10), loc = rnd(nq * H * L * P * 2, 11), aw = rnd(nq * H * L * P, 12);
  for (float& l : loc) l = 0.5f + 0.4f * l;
  std::vector<float> out(nq * H * hd);
  const ref::MsdaLevels lv{4, hw, start};
  for (auto _ : st) ks->msda_hm_f32(v.data(), keys, lv, H, hd, loc.data(), aw.data(), nq, P, out.data(), false);
  st.SetItemsProcessed(st.iterations() * nq * H * L * P * 4 * hd);
}

void register_all() {
  const kern::KernelSet* sets[kern::kMaxKernelSets];
  const int n = kern::available_kernels(sets, kern::kMaxKernelSets);
  for (int i = 0; i < n; ++i) {
    const kern::KernelSet* ks = sets[i];
    const std::string p = ks->name;
    const bool slow = ks == kern::scalar_kernels();
    auto* b1 = benchmark::RegisterBenchmark((p + "/linear_f32/256x384x1536").c_str(), linear_f32, ks);
    auto* b2 = benchmark::RegisterBenchmark((p + "/linear_bf16/256x384x1536").c_str(), linear_bf16, ks, "");
    if (ks == kern::avx512_kernels())  // both bf16 tiles, whichever the measured rate chose
      for (const char* tile : {"vdpbf16ps", "widen"})
        benchmark::RegisterBenchmark((p + "/linear_bf16_" + tile + "/256x384x1536").c_str(), linear_bf16, ks, tile);
    auto* b3 = benchmark::RegisterBenchmark((p + "/linear_s8/256x384x1536").c_str(), linear_s8, ks);
    auto* b4 = benchmark::RegisterBenchmark((p + "/attention/704x64").c_str(), attention, ks, Head::kF32);
    auto* b5 = benchmark::RegisterBenchmark((p + "/attention_s8/704x64").c_str(), attention, ks, Head::kS8);
    if (ks->attention_s8 != kern::attention_s8_composite)
      benchmark::RegisterBenchmark((p + "/attention_s8_composite/704x64").c_str(), attention, ks, Head::kS8Composite);
    benchmark::RegisterBenchmark((p + "/softmax/64x704").c_str(), softmax, ks);
    benchmark::RegisterBenchmark((p + "/gelu/98304").c_str(), gelu, ks);
    benchmark::RegisterBenchmark((p + "/layernorm/64x384").c_str(), layernorm, ks);
    benchmark::RegisterBenchmark((p + "/msda/64cells").c_str(), msda, ks);
    if (slow)
      for (auto* b : {b1, b2, b3, b4, b5}) b->Iterations(1);
  }
}

}  // namespace

int main(int argc, char** argv) {
  Cli cli("dt-bench-micro", "Google Benchmark micro benchmarks of the hot kernels on every kernel set this CPU runs.");
  cli.footer("Every --benchmark_* option of Google Benchmark is passed on (e.g. --benchmark_filter=REGEX,\n"
             "--benchmark_format=json); run with --benchmark_list_tests=true for the names.");
  std::vector<std::string> rest;
  cli.keep_unknown(&rest);
  if (const int rc = cli.parse(argc, argv); rc != kCliContinue) return rc;
  std::vector<char*> bargv{argv[0]};
  for (std::string& r : rest) {
    if (r.rfind("--benchmark_", 0) != 0) {
      std::fprintf(stderr, "dt-bench-micro: unknown option '%s' (run dt-bench-micro --help)\n", r.c_str());
      return kExitUsage;
    }
    bargv.push_back(&r[0]);
  }
  int bargc = static_cast<int>(bargv.size());
  register_all();
  benchmark::Initialize(&bargc, bargv.data());
  const char* tile = kern::bf16_linear_tile();
  std::printf("dt-bench-micro: cpu %s%s%s\n", kern::cpu_features(), *tile ? "; x86-avx512 bf16 tile: " : "", tile);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
#else
#include <cstdio>

#include "host/cli.h"

int main(int argc, char** argv) {
  dtrt::Cli cli("dt-bench-micro", "Google Benchmark micro benchmarks (this build has no Google Benchmark).");
  if (const int rc = cli.parse(argc, argv); rc != dtrt::kCliContinue) return rc;
  std::printf("dt-bench-micro: built without Google Benchmark (non-x86 target); nothing to run\n");
  return 0;
}
#endif
