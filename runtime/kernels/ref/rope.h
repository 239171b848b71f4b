// DINOv3's 2D rotary position embedding (docs/model.md §1), fp32, scalar: the definition of
// KernelSet::rope_rotate_half_f32, which the graph calls (x86-avx512 has a vector one; in an
// int8 ViT the scalar rotation was ≈ 2 % of the frame).
//
//   rope_tables_dinov3: for an hp × wp patch grid (patch p = py·wp + px) and head dim hd,
//     cy = 2(py + ½)/hp − 1, cx = 2(px + ½)/wp − 1           patch centres, [−1, 1] per axis
//     ω_j = θ^(−4j/hd), j ∈ [0, hd/4)                        (HF: inv_freq; Meta: 1/periods)
//     a[p][j] = 2π·cy·ω_j,  a[p][hd/4 + j] = 2π·cx·ω_j       y frequencies first, then x
//     cos[p][i] = cos a[p][i], sin[p][i] = sin a[p][i], i ∈ [0, hd/2), in float64, stored f32.
//     (The public code tiles these twice to hd values; the second copy is the same numbers.)
//   rope_rotate_half_f32: in place, per row r (rows ldx floats apart) and head h, with
//     x = row + h·hd and half = hd/2 (the `rotate_half` convention: x·cos + rotate_half(x)·sin):
//       x'[i]        = x[i]·cos[r][i] − x[i + half]·sin[r][i]
//       x'[i + half] = x[i + half]·cos[r][i] + x[i]·sin[r][i],    i ∈ [0, half)
//     cos/sin rows are ldcs floats apart (one row per token).
#pragma once
#include <cstdint>

namespace dtrt {
namespace ref {

void rope_tables_dinov3(int64_t hp, int64_t wp, int64_t hd, double theta, float* cos_out, float* sin_out);
void rope_rotate_half_f32(float* x, int64_t rows, int64_t ldx, int64_t heads, int64_t hd, const float* cos_t,
                          const float* sin_t, int64_t ldcs);

}  // namespace ref
}  // namespace dtrt
