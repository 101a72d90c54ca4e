"""The block driver of the fast kernel: per-run constants, the lane buffers of a block, the step
loop over a scenario, and the (scenario, block) work items of a batch.

Each step of :func:`_run_block` calls the SIMD loops of :mod:`twmr_core.kernels.fast` (the
kinematic law, ``_control``, ``_rk4``) on two alternating lane buffers, and those of
:mod:`.limits` where the command limits or the actuator-aware adaptation are on. Lanes the
polynomials cannot cover, and gene vectors whose reciprocals overflow (``_representable``), are
flagged for the caller (``batch.run_fast``), which makes them with the reference kernel:
``_fast_batch`` does not call ``reference._run``, so that its library does not link, re-optimise and
re-generate the machine code of the reference kernel (compile time; ``_run`` is compiled once,
for the reference batch kernel).

``_consts``, ``_membership``, ``_fill_gains`` and ``_run_block`` are Numba-IR-inlined into
``_fast_batch`` (one call site each, no fastmath anywhere here, so the same IEEE operations):
each would otherwise be a library of its own, optimised and code-generated with every loop it
links, and then again inside ``_fast_batch``.

The cache entry of ``_fast_batch`` holds the loops of :mod:`.fast`, :mod:`.libm` and
:mod:`.limits` that it links; it is keyed by all of those sources (:mod:`.jitcache`), not by
this file alone as Numba would.
"""

from __future__ import annotations

import math

import numpy as np

