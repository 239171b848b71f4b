// What every *_avx512.cc kernel file starts with, and the register helpers more than one of
// them uses. Include it only from those files: the Makefile builds a file named *_avx512.cc
// with X86_AVX512_FLAGS, and the check below stops any other from compiling it. The helpers
// are in an unnamed namespace, so no symbol of theirs leaves an object (the per-ISA object
// check allows only a set's own kernels).
#pragma once

// GCC 12 warns inside its own AVX-512 headers (_mm512_undefined_* in masked intrinsics).
// The pragmas stay in force for the rest of the including file, as they did when each file
// wrote them itself.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
#include <immintrin.h>

#if !defined(__AVX512F__) || !defined(__AVX512BW__) || !defined(__AVX512VL__) || !defined(__AVX512VNNI__) || \
    !defined(__AVX512BF16__)
#error "avx512_common.h: the including file must be built with the AVX-512 flags (Makefile X86_AVX512_FLAGS)"
#endif

namespace dtrt {
namespace kern {
namespace avx512 {
namespace {

// In-register 16×16 transpose of 32-bit elements (unpack, then 128-bit lane shuffles):
// used by the fp32 pack and the bf16 tiles (gemm_avx512.cc, gemm_bf16_avx512.cc).
inline void transpose16(__m512* r) {
  __m512 t[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 4; ++i) {
    r[4 * i] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0x44);
    r[4 * i + 1] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0xee);
    r[4 * i + 2] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0x44);
    r[4 * i + 3] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0xee);
  }
  for (int h = 0; h < 2; ++h)
    for (int i = 0; i < 4; ++i) {
      t[8 * h + i] = _mm512_shuffle_f32x4(r[8 * h + i], r[8 * h + 4 + i], 0x88);
      t[8 * h + 4 + i] = _mm512_shuffle_f32x4(r[8 * h + i], r[8 * h + 4 + i], 0xdd);
    }
  for (int i = 0; i < 8; ++i) {
    r[i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0x88);
    r[8 + i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0xdd);
  }
}

}  // namespace
}  // namespace avx512
}  // namespace kern
}  // namespace dtrt
