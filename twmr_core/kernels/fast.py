"""Fast batch evaluator: the SPEC §7 step loop over a population, vectorised across individuals.

This is an optimised re-implementation of :func:`twmr_core.kernels.reference._run` for the common GA
configuration (no DC motor, no measurement noise; disturbance, saturation, anti-windup, the
command limits and the actuator-aware adaptation are supported, the last two by the loops of
:mod:`.limits`, which run only where those options are on). The reference kernel stays the
definition; this one must agree with it to rounding.

How it is fast
--------------
- Structure of arrays in fixed blocks of ``BLOCK`` individuals: every per-individual quantity is
  one row of a flat work buffer at a compile-time offset; each loop runs over the lanes in use
  in whole vectors (``cp[CP_NL]``), so that LLVM emits SIMD code across individuals and a few
  individuals do not pay for 32. The reference samples are shared by the population.
- Short loops. The step is latency-bound (exponentials, sine and cosine, divisions in one
  chain), so it is split into loops passing values through scratch rows, which the CPU overlaps
  across lanes; where no value an FMA contraction reaches crosses, a split keeps the operations
  (the AFSMC law's errors / sliding split moves one). The fuzzy sums are trees.
- One sine/cosine pair per step: cos/sin(theta_e) by the difference identity, the RK4 stage
  headings as the sample heading rotated by the small angle h k_omega; sin, cos and exp are
  branch-free polynomials (:mod:`.libm`) within about one ulp of libm, so that they vectorise.
- Divisions by run constants become products with a reciprocal. No allocation, Python object or
  exception in the step loop; every kernel is ``nogil``.
- ``fastmath={"contract"}`` only (FMA fusion; IEEE NaN and inf), except in ``_control``, where
  a compiling and a cache-loading process fused differently (docs/research/kernel_history.md).

Each step runs the kinematic law (one per controller), ``_control`` (NPID, computed torque,
limits, metrics) and ``_rk4`` over the block (:mod:`.blocks` drives them). A lane whose RK4
stage rotation |h k_omega| exceeds ``D_LIM`` (|omega| beyond about 785 rad/s at dt = 1 ms)
redoes that step with ``_sincos`` of the stage headings; one whose heading leaves the range of
the reduction (|theta| > ``TH_LIM`` = 1.6e6 rad) is redone with ``reference._run``. A diverged
lane is finished at once, as the reference stops, then idles on a benign state. The settling
time is tracked online (``blocks._finish``): no time series is stored.

Results agree with the reference to rounding (1e-11 relative or better) where the run is
well-conditioned; where it is chaotic, a one-ulp change moves the metrics by more than that.
"""

from __future__ import annotations

import math

import numpy as np

from ..controllers import (
    accel_from_torque,
    afsmc_law,
    anti_windup,
    body_frame,
    kanayama,
    npid_exponent,
    npid_update,
    pid_output,
    reaching_law,
    sliding_terms,
    torque_from_accel,
)
from ..metrics import (
    SETTLE_FLOOR,
    SETTLE_FRACTION,
    in_bounds,
    sample_costs,
)
from ..model import plant_rates as _plant_rates_ir
from ..params import (
    AW_NONE,
    G_K1,
    G_K2,
    G_KD1,
    G_KD2,
    G_KI1,
    G_KI2,
    G_KP1,
    G_KP2,
    G_KTH,
    G_KX,
    G_KY,
    G_LAM1,
    G_LAM2,
    G_LAM3,
    N_GAINS,
    P_MOTOR_ON,
)
from .jitcache import njit
from .libm import D_LIM, FASTMATH, TH_LIM, _exp, _kcos, _ksin, _sincos

TWO_PI = 2.0 * math.pi
_FM = FASTMATH  # FMA contraction only: no reassociation, IEEE NaN and inf kept
# ... but not in _control, where LLVM contracted differently in a compiling and a cache-loading
# process (bisected; tests/test_fast.py::test_cold_and_cached_compiles_agree)
_FM_CONTROL = False
INV_TWO_PI = 1.0 / TWO_PI
# njit options of the functions only other kernels call: no CPython or C wrapper (compile time)
IN_KERNEL = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}
# model.plant_rates compiled once with the loops' flags, for LLVM to inline into them: its only
# compiled variant, so none shares its cache entries (NUMBA_DISABLE_JIT: no py_func)
plant_rates = njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)(
    getattr(_plant_rates_ir, "py_func", _plant_rates_ir))