from ..metrics import N_METRICS, SETTLE_FLOOR, SETTLE_FRACTION, finish_metrics
from ..params import (
    AFSMC,
    C_ADAPT_FREEZE,
    C_ALPHA,
    C_AW_MODE,
    C_AW_TT,
    C_BETA0,
    C_BETA_MAX,
    C_BETA_MIN,
    C_CMD_ALMAX,
    C_CMD_AMAX,
    C_CMD_VMAX,
    C_CMD_WMAX,
    C_DELTA,
    C_DEN_EPS,
    C_GAMMA1,
    C_GAMMA2,
    C_MAX_STATE,
    C_NFILT,
    C_PENALTY,
    C_SMC_K1,
    C_SMC_K2,
    G_KI1,
    G_KI2,
    G_LAM1,
    KANAYAMA,
    N_GAINS,
    P_D,
    P_I,
    P_L,
    P_M,
    P_R,
    P_SAT_ON,
    P_TAU_MAX,
    SMC,
)
from ..references import R_COS, R_SIN, R_TH, R_V, R_W, R_X, R_Y
from .fast import (
    _HUGE,
    BLOCK,
    CP_ALPHA,
    CP_AW,
    CP_BETA0,
    CP_BMAX,
    CP_BMIN,
    CP_D_P,
    CP_DEN_EPS,
    CP_DT,
    CP_DT6,
    CP_DTG1,
    CP_DTG2,
    CP_DVMAX,
    CP_DWMAX,
    CP_FREEZE,
    CP_H2,
    CP_I_N,
    CP_INV_2D2,
    CP_INV_FD,
    CP_INV_IN,
    CP_INV_IP,
    CP_INV_MN,
    CP_INV_MP,
    CP_INV_RN,
    CP_INV_RP,
    CP_L_N,
    CP_L_P,
    CP_M_N,
    CP_MAX_STATE,
    CP_MD_N,
    CP_MD_P,
    CP_NF,
    CP_NL,
    CP_R_N,
    CP_RL_N,
    CP_SMC_K1,
    CP_SMC_K2,
    CP_TMAX,
    CP_VMAX,
    CP_WMAX,
    G_BC1,
    G_BC2,
    G_INVL1,
    G_L1SQ,
    IN_KERNEL,
    N_CP,
    NFZ,
    NG,
    NW,
    VW,
    W_B1,
    W_B2,
    W_BAND,
    W_CHAT,
    W_DEAD,
    W_DW,
    W_EFF,
    W_EPOS,
    W_FIXK,
    W_FIXP,
    W_GUARD,
    W_IAE,
    W_ISE,
    W_ITAE,
    W_LAST,
    W_MAXTAU,
    W_NSAT,
    W_PEAK,
    W_PEAKT,
    W_SP2,
    W_STH2,
    W_SX2,
    W_SY2,
    W_TH,
    W_X,
    W_Y,
    _control,
    _law_afsmc,
    _law_kanayama,
    _law_smc,
    _rk4,
    _rk4_lane,
)
from .jitcache import njit
from .limits import _adapt_guard, _command_limits


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _consts(copt, nom, pl, dt):
    """The per-run scalars the loops read from ``cp``, shape (N_CP,), at the CP_* slots."""
    cp = np.zeros(N_CP)
    cp[CP_DT], cp[CP_H2], cp[CP_DT6] = dt, 0.5 * dt, dt / 6.0
    cp[CP_DEN_EPS] = copt[C_DEN_EPS]
    cp[CP_DTG1] = dt * copt[C_GAMMA1]
    cp[CP_DTG2] = dt * copt[C_GAMMA2]
    cp[CP_ALPHA] = copt[C_ALPHA]
    delta = copt[C_DELTA]
    cp[CP_INV_2D2] = 1.0 / (2.0 * delta * delta)
    nf = copt[C_NFILT]
    cp[CP_NF] = nf
    cp[CP_INV_FD] = 1.0 / (1.0 + nf * dt)
    m_n, i_n, d_n, r_n, l_n = nom[P_M], nom[P_I], nom[P_D], nom[P_R], nom[P_L]
    cp[CP_MD_N] = m_n * d_n
    cp[CP_R_N] = r_n
    cp[CP_M_N] = m_n
    cp[CP_RL_N] = r_n / l_n
    cp[CP_I_N] = i_n
    cp[CP_TMAX] = pl[P_TAU_MAX] if pl[P_SAT_ON] > 0.5 else np.inf
    cp[CP_AW] = copt[C_AW_MODE]
    cp[CP_INV_RN] = 1.0 / r_n
    cp[CP_INV_MN] = 1.0 / m_n
    cp[CP_L_N] = l_n
    cp[CP_INV_IN] = 1.0 / i_n
    cp[CP_D_P] = pl[P_D]
    cp[CP_MD_P] = pl[P_M] * pl[P_D]
    cp[CP_INV_MP] = 1.0 / pl[P_M]
    cp[CP_INV_IP] = 1.0 / pl[P_I]
    cp[CP_INV_RP] = 1.0 / pl[P_R]
    cp[CP_L_P] = pl[P_L]
    cp[CP_MAX_STATE] = copt[C_MAX_STATE]
    cp[CP_SMC_K1] = copt[C_SMC_K1]
    cp[CP_SMC_K2] = copt[C_SMC_K2]
    for j in range(14):
        cp[CP_BETA0 + j] = copt[C_BETA0 + j]
    cp[CP_VMAX], cp[CP_WMAX] = copt[C_CMD_VMAX], copt[C_CMD_WMAX]
    cp[CP_DVMAX], cp[CP_DWMAX] = copt[C_CMD_AMAX] * dt, copt[C_CMD_ALMAX] * dt
    cp[CP_FREEZE] = copt[C_ADAPT_FREEZE]
    cp[CP_BMIN], cp[CP_BMAX] = copt[C_BETA_MIN], copt[C_BETA_MAX]
    return cp


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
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


