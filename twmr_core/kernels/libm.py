"""Branch-free elementary functions for the SIMD loops of :mod:`twmr_core.kernels.fast`.

sin, cos (fdlibm kernels, Cody-Waite reduction) and exp (Cody-Waite, Taylor polynomial, 2^k
built from its exponent bits), each within about one ulp of libm and free of branches, so that
LLVM vectorises the loops that call them across individuals.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic, overload

from .jitcache import njit

FASTMATH = {"contract"}  # FMA contraction only: no reassociation, IEEE NaN and inf kept

TH_LIM = 1.6e6            # |angle| [rad] below which the Cody-Waite reduction is exact
D_LIM = 0.785             # |rotation| [rad] the kernel polynomials cover (< pi/4)

# pi/2 split for Cody-Waite (fdlibm e_rem_pio2.c): PIO2_1 has 33 bits, so n PIO2_1 is exact
# for |n| < 2^20, i.e. |x| < 2^20 pi/2 = 1.647e6.
INV_PIO2 = 6.36619772367581382433e-01
PIO2_1 = 1.57079632673412561417e+00
PIO2_1T = 6.07710050650619224932e-11
# fdlibm k_sin.c / k_cos.c minimax coefficients on [-pi/4, pi/4].
S1, S2, S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
S4, S5, S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
C1, C2, C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
C4, C5, C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
# exp: x = k ln2 + r, |r| <= ln2 / 2; LN2_HI has trailing zeros so that k LN2_HI is exact.
LOG2E = 1.44269504088896338700e+00
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
EXP_LO = -745.1332191019412    # exp(x) rounds to 0 below this [-]
EXP_HI = 709.782712893384      # exp(x) overflows above this [-]


def _pow2(k):
    """2^k for a normal exponent, -1022 <= k <= 1023 (what NUMBA_DISABLE_JIT runs)."""
    return math.ldexp(1.0, k)


@intrinsic
def _bits_to_double(typingctx, bits):
    """The float64 whose IEEE bit pattern is the int64 ``bits`` (a register move, no memory)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@overload(_pow2, jit_options={"no_cpython_wrapper": True, "no_cfunc_wrapper": True})
def _pow2_jit(k):
    """2^k exactly, from its biased exponent k + 1023 in bits 52..62: integer vector operations
    where a table lookup would be a gather."""
    def impl(k):
        return _bits_to_double((k + 1023) << 52)
    return impl


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH)
def _ksin(x):
    """sin x for |x| <= pi/4 (fdlibm __kernel_sin with a zero tail)."""
    z = x * x
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    return x + z * x * (S1 + z * r)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH)
def _kcos(x):
    """cos x for |x| <= pi/4 (fdlibm __kernel_cos with a zero tail)."""
    z = x * x
    w = z * z
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + z * r)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH)
def _sincos(x):
    """(cos x, sin x) for |x| <= TH_LIM; NaN in, NaN out."""
    fn = np.floor(x * INV_PIO2 + 0.5)
    r = (x - fn * PIO2_1) - fn * PIO2_1T
    s = _ksin(r)
    c = _kcos(r)
    q = fn - 4.0 * np.floor(fn * 0.25)  # quadrant 0..3
    odd = (q == 1.0) | (q == 3.0)
    sa = c if odd else s
    ca = s if odd else c
    sn = -sa if q >= 2.0 else sa
    cs = -ca if (q == 1.0) | (q == 2.0) else ca
    return cs, sn


# kernels.fast compiles this one once per flag set, and LLVM inlines those by force: it is past
# LLVM's own inlining threshold, and a call in a loop body stops the vectoriser
@njit(cache=True, nogil=True, error_model="numpy", fastmath=FASTMATH)
def _exp(x):
    """exp x, branch-free: Cody-Waite reduction, degree-13 Taylor polynomial (Estrin), 2^k from
    its bits."""
    # outside [EXP_LO, EXP_HI] (and for NaN) the result is 0, inf or x, selected at the end:
    # the lanes there compute on 0 instead of x, because at x < EXP_LO the scaling below
    # underflows, and a subnormal result costs a microcode assist per vector operation (the
    # NPID gain of a saturated run: most of its steps)
    xc = x if (x >= EXP_LO) & (x <= EXP_HI) else 0.0
    k = np.floor(xc * LOG2E + 0.5)
    r = (xc - k * LN2_HI) - k * LN2_LO
    # the Taylor polynomial 1 + r + r^2 q(r), q of degree 11 by Estrin's scheme: a dependent
    # chain of 6 multiply-adds instead of Horner's 13 (the step loops are latency-bound)
    r2 = r * r
    r4 = r2 * r2
    q0 = 1.0 / 2.0 + r * (1.0 / 6.0)
    q1 = 1.0 / 24.0 + r * (1.0 / 120.0)
    q2 = 1.0 / 720.0 + r * (1.0 / 5040.0)
    q3 = 1.0 / 40320.0 + r * (1.0 / 362880.0)
    q4 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0)
    q5 = 1.0 / 479001600.0 + r * (1.0 / 6227020800.0)
    q = (q0 + r2 * q1) + r4 * ((q2 + r2 * q3) + r4 * (q4 + r2 * q5))
    p = 1.0 + (r + r2 * q)
    # 2^k; near the ends of the range scale in two steps, so that p 2^k may be subnormal or
    # close to the largest double without a spurious 0 or inf (k is in -1076 .. 1024 for xc
    # in [EXP_LO, EXP_HI], so kk stays a normal exponent)
    ki = int(k)
    lo = ki < -1000
    hi = ki > 1000
    kk = ki + 64 if lo else (ki - 64 if hi else ki)
    y = p * _pow2(kk)
    y = y * 5.421010862427522e-20 if lo else (y * 1.8446744073709552e19 if hi else y)
    y = 0.0 if x < EXP_LO else y
    y = math.inf if x > EXP_HI else y
    return y if x == x else x