BLOCK = 32  # individuals per SIMD block (a multiple of the vector width)

# Rows of a lane work buffer; each row holds BLOCK lanes. Two buffers alternate: a step reads the
# state rows from one and writes them to the other. The rows from W_C on are per-step scratch.
(W_X, W_Y, W_TH, W_V, W_W,                      # plant state
 W_IV, W_IW, W_DV, W_DW, W_EVP, W_EWP, W_WCP,    # NPID integral, derivative, previous errors
 W_SX2, W_SY2, W_STH2, W_SP2, W_PEAK, W_PEAKT, W_BAND, W_LAST,
 W_ITAE, W_IAE, W_ISE, W_EFF, W_MAXTAU, W_NSAT, W_CHAT, W_GUARD, W_EPOS) = range(29)
W_B1 = 29          # beta_1j, j = 0..6
W_B2 = 36          # beta_2j
# W_SR, W_SL: the wheels' torque-limit directions; W_CV, W_CW: the command limits' (SPEC §5);
# W_GV, W_GW: the NPID gains; W_SS2 .. W_IDEN: what the AFSMC law's first loop leaves the
# others; W_UV, W_UW: the commanded accelerations; W_CE, W_SE: cos, sin theta_e
(W_C, W_S, W_EX, W_EY, W_ETH, W_XE, W_YE, W_VC, W_WC, W_FIXK, W_FIXP, W_DEAD, W_TA, W_TB,
 W_SR, W_SL, W_CV, W_CW, W_GV, W_GW, W_SS2, W_VEQ, W_A2, W_IDEN, W_UV, W_UW,
 W_CE, W_SE) = range(43, 71)
NW = 71
# Rows of the lane gain buffer: the N_GAINS slots of the kernel gain vector (params.G_*), then
# lambda1^2, 1/lambda1 and the back-calculation factors 1/(aw_tt ki1), 1/(aw_tt ki2).
G_L1SQ, G_INVL1, G_BC1, G_BC2 = range(N_GAINS, N_GAINS + 4)
NG = N_GAINS + 4
# Slots of the per-run scalars ``cp`` (see ``_consts``): time step, sliding-mode and NPID
# options, the nominal model (_N, with reciprocals) and the plant (_P).
(CP_DT, CP_H2, CP_DT6, CP_DEN_EPS, CP_DTG1, CP_DTG2, CP_ALPHA, CP_INV_2D2, CP_NF, CP_INV_FD,
 CP_MD_N, CP_R_N, CP_M_N, CP_RL_N, CP_I_N, CP_TMAX, CP_AW, CP_INV_RN, CP_INV_MN, CP_L_N,
 CP_INV_IN, CP_D_P, CP_MD_P, CP_INV_MP, CP_INV_IP, CP_INV_RP, CP_L_P, CP_MAX_STATE, CP_SMC_K1,
 CP_SMC_K2) = range(30)
CP_BETA0 = 30  # 14 slots: beta-hat(0) of sigma*_1 rules 1..7, then of sigma*_2
# command limits |v_c|, |omega_c| and their steps per dt (inf: off), the adaptation's freeze
# flag and box (see kernels.limits)
CP_VMAX, CP_WMAX, CP_DVMAX, CP_DWMAX, CP_FREEZE, CP_BMIN, CP_BMAX = range(44, 51)
CP_NL, N_CP = 51, 52  # the lanes the loops run over: those in use, in whole vectors of VW
VW = 8  # the doubles of an AVX-512 vector (two AVX2 ones)
# Membership table, per (output, rule): a, c, 1/(b - a), 1/(c - b) (see ``_membership``).
NFZ = 4
_HUGE = 1e300

@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _tri(x, a, c, inv_ba, inv_cb):
    """Triangular membership (4.50) with feet a, c: max(0, min((x - a)/(b - a), (c - x)/(c - b),
    1)). An infinite foot is a huge finite one with a huge slope, so that its side is +inf and
    the shoulder 1 beyond the peak (NB: 1 for x <= b; PB: 1 for x >= b), as controllers.triangle."""
    up = (x - a) * inv_ba
    down = (c - x) * inv_cb
    mu = up if up < down else down
    mu = mu if mu < 1.0 else 1.0
    return mu if mu > 0.0 else 0.0