@njit(cache=True, nogil=True, error_model="numpy", **IN_KERNEL)
def _finish(m, i, n_done, dt, diverged, penalty, met):
    """Metrics of lane ``i`` of buffer ``m`` after ``n_done`` samples, as ``_run`` ends.

    Settling time: the reference scans e_pos backwards for the last sample above the final band
    max(2 % peak, 1 mm). That sample is the final peak or later (the peak is above its own band
    whenever it exceeds 1 mm), and after the final peak the band no longer changes; so "the
    last k with e_pos > the band of the peak so far", kept per step, is the same sample.
    """
    B = BLOCK
    finish_metrics(met, n_done, dt, diverged, penalty, m[W_SX2 * B + i], m[W_SY2 * B + i],
                   m[W_STH2 * B + i], m[W_SP2 * B + i], m[W_PEAK * B + i], m[W_PEAKT * B + i],
                   int(m[W_LAST * B + i]), m[W_ITAE * B + i], m[W_IAE * B + i], m[W_ISE * B + i],
                   m[W_EFF * B + i], m[W_MAXTAU * B + i], m[W_NSAT * B + i], m[W_CHAT * B + i],
                   m[W_GUARD * B + i], m[W_EPOS * B + i])


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _run_block(ctrl, gb, nvalid, fz, cp, q0, n, ref, dist, penalty, out, redo):
    """Simulate the lanes of ``gb`` on one scenario (the loops run over the first ``cp[CP_NL]``
    of the BLOCK, the rest stay idle). Lane i < nvalid writes its metrics to
    ``out[i]``, or sets ``redo[i]`` (``redo`` has nvalid entries) if it left the polynomials'
    range (the caller re-runs it with the reference kernel)."""
    B = BLOCK
    dt = cp[CP_DT]
    ma = np.zeros(NW * B)
    mb = np.zeros(NW * B)
    # 1.0 while lane i runs: a float array, as every other one here (a bool array would compile
    # np.zeros' overloads for bool as well)
    alive = np.zeros(B)
    for i in range(B):
        alive[i] = 1.0
        ma[W_X * B + i] = q0[0]
        ma[W_Y * B + i] = q0[1]
        ma[W_TH * B + i] = q0[2]
        ma[W_PEAK * B + i] = -1.0
        ma[W_BAND * B + i] = max(SETTLE_FRACTION * -1.0, SETTLE_FLOOR)
        ma[W_LAST * B + i] = -1.0
        for j in range(7):
            ma[(W_B1 + j) * B + i] = cp[CP_BETA0 + j]
            ma[(W_B2 + j) * B + i] = cp[CP_BETA0 + 7 + j]
    for i in range(nvalid):
        redo[i] = False
    has_dist = dist.shape[0] > 0
    cmd_lim = not (math.isinf(cp[CP_VMAX]) and math.isinf(cp[CP_WMAX])
                   and math.isinf(cp[CP_DVMAX]) and math.isinf(cp[CP_DWMAX]))
    guard_beta = ctrl == AFSMC and (cp[CP_FREEZE] > 0.5 or not (
        math.isinf(cp[CP_BMIN]) and math.isinf(cp[CP_BMAX])))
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
        if cmd_lim:
            _command_limits(ma, mb, cp, k == 0)
        _control(ma, mb, gb, cp, k, t)
        if guard_beta:
            _adapt_guard(ma, mb, cp)
        nrot, ndead = _rk4(ma, mb, cp, ds)
        nfix = np.int64(0)
        if nrot > 0 and not final:
            ndead = np.int64(0)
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
            ndead = np.int64(0)
            nfix = np.int64(0)
        nfix += nbig
        if nfix > 0 or ndead > 0:
            for i in range(B):
                bad = mb[W_FIXK * B + i] + mb[W_FIXP * B + i] > 0.0
                dead = mb[W_DEAD * B + i] > 0.0
                if alive[i] > 0.0 and (bad or dead):
                    alive[i] = 0.0
                    if i < nvalid:
                        n_alive -= 1
                        if bad:
                            redo[i] = True
                        else:  # dead is True here; a literal True would compile _finish twice
                            _finish(mb, i, k + 1, dt, dead, penalty, out[i])
                if bad or dead:  # an idle lane goes on computing, on a benign state
                    for r in range(W_X, W_DW + 1):
                        mb[r * B + i] = 0.0
        ma, mb = mb, ma
        if n_alive == 0:
            break
    for i in range(nvalid):
        if alive[i] > 0.0:  # diverged = alive[i] == 0.0, False: a run-time bool, as above
            _finish(ma, i, n + 1, dt, alive[i] == 0.0, penalty, out[i])


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fill_gains(gains, lo, cnt, aw_tt, gb):
    """Lane gain buffer for individuals lo .. lo + cnt - 1 (padded with the last one)."""
    B = BLOCK
    for i in range(B):
        g = gains[lo + min(i, cnt - 1)]
        for j in range(N_GAINS):
            gb[j * B + i] = g[j]
        gb[G_L1SQ * B + i] = g[G_LAM1] * g[G_LAM1]
        gb[G_INVL1 * B + i] = 1.0 / g[G_LAM1]
        gb[G_BC1 * B + i] = 1.0 / (aw_tt * g[G_KI1]) if g[G_KI1] != 0.0 else 0.0
        gb[G_BC2 * B + i] = 1.0 / (aw_tt * g[G_KI2]) if g[G_KI2] != 0.0 else 0.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _representable(ctrl, g, aw_tt):
    """False where a reciprocal of the lane gain buffer (1/lambda1, 1/(aw_tt ki)) overflows:
    lambda1 or aw_tt ki of 0 or below about 1e-308. There the fast kernel's products with the
    reciprocal are not the reference's quotients, so the run is made with ``_run`` instead."""
    if ctrl != KANAYAMA and not math.isfinite(1.0 / g[G_LAM1]):
        return False
    if g[G_KI1] != 0.0 and not math.isfinite(1.0 / (aw_tt * g[G_KI1])):
        return False
    return g[G_KI2] == 0.0 or math.isfinite(1.0 / (aw_tt * g[G_KI2]))


