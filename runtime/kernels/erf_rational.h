// The coefficients of the AVX-512 erf (runtime/kernels/x86/avx512_common.h, erf_ps), which
// the exact GELU of that set uses: erf(z) ≈ z·P(z²)/Q(z²) for |z| ≤ kZMax, z clamped there
// (beyond it erf rounds to ±1 in float) and the result clamped to [−1, 1]. P and Q of degree
// 5 in z², fitted by tools/fit/erf_rational.py (least squares towards the least maximum error:
// 1.6e-8 in double; 3.2e-7 evaluated in float, measured 3.2e-7 against std::erf in double).
// It replaced Abramowitz & Stegun 7.1.26 (a division and an exp: 27 operations against 15),
// which the NEON sets still use (runtime/kernels/arm/norm_act_neon.cc): GELU 1.5–1.7× faster.
#pragma once

namespace dtrt {
namespace kern {
namespace erf_rational {

constexpr float kZMax = 3.92f;
constexpr float kP[6] = {1.128379024e+00f, 1.927475480e-01f, 5.305768030e-02f,
                         3.867430108e-03f, 2.874269084e-04f, 2.034455202e-06f};  // (z²)^0 … (z²)^5
constexpr float kQ[6] = {1.000000000e+00f, 5.041497475e-01f, 1.150772219e-01f,
                         1.517055455e-02f, 1.187835417e-03f, 3.806495279e-05f};

}  // namespace erf_rational
}  // namespace kern
}  // namespace dtrt
