// The scratch of a fused int8 attention head (runtime/kernels/x86/attention_s8_avx512.cc):
// the parts, their sizes and order in one place, so that kern::attention_s8_scratch_bytes
// (built for the baseline) and the kernel (built with its ISA's flags) cannot disagree.
// Semantics are ref::attention_head_s8's (runtime/kernels/ref/attention.h).
//
// Keys and values are packed once per head in the dot-product layout of 4-byte groups:
// keys as [nk16/16 panels][G = hd4/4][16 keys][4 d], values as [nk4/4][hd16 channels][4 keys].
// A register tile of `mr` query rows keeps its scaled scores and then its quantised
// probabilities (u8, 0…127) in L1 between the two products.
#pragma once
#include <cstddef>
#include <cstdint>

namespace dtrt {
namespace kern {

// Query rows per register tile of the x86 fused head: its scratch holds this many score rows.
constexpr int64_t kFusedS8TileRows = 6;

struct FusedS8Layout {
  int64_t nk4, nk16, hd4, hd16;  // nk and hd rounded up to 4 and 16
  int8_t* kp;        // [nk16/16][hd4/4][16][4] keys, per-row int8 (0 past hd)
  int8_t* vp;        // [nk4/4][hd16][4]        values, per-channel int8 (0 past nk and hd)
  uint8_t* krow;     // [hd4]       one key row's int8 before it is packed
  float* sk;         // [nk16]      key scales
  int32_t* neg_ksum128;  // [nk16]  −128·Σ_d kq (the u8 query offset's correction)
  float* deq;        // [nk16]      sq·sk of the current query block
  float* sv;         // [hd16]      value scales
  uint8_t* qu;       // [block][hd4] the block's queries as u8 (q + 128)
  float* qs;         // [block]     their row scales
  float* s;          // [mr][nk16]  a tile's scaled scores, then exponentials
  uint8_t* pq;       // [mr][nk4]   a tile's quantised probabilities
  size_t bytes;      // everything, with room to align the base to 64 bytes
};

// base null: sizes only. block = ref::kAttnBlockS8, mr = the kernel's rows per tile (kFusedS8TileRows).
// static: each object has its own copy. An inline function would be a weak symbol, and the
// linker could then give the baseline callers the copy built with AVX-512 flags
// (tests/lib/check_isa_objects.sh).
static inline FusedS8Layout fused_s8_layout(void* base, int64_t nk, int64_t hd, int64_t block, int64_t mr) {
  FusedS8Layout l;
  l.nk4 = (nk + 3) / 4 * 4;
  l.nk16 = (nk + 15) / 16 * 16;
  l.hd4 = (hd + 3) / 4 * 4;
  l.hd16 = (hd + 15) / 16 * 16;
  size_t at = 0;
  auto take = [&](int64_t n, size_t elem) {
    const size_t p = at;
    at += (static_cast<size_t>(n) * elem + 63) / 64 * 64;
    return base ? static_cast<uint8_t*>(base) + p : nullptr;
  };
  l.kp = reinterpret_cast<int8_t*>(take(l.nk16 * l.hd4, 1));
  l.vp = reinterpret_cast<int8_t*>(take(l.nk4 * l.hd16, 1));
  l.krow = take(l.hd4, 1);
  l.sk = reinterpret_cast<float*>(take(l.nk16, sizeof(float)));
  l.neg_ksum128 = reinterpret_cast<int32_t*>(take(l.nk16, sizeof(int32_t)));
  l.deq = reinterpret_cast<float*>(take(l.nk16, sizeof(float)));
  l.sv = reinterpret_cast<float*>(take(l.hd16, sizeof(float)));
  l.qu = take(block * l.hd4, 1);
  l.qs = reinterpret_cast<float*>(take(block, sizeof(float)));
  l.s = reinterpret_cast<float*>(take(mr * l.nk16, sizeof(float)));
  l.pq = take(mr * l.nk4, 1);
  l.bytes = at + 64;
  return l;
}

}  // namespace kern
}  // namespace dtrt
