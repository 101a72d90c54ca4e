"""The reference kernel: the SPEC §7 step loop for one individual on one scenario.

``_run`` is the definition of the closed loop: one individual, one scenario, optional logging.
It allocates only its few work vectors, before the loop. ``_batch`` runs it over a gain matrix
and a scenario set without storing time series. :mod:`twmr_core.batch` wraps both
(``simulate``, ``evaluate_batch``); the fast kernel (:mod:`twmr_core.kernels.fast`) must agree
with it to rounding and falls back to it for the runs it does not cover.
"""

from __future__ import annotations

import math

import numpy as np

from ..controllers import (
    accel_from_torque,
    adapt_guard,
    afsmc_law,
    anti_windup,
    command_limit,
    fuzzy_weights,
    kanayama,
    limit_direction,
    npid_exponent,
    npid_update,
    pid_output,
    reaching_law,
    sliding_surface,
    torque_from_accel,
    tracking_errors,
)
from ..metrics import SETTLE_FLOOR, SETTLE_FRACTION, finish_metrics, in_bounds, sample_costs
from ..model import N_STATE, S_IL, S_IR, S_TH, S_V, S_W, S_X, S_Y, _rk4_step
from ..params import (
    AFSMC,
    AW_NONE,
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
    KANAYAMA,
    P_D,
    P_GEAR,
    P_I,
    P_IMAX,
    P_KB,
    P_KM,
    P_L,
    P_M,
    P_MOTOR_ON,
    P_R,
    P_RA,
    P_SAT_ON,
    P_TAU_MAX,
    P_VMAX,
)
from ..references import R_TH, R_V, R_W, R_X, R_Y
from ..results import LOG_BETA0, N_LOG
from .jitcache import njit


