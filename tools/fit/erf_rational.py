#!/usr/bin/python3
"""Fit the rational erf of runtime/kernels/erf_rational.h and report its error.

erf(z) ~ z * P(z^2) / Q(z^2) on 0 <= z <= 3.92 (beyond, erf rounds to +-1 in float), P of
degree 5 and Q of degree 5 in z^2 with Q(0) = 1. The fit is linearised least squares
(Sanathanan-Koerner: each pass divides the residual z*P - erf*Q by the previous Q) with
Lawson's reweighting towards the least maximum error. Prints the coefficients as C++ float
literals, the fit's maximum error in double, and the error of the float evaluation (each
operation rounded to float, as without FMA: a bound for the kernel's Horner with FMA).

Run with Debian's Python (python3-numpy): /usr/bin/python3 tools/fit/erf_rational.py
"""
import math

import numpy as np

Z_MAX = 3.92
DEG_P, DEG_Q = 5, 5


def fit(z, y, passes=40):
    u = z * z
    q_prev = np.ones_like(z)
    lawson = np.ones_like(z)
    for _ in range(passes):
        a = np.hstack([z[:, None] * u[:, None] ** np.arange(DEG_P + 1),
                       -(y[:, None] * u[:, None] ** np.arange(1, DEG_Q + 1))])
        w = (lawson / q_prev)[:, None]
        sol, *_ = np.linalg.lstsq(a * w, y * w[:, 0], rcond=None)
        p, q = sol[:DEG_P + 1], np.concatenate([[1.0], sol[DEG_P + 1:]])
        q_prev = np.polyval(q[::-1], u)
        err = z * np.polyval(p[::-1], u) / q_prev - y
        lawson = lawson * np.sqrt(np.abs(err)) + 1e-30
        lawson /= lawson.max()
    return p, q, np.abs(err).max()


def float_error(p, q):
    pf, qf = p.astype(np.float32), q.astype(np.float32)
    z = np.linspace(0.0, Z_MAX, 400001).astype(np.float32)
    u = z * z
    pv = np.full_like(z, pf[-1])
    for c in pf[-2::-1]:
        pv = (pv * u + c).astype(np.float32)
    qv = np.full_like(z, qf[-1])
    for c in qf[-2::-1]:
        qv = (qv * u + c).astype(np.float32)
    r = np.minimum((z * pv / qv).astype(np.float32), np.float32(1.0))
    ref = np.array([math.erf(float(v)) for v in z])
    return np.abs(r - ref).max()


def main():
    z = np.linspace(0.0, Z_MAX, 20001)
    y = np.array([math.erf(v) for v in z])
    p, q, err = fit(z, y)
    print("constexpr float kP[%d] = {%s};  // z^0 ... z^%d (in z^2)" %
          (DEG_P + 1, ", ".join("%.9ef" % v for v in p), 2 * DEG_P))
    print("constexpr float kQ[%d] = {%s};" % (DEG_Q + 1, ", ".join("%.9ef" % v for v in q)))
    print("fit: max |error| %.3g (double); evaluated in float: %.3g" % (err, float_error(p, q)))


if __name__ == "__main__":
    main()
