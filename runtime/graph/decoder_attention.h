// The decoder's fast masked attention: the tile schedule of runtime/graph/decoder_tiles.h
// run on the active kernel set's GEMM and softmax (runtime/kernels/dispatch.h), the way
// kern::attention_f32 runs the ViT's unmasked attention. The oracle is the scalar tiled
// kernel (runtime/kernels/ref/masked_attention.h); tests/unit/decoder_attention_test.cc
// compares the two.
//
// Per query tile: the key tiles it may see (summary kTileAll) are merged into runs of
// consecutive keys; S = Q·Kᵀ is computed run by run into one row block (only the allowed
// columns, so nothing masked is ever computed), one softmax over the row block, then
// O = Σ_runs P_run · V_run, as Linears over Vᵀ (transposed once per call). A query tile whose row of the summary holds a
// mixed tile is handed to the scalar kernel instead (the decoder's schedule has none); a
// query tile that may see nothing gives zeros.
#pragma once
#include <cstddef>
#include <cstdint>

#include "runtime/kernels/dispatch.h"
#include "runtime/kernels/ref/masked_attention.h"

namespace dtrt {

// Scratch (bytes, 64-byte aligned) for tiles of at most max_q_tile queries / max_k_tile keys
// (at least the schedule's largest tiles) over nk keys.
size_t masked_attention_gemm_scratch_bytes(int64_t max_q_tile, int64_t max_k_tile, int64_t nk, int64_t hd);

void masked_attention_gemm_f32(const kern::KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk,
                               const float* v, int64_t ldv, int64_t hd, float scale, const ref::MaskTiles& tiles,
                               int32_t qt_begin, int32_t qt_end, void* scratch, float* out, int64_t ldo);

// The int8 version (an int8 model's decoder): ref::masked_attention_s8's arithmetic
// (runtime/kernels/ref/masked_attention.h), both products through ks.linear_s8 as in
// kern::attention_s8. Keys and values are quantised once per call, so a call should cover
// a whole head. Per query tile, the allowed columns of the quantised Vᵀ are gathered once
// (with a row of ones that returns Σ pq), then per block of ref::kAttnBlockS8 queries:
// S over the allowed runs side by side, exponentials, one int8 product with the gathered
// values. Mixed tiles go to the scalar kernel, as in the fp32 version.
size_t masked_attention_gemm_s8_scratch_bytes(int64_t max_q_tile, int64_t nk, int64_t hd);

// Its values' quantisation: ref::quantize_value_channels_s8 of v [nk][hd] (row stride ldv)
// into Vᵀ, vt [hd][nk], scales sv [hd]. Not a KernelSet entry (every set would have to fill
// it, and only x86-avx512 has a fast one: the reference reads a column at a time).
void masked_quantize_values_s8(const kern::KernelSet& ks, const float* v, int64_t ldv, int64_t nk, int64_t hd,
                               int8_t* vt, float* sv);

void masked_attention_gemm_s8(const kern::KernelSet& ks, const float* q, int64_t ldq, const float* k, int64_t ldk,
                              const float* v, int64_t ldv, int64_t hd, float scale, const ref::MaskTiles& tiles,
                              int32_t qt_begin, int32_t qt_end, void* scratch, float* out, int64_t ldo);

}  // namespace dtrt