@njit(cache=True, nogil=True, error_model="numpy")
def _run(ctrl, g, copt, mf, nom, pl, q0, dt, n, ref, dist, noise, log, scratch, met):
    """Simulate one closed-loop run of SPEC §7 and write its metrics into ``met``.

    Parameters
    ----------
    ctrl : int — SMC, AFSMC or KANAYAMA
    g : float64[11] — gains in the kernel layout (see ``params.gains_to_kernel``)
    copt : float64[N_COPT] — controller options; mf : float64[2, 7, 3] — Table 4.1
    nom, pl : float64[N_PLANT] — nominal model (controller) and plant parameters
    q0 : float64[3] — initial pose; dt : float [s]; n : int — steps, samples k = 0..n
    ref : float64[>= n + 1, 7] — reference samples at t_k
    dist : float64[2n + 1, 2] or [0, 2] — disturbance on the half-step grid, or none
    noise : float64[n + 1, 5] or [0, 5] — measurement noise on (x, y, theta, v, omega), or none
    log : float64[n + 1, N_LOG] or [0, N_LOG] — the time series, or no logging
    scratch : float64[>= n + 1] — work space for e_pos (settling time)
    met : float64[N_METRICS] — output
    """
    do_log = log.shape[0] > 0
    has_noise = noise.shape[0] > 0
    lam1, lam2, lam3, k1g, k2g = g[G_LAM1], g[G_LAM2], g[G_LAM3], g[G_K1], g[G_K2]
    kx, ky, kth = g[G_KX], g[G_KY], g[G_KTH]
    kp1, ki1, kd1 = g[G_KP1], g[G_KI1], g[G_KD1]
    kp2, ki2, kd2 = g[G_KP2], g[G_KI2], g[G_KD2]
    alpha, gam1, gam2 = copt[C_ALPHA], copt[C_GAMMA1], copt[C_GAMMA2]
    delta = copt[C_DELTA]
    nf, den_eps = copt[C_NFILT], copt[C_DEN_EPS]
    aw_mode, aw_tt, max_state = int(copt[C_AW_MODE]), copt[C_AW_TT], copt[C_MAX_STATE]
    m_n, i_n, d_n, r_n, l_n = nom[P_M], nom[P_I], nom[P_D], nom[P_R], nom[P_L]
    md_n = m_n * d_n
    two_d2 = 2.0 * delta * delta  # the NPID gain's 2 delta^2
    fd = 1.0 + nf * dt  # the derivative filter's backward-Euler divisor
    sat_on = pl[P_SAT_ON] > 0.5
    tau_max = pl[P_TAU_MAX]
    motor_on = pl[P_MOTOR_ON] > 0.5
    ktau = pl[P_GEAR] * pl[P_KM]  # wheel torque per armature amp [N m / A]

    s = np.zeros(N_STATE)
    s[0], s[1], s[2] = q0[0], q0[1], q0[2]
    u = np.zeros(4)
    k1, k2, k3, k4, tmp = (np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE),
                           np.empty(N_STATE), np.empty(N_STATE))
    # beta-hat of sigma*_1's rules 1..7, then sigma*_2's: flat, as every other work vector (a
    # 2-D np.zeros would be one more allocation overload to compile)
    beta = np.zeros(14)
    for j in range(14):
        beta[j] = copt[C_BETA0 + j]
    smc_k1, smc_k2 = copt[C_SMC_K1], copt[C_SMC_K2]
    cv_max, cw_max = copt[C_CMD_VMAX], copt[C_CMD_WMAX]
    dv_max, dw_max = copt[C_CMD_AMAX] * dt, copt[C_CMD_ALMAX] * dt
    cmd_lim = not (math.isinf(cv_max) and math.isinf(cw_max) and math.isinf(dv_max)
                   and math.isinf(dw_max))
    vc_lim = 0.0
    vr_cmd = 0.0  # the motor voltages, set where motor_on; typed here, before the loop, so that
    vl_cmd = 0.0  # type inference needs no extra pass (as the np.int64(0) counters, kernels.fast)
    wc_lim = 0.0
    # the actuator-aware adaptation (SPEC §5): beta-hat before this step's update, and the
    # directions in which the command limits acted on v_c and omega_c
    freeze = copt[C_ADAPT_FREEZE] > 0.5
    b_lo, b_hi = copt[C_BETA_MIN], copt[C_BETA_MAX]
    guard_beta = ctrl == AFSMC and (freeze or not (math.isinf(b_lo) and math.isinf(b_hi)))
    beta_old = np.zeros(14)
    cv_dir = 0.0
    cw_dir = 0.0
    phi1 = np.zeros(7)
    phi2 = np.zeros(7)

    int_v = 0.0
    int_w = 0.0
    der_v = 0.0
    der_w = 0.0
    ev_prev = 0.0
    ew_prev = 0.0
    wc_prev = 0.0
    sx2 = 0.0
    sy2 = 0.0
    sth2 = 0.0
    sp2 = 0.0
    peak = -1.0
    peak_t = 0.0
    itae = 0.0
    iae = 0.0
    ise = 0.0
    effort = 0.0
    max_tau = 0.0
    n_sat = np.int64(0)
    chat = 0.0
    guards = 0.0
    diverged = False
    e_pos = 0.0
    n_done = np.int64(0)

    for k in range(n + 1):
        t = k * dt
        x_r, y_r, th_r, v_r, w_r = ref[k, R_X], ref[k, R_Y], ref[k, R_TH], ref[k, R_V], ref[k, R_W]
        # 1. errors as the controller measures them
        if has_noise:
            xm, ym, thm = s[0] + noise[k, 0], s[1] + noise[k, 1], s[2] + noise[k, 2]
            vm, wm = s[3] + noise[k, 3], s[4] + noise[k, 4]
        else:
            xm, ym, thm, vm, wm = s[0], s[1], s[2], s[3], s[4]
        e_x, e_y, e_th, x_e, y_e = tracking_errors(x_r, y_r, th_r, xm, ym, thm)

        # 2. kinematic law -> velocity command (v_c, w_c)
        ss1 = 0.0
        ss2 = 0.0
        if ctrl == KANAYAMA:
            v_c, w_c = kanayama(kx, ky, kth, x_e, y_e, math.cos(e_th), math.sin(e_th), v_r, w_r)
        else:
            ss1, ss2, v_eq, w_eq, gfire = sliding_surface(lam1, lam2, lam3, x_e, y_e, e_th,
                                                          v_r, w_r, den_eps)
            guards += gfire
            if ctrl == AFSMC:
                fuzzy_weights(ss1, mf[0], phi1)
                fuzzy_weights(ss2, mf[1], phi2)
                f1 = 0.0
                f2 = 0.0
                for j in range(7):
                    f1 += beta[j] * phi1[j]
                    f2 += beta[7 + j] * phi2[j]
                if do_log:
                    for j in range(7):
                        log[k, LOG_BETA0 + j] = beta[j]
                        log[k, LOG_BETA0 + 7 + j] = beta[7 + j]
                if guard_beta:
                    for j in range(14):
                        beta_old[j] = beta[j]
                for j in range(7):  # (4.36), forward Euler after use
                    beta[j] += dt * gam1 * ss1 * phi1[j]
                    beta[7 + j] += dt * gam2 * ss2 * phi2[j]
                v_c = afsmc_law(v_eq, f1, k1g, ss1)
                w_c = afsmc_law(w_eq, f2, k2g, ss2)
            else:  # SMC, exponential reaching law (Appendix A4), K = 0 by default
                v_c = reaching_law(v_eq, k1g, math.exp(alpha * abs(ss1)), ss1, smc_k1)
                w_c = reaching_law(w_eq, k2g, math.exp(alpha * abs(ss2)), ss2, smc_k2)
        if cmd_lim:  # 2b. command limits; the rate from the measured speeds at k = 0
            v_raw = v_c
            w_raw = w_c
            v_c = command_limit(v_c, vm if k == 0 else vc_lim, dv_max, cv_max)
            w_c = command_limit(w_c, wm if k == 0 else wc_lim, dw_max, cw_max)
            if freeze:
                cv_dir = limit_direction(v_raw, v_c)
                cw_dir = limit_direction(w_raw, w_c)
            vc_lim = v_c
            wc_lim = w_c

        # 3. NPID on the velocity errors, filtered derivative N s / (s + N)
        ev = v_c - vm
        ew = w_c - wm
        if k == 0:
            ev_prev = ev
            ew_prev = ew
        int_v_old = int_v
        int_w_old = int_w
        int_v, der_v = npid_update(ev, ev_prev, int_v, der_v,
                                   math.exp(npid_exponent(ev, two_d2, False)), dt, nf, fd, False)
        int_w, der_w = npid_update(ew, ew_prev, int_w, der_w,
                                   math.exp(npid_exponent(ew, two_d2, False)), dt, nf, fd, False)
        ev_prev = ev
        ew_prev = ew
        u_v = pid_output(kp1, ki1, kd1, ev, int_v, der_v)
        u_w = pid_output(kp2, ki2, kd2, ew, int_w, der_w)

        # 4. computed torque on the nominal model, then the actuator limits
        tr_c, tl_c = torque_from_accel(u_v, u_w, vm, wm, m_n, i_n, md_n, r_n, r_n / l_n)
        tr, tl = tr_c, tl_c
        limited = False
        if sat_on:
            if abs(tr) > tau_max:
                tr = math.copysign(tau_max, tr)
                limited = True
            if abs(tl) > tau_max:
                tl = math.copysign(tau_max, tl)
                limited = True
        vr_raw = 0.0
        vl_raw = 0.0
        if motor_on:
            imax = pl[P_IMAX]
            ir_ref = tr / ktau
            il_ref = tl / ktau
            if abs(ir_ref) > imax:
                ir_ref = math.copysign(imax, ir_ref)
                limited = True
            if abs(il_ref) > imax:
                il_ref = math.copysign(imax, il_ref)
                limited = True
            tr = ktau * ir_ref
            tl = ktau * il_ref
            # voltage feed-forward: resistive drop plus back-EMF at the measured wheel speeds
            vr_cmd = pl[P_RA] * ir_ref + pl[P_KB] * pl[P_GEAR] * (vm + l_n * wm) / r_n
            vl_cmd = pl[P_RA] * il_ref + pl[P_KB] * pl[P_GEAR] * (vm - l_n * wm) / r_n
            vr_raw = vr_cmd
            vl_raw = vl_cmd
            vmax = pl[P_VMAX]
            if abs(vr_cmd) > vmax:
                vr_cmd = math.copysign(vmax, vr_cmd)
                limited = True
            if abs(vl_cmd) > vmax:
                vl_cmd = math.copysign(vmax, vl_cmd)
                limited = True
        if guard_beta:  # 4b. the adaptation's freeze and box, now that the limits are known
            s_r = 0.0
            s_l = 0.0
            if freeze:  # each wheel: its torque (and current) limit, else its voltage limit
                s_r = limit_direction(tr_c, tr)
                s_l = limit_direction(tl_c, tl)
                if motor_on:
                    s_r = s_r if s_r != 0.0 else limit_direction(vr_raw, vr_cmd)
                    s_l = s_l if s_l != 0.0 else limit_direction(vl_raw, vl_cmd)
            for j in range(7):
                beta[j] = adapt_guard(beta[j], beta_old[j], cv_dir, s_r + s_l, b_lo, b_hi)
                beta[7 + j] = adapt_guard(beta[7 + j], beta_old[7 + j], cw_dir, s_r - s_l,
                                          b_lo, b_hi)
        if limited:
            n_sat += 1
            if aw_mode != AW_NONE:
                uv_eff, uw_eff = accel_from_torque(tr, tl, vm, wm, m_n, i_n, md_n, r_n, l_n,
                                                   False)
                int_v = anti_windup(aw_mode, True, int_v, int_v_old, u_v, uv_eff, ev, ki1, dt,
                                    aw_tt * ki1, False)
                int_w = anti_windup(aw_mode, True, int_w, int_w_old, u_w, uw_eff, ew, ki2, dt,
                                    aw_tt * ki2, False)

        # 5. metrics (true errors) and log of sample k
        if has_noise:
            e_x, e_y, e_th, x_e, y_e = tracking_errors(x_r, y_r, th_r, s[0], s[1], s[2])
            ev = v_c - s[3]
            ew = w_c - s[4]
        e_pos = math.sqrt(e_x * e_x + e_y * e_y)
        if motor_on:  # the torque the wheels get is the armature current's
            tr_a = ktau * s[5]
            tl_a = ktau * s[6]
        else:
            tr_a = tr
            tl_a = tl
        sx2 += e_x * e_x
        sy2 += e_y * e_y
        sth2 += e_th * e_th
        sp2 += e_pos * e_pos
        if e_pos > peak:
            peak = e_pos
            peak_t = t
        scratch[k] = e_pos
        if k > 0:
            chat += abs(w_c - wc_prev)
        wc_prev = w_c
        atau = max(abs(tr_c), abs(tl_c))
        if atau > max_tau:
            max_tau = atau
        n_done = k + 1
        if do_log:
            row = log[k]
            row[0], row[1], row[2], row[3], row[4], row[5] = t, s[0], s[1], s[2], s[3], s[4]
            row[6], row[7], row[8] = x_r, y_r, th_r
            row[9], row[10], row[11], row[12] = e_x, e_y, e_th, e_pos
            row[13], row[14], row[15], row[16] = v_c, w_c, tr_a, tl_a
            row[17], row[18], row[19], row[20] = v_r, w_r, x_e, y_e
            row[21], row[22], row[23], row[24] = ss1, ss2, u_v, u_w
            row[25], row[26], row[27], row[28] = tr_c, tl_c, s[5], s[6]
            row[29], row[30] = int_v, int_w
            if ctrl != AFSMC:
                for j in range(14):
                    row[LOG_BETA0 + j] = 0.0
        if k == n:
            break
        d_itae, d_iae, d_ise = sample_costs(x_e, y_e, e_th, ev, ew, t, dt)
        itae += d_itae
        iae += d_iae
        ise += d_ise
        effort += (tr_a * tr_a + tl_a * tl_a) * dt

        # 6. plant over [t_k, t_k + dt], RK4, inputs held
        if motor_on:
            u[0], u[1] = vr_cmd, vl_cmd
        else:
            u[0], u[1] = tr, tl
        _rk4_step(t, s, u, dt, pl, dist, 2 * k, k1, k2, k3, k4, tmp)
        if not (in_bounds(s[S_X], s[S_Y], s[S_TH], s[S_V], s[S_W], v_c, w_c, max_state)
                and math.isfinite(s[S_IR]) and math.isfinite(s[S_IL])):
            diverged = True
            break

    band = max(SETTLE_FRACTION * peak, SETTLE_FLOOR)
    last_out = -1
    for j in range(n_done - 1, -1, -1):
        if scratch[j] > band:
            last_out = j
            break
    finish_metrics(met, n_done, dt, diverged, copt[C_PENALTY], sx2, sy2, sth2, sp2, peak, peak_t,
                   last_out, itae, iae, ise, effort, max_tau, float(n_sat), chat, guards, e_pos)
    return n_done


@njit(cache=True, nogil=True, error_model="numpy")
def _batch(ctrl, gains, copt, mf, nom, plants, q0s, dts, ns, refs, dists, noises, out):
    """Evaluate every individual on every scenario; ``out`` shape (n_ind, n_scen, N_METRICS).

    Scenario s uses plants[s], q0s[s], dts[s], ns[s], refs[s], dists[s], noises[s]. Memory is
    O(n_ind x n_scen) plus one scratch vector: no time series are kept.
    """
    nmax = np.int64(0)
    for s in range(ns.shape[0]):
        nmax = max(nmax, ns[s])
    scratch = np.empty(nmax + 1)
    nolog = np.empty((0, N_LOG))
    for i in range(gains.shape[0]):
        for s in range(ns.shape[0]):
            _run(ctrl, gains[i], copt, mf, nom, plants[s], q0s[s], dts[s], ns[s], refs[s],
                 dists[s], noises[s], nolog, scratch, out[i, s])
