// The coefficients of the vector exp every fast kernel set shares (Cephes expf): x = n·ln2 + r
// with ln2 split in two (ln2_hi exact in float, so n·ln2_hi has no rounding error), |r| ≤ ln2/2,
// exp(r) ≈ 1 + r + r²·P(r) with P of degree 5. The AVX-512 and NEON kernels evaluate the same
// polynomial in the same order (runtime/kernels/x86/avx512_common.h, arm/norm_act_neon.cc), so
// their row exponentials, softmax and GELU agree with each other to the last bit but for the
// instructions' own rounding, and with std::exp to 3e-7 relative.
#pragma once

namespace dtrt {
namespace kern {
namespace exp_poly {

constexpr float kLog2e = 1.44269504088896341f;
constexpr float kLn2Hi = 0.693359375f;
constexpr float kLn2Lo = -2.12194440e-4f;
constexpr float kP[6] = {1.9875691500e-4f, 1.3981999507e-3f, 8.3334519073e-3f,
                         4.1665795894e-2f, 1.6666665459e-1f, 5.0000001201e-1f};  // P(r), highest power first
constexpr float kClamp = 88.0f;  // |x| beyond: exp over- or underflows float

}  // namespace exp_poly

// The int8 attentions' probabilities only need e = exp(d), d = s − max ≤ 0, as far as
// P = round(127·e) can tell: a 2^f polynomial of degree 5 with 1 as its constant term
// (so that e = 1 exactly at the row's maximum), fitted for the least maximum relative error
// on |f| ≤ 1/2 (1.8e-7 evaluated in float, as close to std::exp as exp_ps). d·log2e = n + f.
// Degree 4 (2.8e-6) was measured too: twice the int8 full mode's set-against-scalar noise
// of the tiny model (QuantModel.FullModeInt8EveryKernelSetAgreesWithScalar), so not taken.
namespace exp2_probs {

constexpr float kLog2e = 1.44269504088896341f;
constexpr float kP[5] = {1.32647e-3f, 9.67151e-3f, 5.550734e-2f, 2.4022242e-1f, 6.93147e-1f};  // f⁵ … f¹, then 1
constexpr float kFloor = -126.0f;  // d·log2e below it (or NaN): 2^-126, far below half a step

}  // namespace exp2_probs
}  // namespace kern
}  // namespace dtrt
