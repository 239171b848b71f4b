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
}  // namespace kern
}  // namespace dtrt