# libm._exp compiled with the loops' flags and with none, each inlined by LLVM (forceinline:
# the alwaysinline attribute) into its call sites rather than re-typed at every site. Not cached:
# one Python function with two flag sets must not share cache entries, and the loops that call
# them hold their code in their own entries.
_exp_fm = njit(nogil=True, error_model="numpy", fastmath=_FM, forceinline=True, **IN_KERNEL)(
    getattr(_exp, "py_func", _exp))
_exp_control = njit(nogil=True, error_model="numpy", fastmath=_FM_CONTROL, forceinline=True,
                    **IN_KERNEL)(getattr(_exp, "py_func", _exp))


# The helpers below are inlined into the SIMD loops and take and return scalars only (an array
# argument defeats the loop vectoriser). Most are compiled once and LLVM inlines them (IR inlining
# re-types the callee at every site: compile time). _errors stays IR-inlined (LLVM inlining it
# moved FMA contractions), as does _rk4_math (two literal variants, too large).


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
    x_e, y_e = body_frame(c, s, e_x, e_y)
    return e_x, e_y, e_th, c, s, x_e, y_e, cr * c + sr * s, sr * c - cr * s


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _sliding(lam1, lam2, lam3, l1sq, inv_l1, x_e, y_e, e_th, cos_e, sin_e, v_r, w_r, den_eps):
    """Sliding variables and equivalent control (4.10)-(4.28): ``controllers.sliding_terms`` with
    the quotients formed by the reciprocals 1/lambda1 (precomputed) and 1/den.

    Returns sigma*_1, sigma*_2, v_eq, omega_eq, guard (1.0 where the den guard fired).
    """
    den, ss1, ss2, a1, a2, guard = sliding_terms(lam1, l1sq, lam2, lam3, x_e, y_e, e_th, cos_e,
                                                 sin_e, v_r, w_r, den_eps)
    inv_den = 1.0 / den
    v_eq = a1 * inv_l1 + (y_e * inv_den) * a2
    w_eq = a2 * inv_den
    return ss1, ss2, v_eq, w_eq, guard


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _fuzzy(x, dtg, b0, b1, b2, b3, b4, b5, b6, m0, m1, m2, m3, m4, m5, m6):
    """f_hat = sum_j beta_j phi_j from the current beta and memberships mu_j of x, then the
    adaptation beta_j += dtg x phi_j of (4.36). Returns f_hat and the seven new beta_j.

    phi_j = mu_j / sum mu: f_hat is formed as (sum_j beta_j mu_j) / sum mu, both sums as trees,
    so that the division overlaps the weighted sum instead of heading a chain of seven."""
    tot = ((m0 + m1) + (m2 + m3)) + ((m4 + m5) + m6)
    inv = 1.0 / tot if tot > 0.0 else 0.0
    num = ((b0 * m0 + b1 * m1) + (b2 * m2 + b3 * m3)) + ((b4 * m4 + b5 * m5) + b6 * m6)
    c = dtg * x * inv
    return (num * inv, b0 + c * m0, b1 + c * m1, b2 + c * m2, b3 + c * m3, b4 + c * m4,
            b5 + c * m5, b6 + c * m6)