@njit(cache=True, nogil=True, error_model="numpy")
def _fast_batch(ctrl, gains, copt, mf, nom, plants, q0s, dts, ns, refs, dists, out, redo, w0, w1):
    """Work items w0 .. w1 - 1 of the (scenario, block) grid; ``out`` (n_ind, n_scen, N_METRICS).

    Work item w is scenario ``w // n_blocks``, block ``w % n_blocks``. Callers may split the
    range across threads (the kernel releases the GIL); items write disjoint parts of ``out``
    and ``redo``. ``redo`` (bool, n_ind x n_scen) becomes True for the runs the fast kernel
    does not make (a lane that left the polynomials' range, or genes that ``_representable``
    refuses); their ``out`` rows are left as they were, for the reference kernel. Returns the
    number of those runs.
    """
    n_ind = gains.shape[0]
    n_blocks = (n_ind + BLOCK - 1) // BLOCK
    fz = _membership(mf)
    gb = np.empty(NG * BLOCK)
    res = np.empty((BLOCK, N_METRICS))
    penalty = copt[C_PENALTY]
    n_redo = np.int64(0)
    for w in range(w0, w1):
        s = w // n_blocks
        lo = (w % n_blocks) * BLOCK
        cnt = min(BLOCK, n_ind - lo)
        _fill_gains(gains, lo, cnt, copt[C_AW_TT], gb)
        cp = _consts(copt, nom, plants[s], dts[s])
        # the loops run over the lanes in use, whole vectors (a lane's run does not depend on
        # the others, nor on how many run beside it)
        cp[CP_NL] = min(BLOCK, (cnt + VW - 1) // VW * VW)
        _run_block(ctrl, gb, cnt, fz, cp, q0s[s], ns[s], refs[s], dists[s], penalty, res,
                   redo[lo:lo + cnt, s])
        for i in range(cnt):
            bad = redo[lo + i, s] or not _representable(ctrl, gains[lo + i], copt[C_AW_TT])
            redo[lo + i, s] = bad
            if bad:
                n_redo += 1
            else:
                for m in range(N_METRICS):
                    out[lo + i, s, m] = res[i, m]
    return n_redo


def n_work_items(n_ind: int, n_scen: int) -> int:
    """Number of (scenario, block) work items of a batch: the unit that threads split."""
    return n_scen * ((n_ind + BLOCK - 1) // BLOCK)
