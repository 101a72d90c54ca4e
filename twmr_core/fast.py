"""Fast batch evaluator: the SPEC §7 step loop over a population, vectorised across individuals.

This is an optimised re-implementation of :func:`twmr_core.simulation._run` for the common GA
configuration (no DC motor, no measurement noise; disturbance, saturation and anti-windup are
supported). The reference kernel stays the definition; this one must agree with it to rounding.

How it is fast
--------------
- Structure of arrays in fixed blocks of ``BLOCK`` individuals. Every per-individual quantity is
  one row of a flat work buffer at a compile-time offset, and the inner loop runs over the
  ``BLOCK`` lanes with a constant trip count, so LLVM proves the rows disjoint (no runtime alias
  checks) and emits SIMD code across individuals. The reference samples (``refs``, including
  cos/sin of theta_r) are shared by the whole population and read once per step.
- One sine/cosine pair per step. cos/sin(theta_e) come from the identity
  cos(theta_r - theta) = cos theta_r cos theta + sin theta_r sin theta (the wrap is a 2 pi shift).
  The RK4 stage headings theta + h k_omega are the sample heading rotated by the small angle
  h k_omega, whose sine and cosine are short polynomials. The sine, cosine and exponential are
  branch-free polynomial versions (fdlibm kernels, Cody-Waite reduction), so that they vectorise;
  each is within about one ulp of libm.
- Divisions by quantities that are constant over a run become multiplications by a reciprocal.
- No allocation, Python object or exception in the step loop (``error_model="numpy"``); all
  kernels are ``nogil`` so that threads can split a population.
- ``fastmath={"contract"}`` only (LLVM may fuse a multiply and an add into one FMA; no
  reassociation, NaN and inf keep their IEEE meaning), except in ``_control``: with contraction
  there, LLVM fused differently in a process that compiled the kernel than in one that loaded it
  from Numba's cache, so the first run on a fresh machine gave other GA results than every later
  one. Bisecting the flag over every kernel found ``_control`` alone; contraction elsewhere is
  reproducible and gives about 9 % (all of it would give 15 %).
  ``tests/test_fast.py::test_cold_and_cached_compiles_agree`` guards this.

Each step is three SIMD loops over the block: the kinematic law (one loop per controller); NPID,
computed torque, limits and metrics; RK4. A lane whose RK4 stage rotation |h k_omega| exceeds
``D_LIM`` (|omega| beyond about 785 rad/s at dt = 1 ms) redoes that step with ``_sincos`` of the
stage headings themselves. A lane whose heading leaves the range of the reduction (|theta| >
``TH_LIM`` = 1.6e6 rad) is dropped from the block and its whole run is redone with the reference
kernel ``simulation._run``. A diverged lane is finished at once, as the reference stops, and
then idles on a benign state. The settling time is tracked online (see ``_finish``), so memory
is O(individuals x scenarios): no time series is stored.

Results agree with the reference to rounding (1e-11 relative or better) where the run is
well-conditioned. Where the closed loop is chaotic, a one-ulp change of anything, in either
kernel, moves the metrics by more than that; ``tests/test_fast.py`` measures which runs are.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .metrics import (
    M_CHAT,
    M_DIVERGED,
    M_EFFORT,
    M_FINAL,
    M_GUARD,
    M_IAE,
    M_ISE,
    M_ITAE,
    M_MAXTAU,
    M_NSAMP,
    M_NSAT,
    M_PEAK,
    M_PEAK_T,
    M_RMS_EPOS,
    M_RMS_ETH,
    M_RMS_EX,
    M_RMS_EY,
    M_SETTLE,
    N_METRICS,
    SETTLE_FLOOR,
    SETTLE_FRACTION,
)
from .params import (
    AFSMC,
    AW_CLAMP,
    C_ALPHA,
    C_AW_MODE,
    C_AW_TT,
    C_BETA0,
    C_DELTA,
    C_DEN_EPS,
    C_GAMMA1,
    C_GAMMA2,
    C_MAX_STATE,
    C_NFILT,
    C_PENALTY,
    C_SMC_K1,
    C_SMC_K2,
    P_D,
    P_I,
    P_L,
    P_M,
    P_MOTOR_ON,
    P_R,
    P_SAT_ON,
    P_TAU_MAX,
    SMC,
)
from .references import R_COS, R_SIN, R_TH, R_V, R_W, R_X, R_Y
from .simulation import N_LOG, _run, split_over_threads

TWO_PI = 2.0 * math.pi
_FM = {"contract"}  # FMA contraction only: no reassociation, IEEE NaN and inf kept
# ... but not in _control: there (and only there, bisected over every kernel) LLVM contracted
# differently in a process that compiled the kernel than in one that loaded it from the cache
_FM_CONTROL = False
INV_TWO_PI = 1.0 / TWO_PI

BLOCK = 32  # individuals per SIMD block (a multiple of the vector width)

# Rows of a lane work buffer; each row holds BLOCK lanes. Two buffers alternate: a step reads the
# state rows from one and writes them to the other. The per-step rows below W_C are scratch.
(W_X, W_Y, W_TH, W_V, W_W,                      # plant state
 W_IV, W_IW, W_DV, W_DW, W_EVP, W_EWP, W_WCP,    # NPID integral, derivative, previous errors
 W_SX2, W_SY2, W_STH2, W_SP2, W_PEAK, W_PEAKT, W_BAND, W_LAST,
 W_ITAE, W_IAE, W_ISE, W_EFF, W_MAXTAU, W_NSAT, W_CHAT, W_GUARD, W_EPOS) = range(29)
W_B1 = 29          # beta_1j, j = 0..6
W_B2 = 36          # beta_2j
(W_C, W_S, W_EX, W_EY, W_ETH, W_XE, W_YE, W_VC, W_WC, W_FIXK, W_FIXP, W_DEAD, W_TA,
 W_TB) = range(43, 57)
NW = 57
# Rows of the lane gain buffer.
(G_L1, G_L2, G_L3, G_K1, G_K2, G_KP1, G_KI1, G_KD1, G_KP2, G_KI2, G_KD2,
 G_L1SQ, G_INVL1, G_BC1, G_BC2) = range(15)
NG = 15
# Membership table, per (output, rule): a, c, 1/(b - a), 1/(c - b) (see ``_membership``).
NFZ = 4
_HUGE = 1e300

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
_E_OFF = 1100
# 2^k for k = -1100 .. 1100 (0 below the subnormals, inf above the range)
_POW2 = np.array([math.ldexp(1.0, k) if k <= 1023 else math.inf
                  for k in range(-_E_OFF, _E_OFF + 1)])


# --------------------------------------------------------------------------------------------
# Branch-free elementary functions (vectorisable; within about 1 ulp of libm)
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _ksin(x):
    """sin x for |x| <= pi/4 (fdlibm __kernel_sin with a zero tail)."""
    z = x * x
    w = z * z
    r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6)
    return x + z * x * (S1 + z * r)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _kcos(x):
    """cos x for |x| <= pi/4 (fdlibm __kernel_cos with a zero tail)."""
    z = x * x
    w = z * z
    r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + z * r)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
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


# inline="always": this one is past LLVM's own inlining threshold, and a call in a loop
# body stops the vectoriser
@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _exp(x):
    """exp x, branch-free: Cody-Waite reduction, degree-13 Taylor polynomial, 2^k from a table."""
    xc = x if x > -746.0 else -746.0  # also maps NaN to a safe table index
    xc = xc if xc < 710.0 else 710.0
    k = np.floor(xc * LOG2E + 0.5)
    r = (xc - k * LN2_HI) - k * LN2_LO
    p = 1.0 / 6227020800.0
    p = 1.0 / 479001600.0 + r * p
    p = 1.0 / 39916800.0 + r * p
    p = 1.0 / 3628800.0 + r * p
    p = 1.0 / 362880.0 + r * p
    p = 1.0 / 40320.0 + r * p
    p = 1.0 / 5040.0 + r * p
    p = 1.0 / 720.0 + r * p
    p = 1.0 / 120.0 + r * p
    p = 1.0 / 24.0 + r * p
    p = 1.0 / 6.0 + r * p
    p = 0.5 + r * p
    p = 1.0 + r * p
    p = 1.0 + r * p
    # 2^k from a table; near the ends of the range scale in two steps, so that p 2^k may be
    # subnormal or close to the largest double without a spurious 0 or inf
    ki = int(k)
    lo = ki < -1000
    hi = ki > 1000
    kk = ki + 64 if lo else (ki - 64 if hi else ki)
    y = p * _POW2[kk + _E_OFF]
    y = y * 5.421010862427522e-20 if lo else (y * 1.8446744073709552e19 if hi else y)
    y = 0.0 if x < EXP_LO else y
    y = math.inf if x > EXP_HI else y
    return y if x == x else x


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _tri(x, a, c, inv_ba, inv_cb):
    """Triangular membership (4.50) with feet a, c: max(0, min((x - a)/(b - a), (c - x)/(c - b),
    1)). An infinite foot is stored as a huge finite one with a huge slope, so that its side is
    +inf and the shoulder is 1 beyond the peak (NB: 1 for x <= b; PB: 1 for x >= b), as
    ``controllers.triangle``."""
    up = (x - a) * inv_ba
    down = (c - x) * inv_cb
    mu = up if up < down else down
    mu = mu if mu < 1.0 else 1.0
    return mu if mu > 0.0 else 0.0


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _sgn(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


# The helpers below are inlined into the SIMD loops. They take and return scalars only: an
# array argument of an inlined function defeats LLVM's loop vectoriser.


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _errors(x_r, y_r, th_r, cr, sr, x, y, th):
    """Step 1: tracking errors (Appendix A7).

    Returns e_x, e_y [m], e_theta [rad], cos theta, sin theta, x_e, y_e [m], and cos, sin of
    theta_e from the identity cos(theta_r - theta) = cr c + sr s (the wrap is a 2 pi shift).
    """
    e_x = x_r - x
    e_y = y_r - y
    a = th_r - th
    e_th = a - TWO_PI * np.floor((a + math.pi) * INV_TWO_PI)
    e_th = math.pi if e_th <= -math.pi else e_th
    c, s = _sincos(th)
    x_e = c * e_x + s * e_y
    y_e = -s * e_x + c * e_y
    return e_x, e_y, e_th, c, s, x_e, y_e, cr * c + sr * s, sr * c - cr * s


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _sliding(lam1, lam2, lam3, l1sq, inv_l1, x_e, y_e, e_th, cos_e, sin_e, v_r, w_r, den_eps):
    """Sliding variables and equivalent control (4.10)-(4.28), as ``controllers.sliding_surface``.

    Returns sigma*_1, sigma*_2, v_eq, omega_eq, guard (1.0 where the den guard fired).
    """
    den = lam2 * x_e + lam3
    small = abs(den) < den_eps
    den = (den_eps if den >= 0.0 else -den_eps) if small else den
    sig2 = lam2 * y_e + lam3 * e_th
    ss1 = -l1sq * x_e
    ss2 = l1sq * x_e * y_e - den * sig2
    a1 = lam1 * v_r * cos_e
    a2 = lam2 * v_r * sin_e + lam3 * w_r
    inv_den = 1.0 / den
    v_eq = a1 * inv_l1 + (y_e * inv_den) * a2
    w_eq = a2 * inv_den
    return ss1, ss2, v_eq, w_eq, 1.0 if small else 0.0


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _fuzzy(x, dtg, b0, b1, b2, b3, b4, b5, b6, m0, m1, m2, m3, m4, m5, m6):
    """f_hat = sum_j beta_j phi_j from the current beta and memberships mu_j of x, then the
    adaptation beta_j += dtg x phi_j of (4.36). Returns f_hat and the seven new beta_j."""
    tot = m0 + m1 + m2 + m3 + m4 + m5 + m6
    inv = 1.0 / tot if tot > 0.0 else 0.0
    p0, p1, p2, p3 = m0 * inv, m1 * inv, m2 * inv, m3 * inv
    p4, p5, p6 = m4 * inv, m5 * inv, m6 * inv
    f = 0.0 + b0 * p0
    f = f + b1 * p1
    f = f + b2 * p2
    f = f + b3 * p3
    f = f + b4 * p4
    f = f + b5 * p5
    f = f + b6 * p6
    c = dtg * x
    return (f, b0 + c * p0, b1 + c * p1, b2 + c * p2, b3 + c * p3, b4 + c * p4, b5 + c * p5,
            b6 + c * p6)


# --------------------------------------------------------------------------------------------
# The SIMD loops of one step: the kinematic law (one per controller), then the common part.
# Each lane's loads and stores are in the loop body itself, at compile-time row offsets.
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _law_afsmc(mi, mo, gb, fz, cp, rs):
    """SPEC §7 steps 1-2 for every lane, AFSMC: velocity command into rows W_VC, W_WC.

    Returns the number of lanes whose heading is beyond the range of ``_sincos``.
    """
    B = BLOCK
    x_r, y_r, th_r, v_r, w_r, cr, sr = rs
    den_eps, dtg1, dtg2 = cp[4], cp[5], cp[6]
    nfix = 0  # lanes whose |theta| is beyond the sine/cosine reduction
    for i in range(B):
        th = mi[W_TH * B + i]
        big = abs(th) > TH_LIM
        mo[W_FIXK * B + i] = 1.0 if big else 0.0
        nfix += 1 if big else 0
        e_x, e_y, e_th, c, s, x_e, y_e, cos_e, sin_e = _errors(
            x_r, y_r, th_r, cr, sr, mi[W_X * B + i], mi[W_Y * B + i], th)
        ss1, ss2, v_eq, w_eq, gfire = _sliding(
            gb[G_L1 * B + i], gb[G_L2 * B + i], gb[G_L3 * B + i], gb[G_L1SQ * B + i],
            gb[G_INVL1 * B + i], x_e, y_e, e_th, cos_e, sin_e, v_r, w_r, den_eps)
        f1, n0, n1, n2, n3, n4, n5, n6 = _fuzzy(
            ss1, dtg1,
            mi[(W_B1 + 0) * B + i], mi[(W_B1 + 1) * B + i], mi[(W_B1 + 2) * B + i],
            mi[(W_B1 + 3) * B + i], mi[(W_B1 + 4) * B + i], mi[(W_B1 + 5) * B + i],
            mi[(W_B1 + 6) * B + i],
            _tri(ss1, fz[0], fz[1], fz[2], fz[3]),
            _tri(ss1, fz[4], fz[5], fz[6], fz[7]),
            _tri(ss1, fz[8], fz[9], fz[10], fz[11]),
            _tri(ss1, fz[12], fz[13], fz[14], fz[15]),
            _tri(ss1, fz[16], fz[17], fz[18], fz[19]),
            _tri(ss1, fz[20], fz[21], fz[22], fz[23]),
            _tri(ss1, fz[24], fz[25], fz[26], fz[27]))
        mo[(W_B1 + 0) * B + i] = n0
        mo[(W_B1 + 1) * B + i] = n1
        mo[(W_B1 + 2) * B + i] = n2
        mo[(W_B1 + 3) * B + i] = n3
        mo[(W_B1 + 4) * B + i] = n4
        mo[(W_B1 + 5) * B + i] = n5
        mo[(W_B1 + 6) * B + i] = n6
        f2, n0, n1, n2, n3, n4, n5, n6 = _fuzzy(
            ss2, dtg2,
            mi[(W_B2 + 0) * B + i], mi[(W_B2 + 1) * B + i], mi[(W_B2 + 2) * B + i],
            mi[(W_B2 + 3) * B + i], mi[(W_B2 + 4) * B + i], mi[(W_B2 + 5) * B + i],
            mi[(W_B2 + 6) * B + i],
            _tri(ss2, fz[28], fz[29], fz[30], fz[31]),
            _tri(ss2, fz[32], fz[33], fz[34], fz[35]),
            _tri(ss2, fz[36], fz[37], fz[38], fz[39]),
            _tri(ss2, fz[40], fz[41], fz[42], fz[43]),
            _tri(ss2, fz[44], fz[45], fz[46], fz[47]),
            _tri(ss2, fz[48], fz[49], fz[50], fz[51]),
            _tri(ss2, fz[52], fz[53], fz[54], fz[55]))
        mo[(W_B2 + 0) * B + i] = n0
        mo[(W_B2 + 1) * B + i] = n1
        mo[(W_B2 + 2) * B + i] = n2
        mo[(W_B2 + 3) * B + i] = n3
        mo[(W_B2 + 4) * B + i] = n4
        mo[(W_B2 + 5) * B + i] = n5
        mo[(W_B2 + 6) * B + i] = n6
        mo[W_C * B + i] = c
        mo[W_S * B + i] = s
        mo[W_EX * B + i] = e_x
        mo[W_EY * B + i] = e_y
        mo[W_ETH * B + i] = e_th
        mo[W_XE * B + i] = x_e
        mo[W_YE * B + i] = y_e
        mo[W_GUARD * B + i] = mi[W_GUARD * B + i] + gfire
        mo[W_VC * B + i] = v_eq - f1 - gb[G_K1 * B + i] * ss1
        mo[W_WC * B + i] = w_eq - f2 - gb[G_K2 * B + i] * ss2
    return nfix


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _law_smc(mi, mo, gb, fz, cp, rs):
    """Steps 1-2 for every lane, SMC with the exponential reaching law (Appendix A4)."""
    B = BLOCK
    x_r, y_r, th_r, v_r, w_r, cr, sr = rs
    den_eps, alpha = cp[4], cp[7]
    nfix = 0  # lanes whose |theta| is beyond the sine/cosine reduction
    for i in range(B):
        th = mi[W_TH * B + i]
        big = abs(th) > TH_LIM
        mo[W_FIXK * B + i] = 1.0 if big else 0.0
        nfix += 1 if big else 0
        e_x, e_y, e_th, c, s, x_e, y_e, cos_e, sin_e = _errors(
            x_r, y_r, th_r, cr, sr, mi[W_X * B + i], mi[W_Y * B + i], th)
        ss1, ss2, v_eq, w_eq, gfire = _sliding(
            gb[G_L1 * B + i], gb[G_L2 * B + i], gb[G_L3 * B + i], gb[G_L1SQ * B + i],
            gb[G_INVL1 * B + i], x_e, y_e, e_th, cos_e, sin_e, v_r, w_r, den_eps)
        mo[W_C * B + i] = c
        mo[W_S * B + i] = s
        mo[W_EX * B + i] = e_x
        mo[W_EY * B + i] = e_y
        mo[W_ETH * B + i] = e_th
        mo[W_XE * B + i] = x_e
        mo[W_YE * B + i] = y_e
        mo[W_GUARD * B + i] = mi[W_GUARD * B + i] + gfire
        mo[W_VC * B + i] = (v_eq - gb[G_K1 * B + i] * _exp(alpha * abs(ss1)) * _sgn(ss1)
                            - cp[30] * ss1)
        mo[W_WC * B + i] = (w_eq - gb[G_K2 * B + i] * _exp(alpha * abs(ss2)) * _sgn(ss2)
                            - cp[31] * ss2)
    return nfix


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _law_kanayama(mi, mo, gb, fz, cp, rs):
    """Steps 1-2 for every lane, Kanayama et al. (1990)."""
    B = BLOCK
    x_r, y_r, th_r, v_r, w_r, cr, sr = rs
    nfix = 0  # lanes whose |theta| is beyond the sine/cosine reduction
    for i in range(B):
        th = mi[W_TH * B + i]
        big = abs(th) > TH_LIM
        mo[W_FIXK * B + i] = 1.0 if big else 0.0
        nfix += 1 if big else 0
        e_x, e_y, e_th, c, s, x_e, y_e, cos_e, sin_e = _errors(
            x_r, y_r, th_r, cr, sr, mi[W_X * B + i], mi[W_Y * B + i], th)
        mo[W_C * B + i] = c
        mo[W_S * B + i] = s
        mo[W_EX * B + i] = e_x
        mo[W_EY * B + i] = e_y
        mo[W_ETH * B + i] = e_th
        mo[W_XE * B + i] = x_e
        mo[W_YE * B + i] = y_e
        mo[W_GUARD * B + i] = mi[W_GUARD * B + i]
        mo[W_VC * B + i] = v_r * cos_e + gb[G_L1 * B + i] * x_e
        mo[W_WC * B + i] = w_r + v_r * (gb[G_L2 * B + i] * y_e + gb[G_L3 * B + i] * sin_e)
    return nfix


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM_CONTROL)
def _control(mi, mo, gb, cp, k, t):
    """SPEC §7 steps 3-5 for every lane: NPID, computed torque, limits, metrics.

    Reads the state from ``mi`` and this step's rows from ``mo``; leaves the held wheel-torque
    sum and difference terms of the plant in rows W_TA, W_TB for ``_rk4``.
    """
    B = BLOCK
    dt = cp[0]
    nf, inv_fd, inv_2d2 = cp[10], cp[11], cp[9]
    md_n, r_n, m_n, rl_n, i_n, tmax = cp[12], cp[13], cp[14], cp[15], cp[16], cp[17]
    aw, inv_rn, inv_mn, l_n, inv_in = cp[18], cp[19], cp[20], cp[21], cp[22]
    inv_rp, l_p = cp[27], cp[28]
    first = k == 0
    for i in range(B):
        v = mi[W_V * B + i]
        w = mi[W_W * B + i]
        v_c = mo[W_VC * B + i]
        w_c = mo[W_WC * B + i]
        # 3. NPID on the velocity errors, filtered derivative N s / (s + N)
        ev = v_c - v
        ew = w_c - w
        evp = ev if first else mi[W_EVP * B + i]
        ewp = ew if first else mi[W_EWP * B + i]
        iv_old = mi[W_IV * B + i]
        iw_old = mi[W_IW * B + i]
        iv = iv_old + dt * _exp(-ev * ev * inv_2d2) * ev
        iw = iw_old + dt * _exp(-ew * ew * inv_2d2) * ew
        dv = (mi[W_DV * B + i] + nf * (ev - evp)) * inv_fd
        dw = (mi[W_DW * B + i] + nf * (ew - ewp)) * inv_fd
        ki1 = gb[G_KI1 * B + i]
        ki2 = gb[G_KI2 * B + i]
        u_v = gb[G_KP1 * B + i] * ev + ki1 * iv + gb[G_KD1 * B + i] * dv
        u_w = gb[G_KP2 * B + i] * ew + ki2 * iw + gb[G_KD2 * B + i] * dw
        # 4. computed torque on the nominal model, then the torque limit (tmax = inf if off)
        tsum = r_n * (m_n * u_v - md_n * w * w)
        tdiff = rl_n * (i_n * u_w + md_n * w * v)
        tr_c = 0.5 * (tsum + tdiff)
        tl_c = 0.5 * (tsum - tdiff)
        lim_r = abs(tr_c) > tmax
        lim_l = abs(tl_c) > tmax
        tr = math.copysign(tmax, tr_c) if lim_r else tr_c
        tl = math.copysign(tmax, tl_c) if lim_l else tl_c
        limited = lim_r | lim_l
        if aw != 0.0:
            uv_eff = ((tr + tl) * inv_rn + md_n * w * w) * inv_mn
            uw_eff = (l_n * (tr - tl) * inv_rn - md_n * w * v) * inv_in
            if aw == AW_CLAMP:
                iv = iv_old if limited and (u_v - uv_eff) * ev > 0.0 else iv
                iw = iw_old if limited and (u_w - uw_eff) * ew > 0.0 else iw
            else:
                bc1 = gb[G_BC1 * B + i]
                bc2 = gb[G_BC2 * B + i]
                iv = iv + dt * (uv_eff - u_v) * bc1 if limited and ki1 != 0.0 else iv
                iw = iw + dt * (uw_eff - u_w) * bc2 if limited and ki2 != 0.0 else iw
        mo[W_IV * B + i] = iv
        mo[W_IW * B + i] = iw
        mo[W_DV * B + i] = dv
        mo[W_DW * B + i] = dw
        mo[W_EVP * B + i] = ev
        mo[W_EWP * B + i] = ew
        mo[W_NSAT * B + i] = mi[W_NSAT * B + i] + (1.0 if limited else 0.0)
        # 5. metrics of sample k; the settling time is tracked online (see _finish)
        e_x = mo[W_EX * B + i]
        e_y = mo[W_EY * B + i]
        e_th = mo[W_ETH * B + i]
        x_e = mo[W_XE * B + i]
        y_e = mo[W_YE * B + i]
        e_pos = math.sqrt(e_x * e_x + e_y * e_y)
        mo[W_EPOS * B + i] = e_pos
        mo[W_SX2 * B + i] = mi[W_SX2 * B + i] + e_x * e_x
        mo[W_SY2 * B + i] = mi[W_SY2 * B + i] + e_y * e_y
        mo[W_STH2 * B + i] = mi[W_STH2 * B + i] + e_th * e_th
        mo[W_SP2 * B + i] = mi[W_SP2 * B + i] + e_pos * e_pos
        peak = mi[W_PEAK * B + i]
        band = mi[W_BAND * B + i]
        newpk = e_pos > peak
        peak = e_pos if newpk else peak
        band = max(SETTLE_FRACTION * peak, SETTLE_FLOOR) if newpk else band
        mo[W_PEAK * B + i] = peak
        mo[W_PEAKT * B + i] = t if newpk else mi[W_PEAKT * B + i]
        mo[W_BAND * B + i] = band
        mo[W_LAST * B + i] = float(k) if e_pos > band else mi[W_LAST * B + i]
        chat = mi[W_CHAT * B + i]
        mo[W_CHAT * B + i] = chat if first else chat + abs(w_c - mi[W_WCP * B + i])
        mo[W_WCP * B + i] = w_c
        atau = max(abs(tr_c), abs(tl_c))
        mt = mi[W_MAXTAU * B + i]
        mo[W_MAXTAU * B + i] = atau if atau > mt else mt
        esum = abs(x_e) + abs(y_e) + abs(e_th) + abs(ev) + abs(ew)
        mo[W_ITAE * B + i] = mi[W_ITAE * B + i] + t * esum * dt
        mo[W_IAE * B + i] = mi[W_IAE * B + i] + esum * dt
        mo[W_ISE * B + i] = mi[W_ISE * B + i] + (x_e * x_e + y_e * y_e + e_th * e_th + ev * ev
                                                 + ew * ew) * dt
        mo[W_EFF * B + i] = mi[W_EFF * B + i] + (tr * tr + tl * tl) * dt
        mo[W_TA * B + i] = (tr + tl) * inv_rp
        mo[W_TB * B + i] = l_p * (tr - tl) * inv_rp


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _rk4_math(rotate, x, y, th, v, w, c, s, ta, tb, du0, dw0, du1, dw1, du2, dw2,
              dt, h2, dt6, d_p, md_p, inv_m, inv_i):
    """One classic RK4 step of the plant (model._rhs without the motor), torques held.

    ``ta``, ``tb`` are (tau_r + tau_l)/r and L (tau_r - tau_l)/r; (c, s) = (cos, sin) theta.
    The stage headings theta + h k_theta: with ``rotate`` (a literal), (c, s) rotated by the
    small angle h k_theta through the kernel polynomials, valid while every |h k_theta| <= D_LIM;
    without, ``_sincos`` of the stage heading itself, valid to TH_LIM.

    Returns x, y, theta, v, omega after the step, and whether the step left that range.
    """
    k1x = v * c - d_p * w * s
    k1y = v * s + d_p * w * c
    k1v = ((ta - du0) + md_p * w * w) * inv_m
    k1w = ((tb - dw0) - md_p * w * v) * inv_i
    v2 = v + h2 * k1v
    w2 = w + h2 * k1w
    d2 = h2 * w
    if rotate:
        cd = _kcos(d2)
        sd = _ksin(d2)
        c2 = c * cd - s * sd
        s2 = s * cd + c * sd
    else:
        c2, s2 = _sincos(th + d2)
    k2x = v2 * c2 - d_p * w2 * s2
    k2y = v2 * s2 + d_p * w2 * c2
    k2v = ((ta - du1) + md_p * w2 * w2) * inv_m
    k2w = ((tb - dw1) - md_p * w2 * v2) * inv_i
    v3 = v + h2 * k2v
    w3 = w + h2 * k2w
    d3 = h2 * w2
    if rotate:
        cd = _kcos(d3)
        sd = _ksin(d3)
        c3 = c * cd - s * sd
        s3 = s * cd + c * sd
    else:
        c3, s3 = _sincos(th + d3)
    k3x = v3 * c3 - d_p * w3 * s3
    k3y = v3 * s3 + d_p * w3 * c3
    k3v = ((ta - du1) + md_p * w3 * w3) * inv_m
    k3w = ((tb - dw1) - md_p * w3 * v3) * inv_i
    v4 = v + dt * k3v
    w4 = w + dt * k3w
    d4 = dt * w3
    if rotate:
        cd = _kcos(d4)
        sd = _ksin(d4)
        c4 = c * cd - s * sd
        s4 = s * cd + c * sd
        out = (abs(d2) > D_LIM) | (abs(d3) > D_LIM) | (abs(d4) > D_LIM)
    else:
        c4, s4 = _sincos(th + d4)
        out = (abs(th + d2) > TH_LIM) | (abs(th + d3) > TH_LIM) | (abs(th + d4) > TH_LIM)
    k4x = v4 * c4 - d_p * w4 * s4
    k4y = v4 * s4 + d_p * w4 * c4
    k4v = ((ta - du2) + md_p * w4 * w4) * inv_m
    k4w = ((tb - dw2) - md_p * w4 * v4) * inv_i
    return (x + dt6 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            y + dt6 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y),
            th + dt6 * (w + 2.0 * w2 + 2.0 * w3 + w4),
            v + dt6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
            w + dt6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w), out)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _rk4(mi, mo, cp, ds):
    """SPEC §7 step 6 for every lane: RK4 over [t_k, t_k + dt], torques held, by rotation; the
    new state goes to ``mo``. Returns (#lanes with a stage rotation beyond D_LIM, #lanes that
    diverged); the caller redoes the former with ``_rk4_lane``."""
    B = BLOCK
    du0, dw0, du1, dw1, du2, dw2 = ds
    dt, h2, dt6 = cp[0], cp[1], cp[2]
    d_p, md_p, inv_m, inv_i, mx = cp[23], cp[24], cp[25], cp[26], cp[29]
    nbig = 0  # integer counts: a float sum would not vectorise without reassociation
    ndead = 0
    for i in range(B):
        xn, yn, thn, vn, wn, big = _rk4_math(
            True, mi[W_X * B + i], mi[W_Y * B + i], mi[W_TH * B + i], mi[W_V * B + i],
            mi[W_W * B + i], mo[W_C * B + i], mo[W_S * B + i], mo[W_TA * B + i],
            mo[W_TB * B + i], du0, dw0, du1, dw1, du2, dw2, dt, h2, dt6, d_p, md_p, inv_m, inv_i)
        mo[W_X * B + i] = xn
        mo[W_Y * B + i] = yn
        mo[W_TH * B + i] = thn
        mo[W_V * B + i] = vn
        mo[W_W * B + i] = wn
        # a blown-up command is a diverged run even when a torque limit keeps the plant finite
        ok = (math.isfinite(xn) & math.isfinite(yn) & math.isfinite(thn) & math.isfinite(vn)
              & math.isfinite(wn) & (abs(xn) <= mx) & (abs(yn) <= mx) & (abs(vn) <= mx)
              & (abs(wn) <= mx) & (abs(mo[W_VC * B + i]) <= mx) & (abs(mo[W_WC * B + i]) <= mx))
        mo[W_FIXP * B + i] = 1.0 if big else 0.0
        mo[W_DEAD * B + i] = 0.0 if ok else 1.0
        nbig += 1 if big else 0
        ndead += 0 if ok else 1
    return nbig, ndead


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _rk4_lane(mi, mo, cp, ds, i):
    """Redo lane ``i``'s RK4 step with ``_sincos`` of each stage heading (a stage rotation was
    beyond D_LIM); W_FIXP becomes 1 only if a stage heading is beyond TH_LIM."""
    B = BLOCK
    du0, dw0, du1, dw1, du2, dw2 = ds
    mx = cp[29]
    xn, yn, thn, vn, wn, big = _rk4_math(
        False, mi[W_X * B + i], mi[W_Y * B + i], mi[W_TH * B + i], mi[W_V * B + i],
        mi[W_W * B + i], mo[W_C * B + i], mo[W_S * B + i], mo[W_TA * B + i], mo[W_TB * B + i],
        du0, dw0, du1, dw1, du2, dw2, cp[0], cp[1], cp[2], cp[23], cp[24], cp[25], cp[26])
    mo[W_X * B + i] = xn
    mo[W_Y * B + i] = yn
    mo[W_TH * B + i] = thn
    mo[W_V * B + i] = vn
    mo[W_W * B + i] = wn
    ok = (math.isfinite(xn) and math.isfinite(yn) and math.isfinite(thn)
          and math.isfinite(vn) and math.isfinite(wn) and abs(xn) <= mx and abs(yn) <= mx
          and abs(vn) <= mx and abs(wn) <= mx and abs(mo[W_VC * B + i]) <= mx
          and abs(mo[W_WC * B + i]) <= mx)
    mo[W_FIXP * B + i] = 1.0 if big else 0.0
    mo[W_DEAD * B + i] = 0.0 if ok else 1.0


N_CP = 46


@njit(cache=True, nogil=True)
def _consts(copt, nom, pl, dt):
    """The per-run scalars the loops read from ``cp`` (indices as used there)."""
    cp = np.zeros(N_CP)
    cp[0], cp[1], cp[2] = dt, 0.5 * dt, dt / 6.0
    cp[4] = copt[C_DEN_EPS]
    cp[5] = dt * copt[C_GAMMA1]
    cp[6] = dt * copt[C_GAMMA2]
    cp[7] = copt[C_ALPHA]
    delta = copt[C_DELTA]
    cp[8] = 2.0 * delta * delta
    cp[9] = 1.0 / cp[8]
    nf = copt[C_NFILT]
    cp[10] = nf
    cp[11] = 1.0 / (1.0 + nf * dt)
    m_n, i_n, d_n, r_n, l_n = nom[P_M], nom[P_I], nom[P_D], nom[P_R], nom[P_L]
    cp[12] = m_n * d_n
    cp[13] = r_n
    cp[14] = m_n
    cp[15] = r_n / l_n
    cp[16] = i_n
    cp[17] = pl[P_TAU_MAX] if pl[P_SAT_ON] > 0.5 else np.inf
    cp[18] = copt[C_AW_MODE]
    cp[19] = 1.0 / r_n
    cp[20] = 1.0 / m_n
    cp[21] = l_n
    cp[22] = 1.0 / i_n
    cp[23] = pl[P_D]
    cp[24] = pl[P_M] * pl[P_D]
    cp[25] = 1.0 / pl[P_M]
    cp[26] = 1.0 / pl[P_I]
    cp[27] = 1.0 / pl[P_R]
    cp[28] = pl[P_L]
    cp[29] = copt[C_MAX_STATE]
    cp[30] = copt[C_SMC_K1]
    cp[31] = copt[C_SMC_K2]
    for j in range(14):
        cp[32 + j] = copt[C_BETA0 + j]
    return cp


@njit(cache=True, nogil=True)
def _membership(mf):
    """Table 4.1 in the layout of ``_tri``, shape (2 * 7 * NFZ,). An infinite foot becomes
    -+1e300 with slope 1e300, so that its side overflows to +inf for any finite input."""
    fz = np.zeros(2 * 7 * NFZ)
    for o in range(2):
        for j in range(7):
            a, b, c = mf[o, j, 0], mf[o, j, 1], mf[o, j, 2]
            q = (o * 7 + j) * NFZ
            fz[q] = -_HUGE if a == -np.inf else a
            fz[q + 1] = _HUGE if c == np.inf else c
            fz[q + 2] = _HUGE if a == -np.inf else 1.0 / (b - a)
            fz[q + 3] = _HUGE if c == np.inf else 1.0 / (c - b)
    return fz


# --------------------------------------------------------------------------------------------
# Block driver
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _finish(m, i, n_done, dt, diverged, penalty, met):
    """Metrics of lane ``i`` of buffer ``m`` after ``n_done`` samples, as ``_run`` ends.

    Settling time: the reference scans e_pos backwards for the last sample above the final band
    max(2 % peak, 1 mm). That sample is the final peak or later (the peak is above its own band
    whenever it exceeds 1 mm), and after the final peak the band no longer changes; so "the
    last k with e_pos > the band of the peak so far", kept per step, is the same sample.
    """
    B = BLOCK
    nd = float(n_done)
    met[M_RMS_EX] = math.sqrt(m[W_SX2 * B + i] / nd)
    met[M_RMS_EY] = math.sqrt(m[W_SY2 * B + i] / nd)
    met[M_RMS_ETH] = math.sqrt(m[W_STH2 * B + i] / nd)
    met[M_RMS_EPOS] = math.sqrt(m[W_SP2 * B + i] / nd)
    met[M_PEAK] = m[W_PEAK * B + i]
    met[M_PEAK_T] = m[W_PEAKT * B + i]
    last = m[W_LAST * B + i]
    if diverged or last == n_done - 1:
        met[M_SETTLE] = np.nan
    elif last < 0.0:
        met[M_SETTLE] = 0.0
    else:
        met[M_SETTLE] = (int(last) + 1) * dt
    if diverged:
        met[M_ITAE], met[M_IAE], met[M_ISE] = penalty, penalty, penalty
    else:
        met[M_ITAE], met[M_IAE], met[M_ISE] = m[W_ITAE * B + i], m[W_IAE * B + i], m[W_ISE * B + i]
    met[M_EFFORT] = m[W_EFF * B + i]
    met[M_MAXTAU] = m[W_MAXTAU * B + i]
    met[M_NSAT] = m[W_NSAT * B + i]
    met[M_CHAT] = m[W_CHAT * B + i]
    met[M_DIVERGED] = 1.0 if diverged else 0.0
    met[M_GUARD] = m[W_GUARD * B + i]
    met[M_FINAL] = m[W_EPOS * B + i]
    met[M_NSAMP] = nd


@njit(cache=True, nogil=True)
def _run_block(ctrl, gb, nvalid, fz, cp, q0, n, ref, dist, penalty, out, redo):
    """Simulate the BLOCK lanes of ``gb`` on one scenario. Lane i < nvalid writes its metrics to
    ``out[i]``, or sets ``redo[i]`` if it left the polynomials' range (the caller re-runs it
    with the reference kernel)."""
    B = BLOCK
    dt = cp[0]
    ma = np.zeros(NW * B)
    mb = np.zeros(NW * B)
    alive = np.ones(B, dtype=np.bool_)
    for i in range(B):
        ma[W_X * B + i] = q0[0]
        ma[W_Y * B + i] = q0[1]
        ma[W_TH * B + i] = q0[2]
        ma[W_PEAK * B + i] = -1.0
        ma[W_BAND * B + i] = max(SETTLE_FRACTION * -1.0, SETTLE_FLOOR)
        ma[W_LAST * B + i] = -1.0
        for j in range(7):
            ma[(W_B1 + j) * B + i] = cp[32 + j]
            ma[(W_B2 + j) * B + i] = cp[39 + j]
        redo[i] = False
    has_dist = dist.shape[0] > 0
    n_alive = nvalid
    for k in range(n + 1):
        t = k * dt
        rs = (ref[k, R_X], ref[k, R_Y], ref[k, R_TH], ref[k, R_V], ref[k, R_W],
              ref[k, R_COS], ref[k, R_SIN])
        final = k == n
        if has_dist and not final:
            ds = (dist[2 * k, 0], dist[2 * k, 1], dist[2 * k + 1, 0], dist[2 * k + 1, 1],
                  dist[2 * k + 2, 0], dist[2 * k + 2, 1])
        else:
            ds = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if ctrl == AFSMC:
            nbig = _law_afsmc(ma, mb, gb, fz, cp, rs)
        elif ctrl == SMC:
            nbig = _law_smc(ma, mb, gb, fz, cp, rs)
        else:
            nbig = _law_kanayama(ma, mb, gb, fz, cp, rs)
        _control(ma, mb, gb, cp, k, t)
        nrot, ndead = _rk4(ma, mb, cp, ds)
        nfix = 0
        if nrot > 0 and not final:
            ndead = 0
            for i in range(B):
                if mb[W_FIXP * B + i] > 0.0:
                    _rk4_lane(ma, mb, cp, ds, i)
                nfix += 1 if mb[W_FIXP * B + i] > 0.0 else 0
                ndead += 1 if mb[W_DEAD * B + i] > 0.0 else 0
        if final:
            # sample n is logged, not integrated: keep the integrals of the samples before it
            for i in range(B):
                mb[W_ITAE * B + i] = ma[W_ITAE * B + i]
                mb[W_IAE * B + i] = ma[W_IAE * B + i]
                mb[W_ISE * B + i] = ma[W_ISE * B + i]
                mb[W_EFF * B + i] = ma[W_EFF * B + i]
                mb[W_FIXP * B + i] = 0.0
                mb[W_DEAD * B + i] = 0.0
            ndead = 0
            nfix = 0
        nfix += nbig
        if nfix > 0 or ndead > 0:
            for i in range(B):
                bad = mb[W_FIXK * B + i] + mb[W_FIXP * B + i] > 0.0
                dead = mb[W_DEAD * B + i] > 0.0
                if alive[i] and (bad or dead):
                    alive[i] = False
                    if i < nvalid:
                        n_alive -= 1
                        if bad:
                            redo[i] = True
                        else:
                            _finish(mb, i, k + 1, dt, True, penalty, out[i])
                if bad or dead:  # an idle lane goes on computing, on a benign state
                    for r in range(W_X, W_DW + 1):
                        mb[r * B + i] = 0.0
        ma, mb = mb, ma
        if n_alive == 0:
            break
    for i in range(nvalid):
        if alive[i]:
            _finish(ma, i, n + 1, dt, False, penalty, out[i])


@njit(cache=True, nogil=True)
def _fill_gains(gains, lo, cnt, aw_tt, gb):
    """Lane gain buffer for individuals lo .. lo + cnt - 1 (padded with the last one)."""
    B = BLOCK
    for i in range(B):
        g = gains[lo + min(i, cnt - 1)]
        for j in range(11):
            gb[j * B + i] = g[j]
        gb[G_L1SQ * B + i] = g[0] * g[0]
        gb[G_INVL1 * B + i] = 1.0 / g[0]
        gb[G_BC1 * B + i] = 1.0 / (aw_tt * g[6]) if g[6] != 0.0 else 0.0
        gb[G_BC2 * B + i] = 1.0 / (aw_tt * g[9]) if g[9] != 0.0 else 0.0


@njit(cache=True, nogil=True)
def _fast_batch(ctrl, gains, copt, mf, nom, plants, q0s, dts, ns, refs, dists, out, w0, w1):
    """Work items w0 .. w1 - 1 of the (scenario, block) grid; ``out`` (n_ind, n_scen, N_METRICS).

    Work item w is scenario ``w // n_blocks``, block ``w % n_blocks``. Callers may split the
    range across threads (the kernel releases the GIL); items write disjoint parts of ``out``.
    Returns the number of runs that were redone with the reference kernel.
    """
    n_ind = gains.shape[0]
    n_blocks = (n_ind + BLOCK - 1) // BLOCK
    fz = _membership(mf)
    gb = np.empty(NG * BLOCK)
    res = np.empty((BLOCK, N_METRICS))
    redo = np.zeros(BLOCK, dtype=np.bool_)
    penalty = copt[C_PENALTY]
    nolog = np.empty((0, N_LOG))
    nonoise = np.empty((0, 5))
    n_redo = 0
    for w in range(w0, w1):
        s = w // n_blocks
        lo = (w % n_blocks) * BLOCK
        cnt = min(BLOCK, n_ind - lo)
        _fill_gains(gains, lo, cnt, copt[C_AW_TT], gb)
        cp = _consts(copt, nom, plants[s], dts[s])
        _run_block(ctrl, gb, cnt, fz, cp, q0s[s], ns[s], refs[s], dists[s], penalty, res, redo)
        for i in range(cnt):
            if redo[i]:
                n_redo += 1
                _run(ctrl, gains[lo + i], copt, mf, nom, plants[s], q0s[s], dts[s], ns[s],
                     refs[s], dists[s], nonoise, nolog, np.empty(ns[s] + 1), out[lo + i, s])
            else:
                for m in range(N_METRICS):
                    out[lo + i, s, m] = res[i, m]
    return n_redo


def supports(plants: np.ndarray, noises: np.ndarray, membership: np.ndarray) -> bool:
    """True when the fast kernel covers this configuration.

    Not covered: the DC motor model, measurement noise, and a membership table with a
    degenerate triangle (a zero-width side, where ``controllers.triangle`` divides 0 by 0).
    """
    if noises.shape[1] != 0 or bool(np.any(plants[:, P_MOTOR_ON] > 0.5)):
        return False
    a, b, c = membership[..., 0], membership[..., 1], membership[..., 2]
    return bool(np.all((a < b) & (b < c)))


def n_work_items(n_ind: int, n_scen: int) -> int:
    """Number of (scenario, block) work items of a batch: the unit that threads split."""
    return n_scen * ((n_ind + BLOCK - 1) // BLOCK)


def run_batch(code: int, gains: np.ndarray, copt: np.ndarray, membership: np.ndarray,
              nom: np.ndarray, packed, out: np.ndarray, n_threads: int = 1,
              executor=None) -> int:
    """Fill ``out`` (n_ind, n_scen, N_METRICS) with the fast kernel; return the number of runs
    that fell back to the reference kernel.

    Parameters
    ----------
    code : int — controller code; gains : float64[n_ind, 11] in the kernel layout
    copt, membership, nom : the kernel arrays of ControllerOptions and the nominal RobotParams
    packed : simulation.PackedScenarios (must satisfy :func:`supports`)
    n_threads : int — split the (scenario, block) work items over this many threads (the
        kernel releases the GIL); 1 runs in the calling thread
    executor : concurrent.futures.Executor, optional — a thread pool to use (keep one open
        across generations: starting a pool costs about a millisecond); by default a pool is
        made for this call
    """
    args = (code, np.ascontiguousarray(gains, dtype=float), copt, membership, nom, packed.plants,
            packed.q0s, packed.dts, packed.ns, packed.refs, packed.dists, out)
    n_items = n_work_items(gains.shape[0], packed.n_scenarios)
    return sum(int(r) for r in split_over_threads(lambda lo, hi: _fast_batch(*args, lo, hi),
                                                  n_items, n_threads, executor))