# --------------------------------------------------------------------------------------------
# The SIMD loops of one step: the kinematic law (one per controller), then the common part;
# each lane's loads and stores are in the loop body, at compile-time row offsets.
# Integer counters start at np.int64(0): a literal 0 becomes int64 at its first increment, and
# type inference re-resolves every call in one more pass (compile time; here, blocks, reference).
# --------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _law_afsmc(mi, mo, gb, fz, cp, rs):
    """SPEC §7 steps 1-2 for every lane, AFSMC: velocity command into rows W_VC, W_WC.

    Four loops: errors, sliding variables, then the fuzzy compensation and the law of v, then
    of omega. sigma*_2, v_eq and a2 cross in rows (they end in an addition); sigma*_1 =
    -lambda1^2 x_e and omega_eq = a2 / den end in a product that may fuse into their use, so
    the loop that uses them forms them.

    Returns the number of lanes whose heading is beyond the range of ``_sincos``.
    """
    B = BLOCK
    nl = int(cp[CP_NL])
    x_r, y_r, th_r, v_r, w_r, cr, sr = rs
    den_eps, dtg1, dtg2 = cp[CP_DEN_EPS], cp[CP_DTG1], cp[CP_DTG2]
    nfix = np.int64(0)  # lanes whose |theta| is beyond the sine/cosine reduction
    for i in range(nl):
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
        mo[W_CE * B + i] = cos_e
        mo[W_SE * B + i] = sin_e
    for i in range(nl):
        x_e = mo[W_XE * B + i]
        y_e = mo[W_YE * B + i]
        den, ss1, ss2, a1, a2, gfire = sliding_terms(
            gb[G_LAM1 * B + i], gb[G_L1SQ * B + i], gb[G_LAM2 * B + i], gb[G_LAM3 * B + i],
            x_e, y_e, mo[W_ETH * B + i], mo[W_CE * B + i], mo[W_SE * B + i], v_r, w_r, den_eps)
        inv_den = 1.0 / den
        mo[W_VEQ * B + i] = a1 * gb[G_INVL1 * B + i] + (y_e * inv_den) * a2
        mo[W_SS2 * B + i] = ss2
        mo[W_A2 * B + i] = a2
        mo[W_IDEN * B + i] = inv_den
        mo[W_GUARD * B + i] = mi[W_GUARD * B + i] + gfire
    for i in range(nl):
        ss1 = -gb[G_L1SQ * B + i] * mo[W_XE * B + i]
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
        mo[W_VC * B + i] = afsmc_law(mo[W_VEQ * B + i], f1, gb[G_K1 * B + i], ss1)
    for i in range(nl):
        ss2 = mo[W_SS2 * B + i]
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
        w_eq = mo[W_A2 * B + i] * mo[W_IDEN * B + i]
        mo[W_WC * B + i] = afsmc_law(w_eq, f2, gb[G_K2 * B + i], ss2)
    return nfix


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _law_smc(mi, mo, gb, fz, cp, rs):
    """Steps 1-2 for every lane, SMC with the exponential reaching law (Appendix A4)."""
    B = BLOCK
    nl = int(cp[CP_NL])
    x_r, y_r, th_r, v_r, w_r, cr, sr = rs
    den_eps, alpha, smc_k1, smc_k2 = cp[CP_DEN_EPS], cp[CP_ALPHA], cp[CP_SMC_K1], cp[CP_SMC_K2]
    nfix = np.int64(0)  # lanes whose |theta| is beyond the sine/cosine reduction
    for i in range(nl):
        th = mi[W_TH * B + i]
        big = abs(th) > TH_LIM
        mo[W_FIXK * B + i] = 1.0 if big else 0.0
        nfix += 1 if big else 0
        e_x, e_y, e_th, c, s, x_e, y_e, cos_e, sin_e = _errors(
            x_r, y_r, th_r, cr, sr, mi[W_X * B + i], mi[W_Y * B + i], th)
        ss1, ss2, v_eq, w_eq, gfire = _sliding(
            gb[G_LAM1 * B + i], gb[G_LAM2 * B + i], gb[G_LAM3 * B + i], gb[G_L1SQ * B + i],
            gb[G_INVL1 * B + i], x_e, y_e, e_th, cos_e, sin_e, v_r, w_r, den_eps)
        mo[W_C * B + i] = c
        mo[W_S * B + i] = s
        mo[W_EX * B + i] = e_x
        mo[W_EY * B + i] = e_y
        mo[W_ETH * B + i] = e_th
        mo[W_XE * B + i] = x_e
        mo[W_YE * B + i] = y_e
        mo[W_GUARD * B + i] = mi[W_GUARD * B + i] + gfire
        mo[W_VC * B + i] = reaching_law(v_eq, gb[G_K1 * B + i], _exp_fm(alpha * abs(ss1)), ss1,
                                        smc_k1)
        mo[W_WC * B + i] = reaching_law(w_eq, gb[G_K2 * B + i], _exp_fm(alpha * abs(ss2)), ss2,
                                        smc_k2)
    return nfix


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _law_kanayama(mi, mo, gb, fz, cp, rs):
    """Steps 1-2 for every lane, Kanayama et al. (1990)."""
    B = BLOCK
    nl = int(cp[CP_NL])
    x_r, y_r, th_r, v_r, w_r, cr, sr = rs
    nfix = np.int64(0)  # lanes whose |theta| is beyond the sine/cosine reduction
    for i in range(nl):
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
        v_c, w_c = kanayama(gb[G_KX * B + i], gb[G_KY * B + i], gb[G_KTH * B + i], x_e, y_e, cos_e,
                            sin_e, v_r, w_r)
        mo[W_VC * B + i] = v_c
        mo[W_WC * B + i] = w_c
    return nfix


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM_CONTROL, **IN_KERNEL)
def _control(mi, mo, gb, cp, k, t):
    """SPEC §7 steps 3-5 for every lane: NPID, computed torque, limits, metrics.

    Reads the state from ``mi`` and this step's rows from ``mo``; leaves the held wheel-torque
    sum and difference terms of the plant in rows W_TA, W_TB for ``_rk4``. Short loops (each
    NPID gain, each NPID channel, the torques, the error metrics): without contraction here,
    any split keeps the operations, and short loops overlap across lanes.
    """
    B = BLOCK
    nl = int(cp[CP_NL])
    dt = cp[CP_DT]
    nf, inv_fd, inv_2d2 = cp[CP_NF], cp[CP_INV_FD], cp[CP_INV_2D2]
    md_n, r_n, m_n, rl_n, i_n = cp[CP_MD_N], cp[CP_R_N], cp[CP_M_N], cp[CP_RL_N], cp[CP_I_N]
    tmax, aw = cp[CP_TMAX], cp[CP_AW]
    inv_rn, inv_mn, l_n, inv_in = cp[CP_INV_RN], cp[CP_INV_MN], cp[CP_L_N], cp[CP_INV_IN]
    inv_rp, l_p = cp[CP_INV_RP], cp[CP_L_P]
    first = k == 0
    # the NPID gains g(ev), g(ew): the exponentials' long chains, overlapped across lanes
    for i in range(nl):
        ev = mo[W_VC * B + i] - mi[W_V * B + i]
        mo[W_GV * B + i] = _exp_control(npid_exponent(ev, inv_2d2, True))
    for i in range(nl):
        ew = mo[W_WC * B + i] - mi[W_W * B + i]
        mo[W_GW * B + i] = _exp_control(npid_exponent(ew, inv_2d2, True))
    # 3. NPID on the velocity errors, filtered derivative N s / (s + N): one loop per channel
    for i in range(nl):
        ev = mo[W_VC * B + i] - mi[W_V * B + i]
        evp = ev if first else mi[W_EVP * B + i]
        iv, dv = npid_update(ev, evp, mi[W_IV * B + i], mi[W_DV * B + i], mo[W_GV * B + i], dt,
                             nf, inv_fd, True)
        mo[W_IV * B + i] = iv
        mo[W_DV * B + i] = dv
        mo[W_EVP * B + i] = ev
        mo[W_UV * B + i] = pid_output(gb[G_KP1 * B + i], gb[G_KI1 * B + i], gb[G_KD1 * B + i],
                                      ev, iv, dv)
    for i in range(nl):
        ew = mo[W_WC * B + i] - mi[W_W * B + i]
        ewp = ew if first else mi[W_EWP * B + i]
        iw, dw = npid_update(ew, ewp, mi[W_IW * B + i], mi[W_DW * B + i], mo[W_GW * B + i], dt,
                             nf, inv_fd, True)
        mo[W_IW * B + i] = iw
        mo[W_DW * B + i] = dw
        mo[W_EWP * B + i] = ew
        mo[W_UW * B + i] = pid_output(gb[G_KP2 * B + i], gb[G_KI2 * B + i], gb[G_KD2 * B + i],
                                      ew, iw, dw)
    for i in range(nl):
        v = mi[W_V * B + i]
        w = mi[W_W * B + i]
        u_v = mo[W_UV * B + i]
        u_w = mo[W_UW * B + i]
        # 4. computed torque on the nominal model, then the torque limit (tmax = inf if off)
        tr_c, tl_c = torque_from_accel(u_v, u_w, v, w, m_n, i_n, md_n, r_n, rl_n)
        lim_r = abs(tr_c) > tmax
        lim_l = abs(tl_c) > tmax
        tr = math.copysign(tmax, tr_c) if lim_r else tr_c
        tl = math.copysign(tmax, tl_c) if lim_l else tl_c
        limited = lim_r | lim_l
        mo[W_SR * B + i] = math.copysign(1.0, tr_c) if lim_r else 0.0
        mo[W_SL * B + i] = math.copysign(1.0, tl_c) if lim_l else 0.0
        if aw != AW_NONE:
            uv_eff, uw_eff = accel_from_torque(tr, tl, v, w, inv_mn, inv_in, md_n, inv_rn, l_n,
                                               True)
            mo[W_IV * B + i] = anti_windup(aw, limited, mo[W_IV * B + i], mi[W_IV * B + i], u_v,
                                           uv_eff, mo[W_EVP * B + i], gb[G_KI1 * B + i], dt,
                                           gb[G_BC1 * B + i], True)
            mo[W_IW * B + i] = anti_windup(aw, limited, mo[W_IW * B + i], mi[W_IW * B + i], u_w,
                                           uw_eff, mo[W_EWP * B + i], gb[G_KI2 * B + i], dt,
                                           gb[G_BC2 * B + i], True)
        mo[W_NSAT * B + i] = mi[W_NSAT * B + i] + (1.0 if limited else 0.0)
        atau = max(abs(tr_c), abs(tl_c))
        mt = mi[W_MAXTAU * B + i]
        mo[W_MAXTAU * B + i] = atau if atau > mt else mt
        mo[W_EFF * B + i] = mi[W_EFF * B + i] + (tr * tr + tl * tl) * dt
        mo[W_TA * B + i] = (tr + tl) * inv_rp
        mo[W_TB * B + i] = l_p * (tr - tl) * inv_rp
    for i in range(nl):
        # 5. metrics of sample k; the settling time is tracked online (see blocks._finish)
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
        w_c = mo[W_WC * B + i]
        chat = mi[W_CHAT * B + i]
        mo[W_CHAT * B + i] = chat if first else chat + abs(w_c - mi[W_WCP * B + i])
        mo[W_WCP * B + i] = w_c
        d_itae, d_iae, d_ise = sample_costs(x_e, y_e, e_th, mo[W_EVP * B + i], mo[W_EWP * B + i],
                                            t, dt)
        mo[W_ITAE * B + i] = mi[W_ITAE * B + i] + d_itae
        mo[W_IAE * B + i] = mi[W_IAE * B + i] + d_iae
        mo[W_ISE * B + i] = mi[W_ISE * B + i] + d_ise


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _stage_heading(rotate, c, s, th, d):
    """(cos, sin) of the RK4 stage heading theta + d, with (c, s) = (cos, sin) theta: with
    ``rotate`` (a literal), (c, s) rotated by the small angle d through the kernel polynomials
    (valid for |d| <= D_LIM); without, ``_sincos(theta + d)`` (valid to TH_LIM)."""
    if rotate:
        cd = _kcos(d)
        sd = _ksin(d)
        return c * cd - s * sd, s * cd + c * sd
    return _sincos(th + d)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _rk4_math(rotate, x, y, th, v, w, c, s, ta, tb, du0, dw0, du1, dw1, du2, dw2,
              dt, h2, dt6, d_p, md_p, inv_m, inv_i):
    """One classic RK4 step of the plant (model._rhs without the motor), torques held.

    ``ta``, ``tb`` are (tau_r + tau_l)/r and L (tau_r - tau_l)/r; (c, s) = (cos, sin) theta;
    the stage headings as ``_stage_heading`` (``rotate``: valid while every |h k_theta| <=
    D_LIM). Returns x, y, theta, v, omega after the step, and whether it left that range.
    """
    k1x, k1y, k1v, k1w = plant_rates(v, w, c, s, ta, tb, du0, dw0, d_p, md_p, inv_m, inv_i,
                                     True)
    v2 = v + h2 * k1v
    w2 = w + h2 * k1w
    d2 = h2 * w
    c2, s2 = _stage_heading(rotate, c, s, th, d2)
    k2x, k2y, k2v, k2w = plant_rates(v2, w2, c2, s2, ta, tb, du1, dw1, d_p, md_p, inv_m, inv_i,
                                     True)
    v3 = v + h2 * k2v
    w3 = w + h2 * k2w
    d3 = h2 * w2
    c3, s3 = _stage_heading(rotate, c, s, th, d3)
    k3x, k3y, k3v, k3w = plant_rates(v3, w3, c3, s3, ta, tb, du1, dw1, d_p, md_p, inv_m, inv_i,
                                     True)
    v4 = v + dt * k3v
    w4 = w + dt * k3w
    d4 = dt * w3
    c4, s4 = _stage_heading(rotate, c, s, th, d4)
    if rotate:
        out = (abs(d2) > D_LIM) | (abs(d3) > D_LIM) | (abs(d4) > D_LIM)
    else:
        out = (abs(th + d2) > TH_LIM) | (abs(th + d3) > TH_LIM) | (abs(th + d4) > TH_LIM)
    k4x, k4y, k4v, k4w = plant_rates(v4, w4, c4, s4, ta, tb, du2, dw2, d_p, md_p, inv_m, inv_i,
                                     True)
    # the update of model.rk4_combine, written out (five inlined calls cost compile time)
    return (x + dt6 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            y + dt6 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y),
            th + dt6 * (w + 2.0 * w2 + 2.0 * w3 + w4),
            v + dt6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
            w + dt6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w), out)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _rk4(mi, mo, cp, ds):
    """SPEC §7 step 6 for every lane: RK4 over [t_k, t_k + dt], torques held, by rotation; the
    new state goes to ``mo``. Returns (#lanes with a stage rotation beyond D_LIM, #lanes that
    diverged); the caller redoes the former with ``_rk4_lane``."""
    B = BLOCK
    nl = int(cp[CP_NL])
    du0, dw0, du1, dw1, du2, dw2 = ds
    dt, h2, dt6 = cp[CP_DT], cp[CP_H2], cp[CP_DT6]
    d_p, md_p, inv_m, inv_i = cp[CP_D_P], cp[CP_MD_P], cp[CP_INV_MP], cp[CP_INV_IP]
    mx = cp[CP_MAX_STATE]
    nbig = np.int64(0)  # integer counts: a float sum would not vectorise without reassociation
    ndead = np.int64(0)
    for i in range(nl):
        xn, yn, thn, vn, wn, big = _rk4_math(
            True, mi[W_X * B + i], mi[W_Y * B + i], mi[W_TH * B + i], mi[W_V * B + i],
            mi[W_W * B + i], mo[W_C * B + i], mo[W_S * B + i], mo[W_TA * B + i],
            mo[W_TB * B + i], du0, dw0, du1, dw1, du2, dw2, dt, h2, dt6, d_p, md_p, inv_m, inv_i)
        mo[W_X * B + i] = xn
        mo[W_Y * B + i] = yn
        mo[W_TH * B + i] = thn
        mo[W_V * B + i] = vn
        mo[W_W * B + i] = wn
        ok = in_bounds(xn, yn, thn, vn, wn, mo[W_VC * B + i], mo[W_WC * B + i], mx)
        mo[W_FIXP * B + i] = 1.0 if big else 0.0
        mo[W_DEAD * B + i] = 0.0 if ok else 1.0
        nbig += 1 if big else 0
        ndead += 0 if ok else 1
    return nbig, ndead


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, **IN_KERNEL)
def _rk4_lane(mi, mo, cp, ds, i):
    """Redo lane ``i``'s RK4 step with ``_sincos`` of each stage heading (a stage rotation was
    beyond D_LIM); W_FIXP becomes 1 only if a stage heading is beyond TH_LIM."""
    B = BLOCK
    du0, dw0, du1, dw1, du2, dw2 = ds
    xn, yn, thn, vn, wn, big = _rk4_math(
        False, mi[W_X * B + i], mi[W_Y * B + i], mi[W_TH * B + i], mi[W_V * B + i],
        mi[W_W * B + i], mo[W_C * B + i], mo[W_S * B + i], mo[W_TA * B + i], mo[W_TB * B + i],
        du0, dw0, du1, dw1, du2, dw2, cp[CP_DT], cp[CP_H2], cp[CP_DT6], cp[CP_D_P], cp[CP_MD_P],
        cp[CP_INV_MP], cp[CP_INV_IP])
    mo[W_X * B + i] = xn
    mo[W_Y * B + i] = yn
    mo[W_TH * B + i] = thn
    mo[W_V * B + i] = vn
    mo[W_W * B + i] = wn
    ok = in_bounds(xn, yn, thn, vn, wn, mo[W_VC * B + i], mo[W_WC * B + i], cp[CP_MAX_STATE])
    mo[W_FIXP * B + i] = 1.0 if big else 0.0
    mo[W_DEAD * B + i] = 0.0 if ok else 1.0


def supports(plants: np.ndarray, noises: np.ndarray, membership: np.ndarray) -> bool:
    """True when the fast kernel covers this configuration.

    Not covered: the DC motor model, measurement noise, and a membership table with a
    degenerate triangle (a zero-width side, where ``controllers.triangle`` divides 0 by 0).
    """
    if noises.shape[1] != 0 or bool(np.any(plants[:, P_MOTOR_ON] > 0.5)):
        return False
    a, b, c = membership[..., 0], membership[..., 1], membership[..., 2]
    return bool(np.all((a < b) & (b < c)))

