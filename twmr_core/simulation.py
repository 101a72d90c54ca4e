"""The closed loop: one step loop (SPEC §7) shared by the logging run and the batch evaluator.

``_run`` is the reference kernel: one individual, one scenario, optional logging. It allocates
only its few work vectors, before the loop. ``simulate`` wraps it for one logged run and
``evaluate_batch`` runs it over a gain matrix and a scenario set without storing time series.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .controllers import (
    computed_torque,
    fuzzy_weights,
    inverse_computed_torque,
    kanayama,
    npid_gain,
    sign,
    sliding_surface,
    tracking_errors,
)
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
    METRIC_NAMES,
    N_METRICS,
    SETTLE_FLOOR,
    SETTLE_FRACTION,
)
from .model import N_STATE, _rk4_step
from .params import (
    AFSMC,
    AW_BACKCALC,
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
    ControllerOptions,
    RobotParams,
    controller_code,
    gains_to_kernel,
)
from .references import R_TH, R_V, R_W, R_X, R_Y, Path, get_path

# Logged columns. The first 17 are the public time series of `twmr simulate`.
PUBLIC_COLUMNS = ("t", "x", "y", "theta", "v", "omega", "x_ref", "y_ref", "theta_ref",
                  "e_x", "e_y", "e_theta", "e_pos", "v_c", "omega_c", "tau_r", "tau_l")
EXTRA_COLUMNS = (("v_ref", "omega_ref", "x_e", "y_e", "sigma1", "sigma2", "u_v", "u_omega",
                  "tau_r_cmd", "tau_l_cmd", "i_r", "i_l", "int_v", "int_omega")
                 + tuple(f"beta1_{j}" for j in range(1, 8))
                 + tuple(f"beta2_{j}" for j in range(1, 8)))
LOG_COLUMNS = PUBLIC_COLUMNS + EXTRA_COLUMNS
N_LOG = len(LOG_COLUMNS)
COLUMN_UNITS = {
    "t": "s", "x": "m", "y": "m", "theta": "rad", "v": "m/s", "omega": "rad/s",
    "x_ref": "m", "y_ref": "m", "theta_ref": "rad", "e_x": "m", "e_y": "m", "e_theta": "rad",
    "e_pos": "m", "v_c": "m/s", "omega_c": "rad/s", "tau_r": "N m", "tau_l": "N m",
    "v_ref": "m/s", "omega_ref": "rad/s", "x_e": "m", "y_e": "m", "u_v": "m/s²",
    "u_omega": "rad/s²", "tau_r_cmd": "N m", "tau_l_cmd": "N m", "i_r": "A", "i_l": "A",
}
_BETA0 = LOG_COLUMNS.index("beta1_1")
MAX_STEPS = 20_000_000  # a logged run of this many samples takes about 7 GB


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
    lam1, lam2, lam3, k1g, k2g = g[0], g[1], g[2], g[3], g[4]
    kp1, ki1, kd1, kp2, ki2, kd2 = g[5], g[6], g[7], g[8], g[9], g[10]
    alpha, gam1, gam2 = copt[C_ALPHA], copt[C_GAMMA1], copt[C_GAMMA2]
    delta = copt[C_DELTA]
    nf, den_eps = copt[C_NFILT], copt[C_DEN_EPS]
    aw_mode, aw_tt, max_state = int(copt[C_AW_MODE]), copt[C_AW_TT], copt[C_MAX_STATE]
    m_n, i_n, d_n, r_n, l_n = nom[P_M], nom[P_I], nom[P_D], nom[P_R], nom[P_L]
    sat_on = pl[P_SAT_ON] > 0.5
    tau_max = pl[P_TAU_MAX]
    motor_on = pl[P_MOTOR_ON] > 0.5
    ktau = pl[P_GEAR] * pl[P_KM]  # wheel torque per armature amp [N m / A]

    s = np.zeros(N_STATE)
    s[0], s[1], s[2] = q0[0], q0[1], q0[2]
    u = np.zeros(4)
    k1, k2, k3, k4, tmp = (np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE),
                           np.empty(N_STATE), np.empty(N_STATE))
    beta = np.zeros((2, 7))
    for j in range(7):
        beta[0, j] = copt[C_BETA0 + j]
        beta[1, j] = copt[C_BETA0 + 7 + j]
    smc_k1, smc_k2 = copt[C_SMC_K1], copt[C_SMC_K2]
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
    n_sat = 0
    chat = 0.0
    guards = 0.0
    diverged = False
    e_pos = 0.0
    n_done = 0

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
            v_c, w_c = kanayama(lam1, lam2, lam3, x_e, y_e, e_th, v_r, w_r)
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
                    f1 += beta[0, j] * phi1[j]
                    f2 += beta[1, j] * phi2[j]
                if do_log:
                    for j in range(7):
                        log[k, _BETA0 + j] = beta[0, j]
                        log[k, _BETA0 + 7 + j] = beta[1, j]
                for j in range(7):  # (4.36), forward Euler after use
                    beta[0, j] += dt * gam1 * ss1 * phi1[j]
                    beta[1, j] += dt * gam2 * ss2 * phi2[j]
                v_c = v_eq - f1 - k1g * ss1
                w_c = w_eq - f2 - k2g * ss2
            else:  # SMC, exponential reaching law (Appendix A4), K = 0 by default
                v_c = v_eq - k1g * math.exp(alpha * abs(ss1)) * sign(ss1) - smc_k1 * ss1
                w_c = w_eq - k2g * math.exp(alpha * abs(ss2)) * sign(ss2) - smc_k2 * ss2

        # 3. NPID on the velocity errors, filtered derivative N s / (s + N)
        ev = v_c - vm
        ew = w_c - wm
        if k == 0:
            ev_prev = ev
            ew_prev = ew
        int_v_old = int_v
        int_w_old = int_w
        int_v += dt * npid_gain(ev, delta) * ev
        int_w += dt * npid_gain(ew, delta) * ew
        der_v = (der_v + nf * (ev - ev_prev)) / (1.0 + nf * dt)
        der_w = (der_w + nf * (ew - ew_prev)) / (1.0 + nf * dt)
        ev_prev = ev
        ew_prev = ew
        u_v = kp1 * ev + ki1 * int_v + kd1 * der_v
        u_w = kp2 * ew + ki2 * int_w + kd2 * der_w

        # 4. computed torque on the nominal model, then the actuator limits
        tr_c, tl_c = computed_torque(u_v, u_w, vm, wm, m_n, i_n, d_n, r_n, l_n)
        tr, tl = tr_c, tl_c
        limited = False
        if sat_on:
            if abs(tr) > tau_max:
                tr = math.copysign(tau_max, tr)
                limited = True
            if abs(tl) > tau_max:
                tl = math.copysign(tau_max, tl)
                limited = True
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
            vmax = pl[P_VMAX]
            if abs(vr_cmd) > vmax:
                vr_cmd = math.copysign(vmax, vr_cmd)
                limited = True
            if abs(vl_cmd) > vmax:
                vl_cmd = math.copysign(vmax, vl_cmd)
                limited = True
        if limited:
            n_sat += 1
            if aw_mode != 0:
                uv_eff, uw_eff = inverse_computed_torque(tr, tl, vm, wm, m_n, i_n, d_n, r_n, l_n)
                if aw_mode == AW_CLAMP:
                    # conditional integration: drop this sample's increment where it pushes
                    # further into the limit
                    if (u_v - uv_eff) * ev > 0.0:
                        int_v = int_v_old
                    if (u_w - uw_eff) * ew > 0.0:
                        int_w = int_w_old
                elif aw_mode == AW_BACKCALC:
                    if ki1 != 0.0:
                        int_v += dt * (uv_eff - u_v) / (aw_tt * ki1)
                    if ki2 != 0.0:
                        int_w += dt * (uw_eff - u_w) / (aw_tt * ki2)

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
                    row[_BETA0 + j] = 0.0
        if k == n:
            break
        esum = abs(x_e) + abs(y_e) + abs(e_th) + abs(ev) + abs(ew)
        itae += t * esum * dt
        iae += esum * dt
        ise += (x_e * x_e + y_e * y_e + e_th * e_th + ev * ev + ew * ew) * dt
        effort += (tr_a * tr_a + tl_a * tl_a) * dt

        # 6. plant over [t_k, t_k + dt], RK4, inputs held
        if motor_on:
            u[0], u[1] = vr_cmd, vl_cmd
        else:
            u[0], u[1] = tr, tl
        _rk4_step(t, s, u, dt, pl, dist, 2 * k, k1, k2, k3, k4, tmp)
        ok = True
        for i in range(N_STATE):
            if not math.isfinite(s[i]):
                ok = False
        # a blown-up command (|v_c| or |omega_c| beyond max_state, or NaN) is a diverged run even
        # when a torque limit keeps the plant finite
        if not (abs(s[0]) <= max_state and abs(s[1]) <= max_state and abs(s[3]) <= max_state
                and abs(s[4]) <= max_state and abs(v_c) <= max_state
                and abs(w_c) <= max_state):
            ok = False
        if not ok:
            diverged = True
            break

    nd = float(n_done)
    met[M_RMS_EX] = math.sqrt(sx2 / nd)
    met[M_RMS_EY] = math.sqrt(sy2 / nd)
    met[M_RMS_ETH] = math.sqrt(sth2 / nd)
    met[M_RMS_EPOS] = math.sqrt(sp2 / nd)
    met[M_PEAK] = peak
    met[M_PEAK_T] = peak_t
    band = max(SETTLE_FRACTION * peak, SETTLE_FLOOR)
    last_out = -1
    for j in range(n_done - 1, -1, -1):
        if scratch[j] > band:
            last_out = j
            break
    if diverged or last_out == n_done - 1:
        met[M_SETTLE] = np.nan
    elif last_out < 0:
        met[M_SETTLE] = 0.0
    else:
        met[M_SETTLE] = (last_out + 1) * dt
    if diverged:
        pen = copt[C_PENALTY]
        met[M_ITAE], met[M_IAE], met[M_ISE] = pen, pen, pen
    else:
        met[M_ITAE], met[M_IAE], met[M_ISE] = itae, iae, ise
    met[M_EFFORT] = effort
    met[M_MAXTAU] = max_tau
    met[M_NSAT] = n_sat
    met[M_CHAT] = chat
    met[M_DIVERGED] = 1.0 if diverged else 0.0
    met[M_GUARD] = guards
    met[M_FINAL] = e_pos
    met[M_NSAMP] = nd
    return n_done


@njit(cache=True, nogil=True, error_model="numpy")
def _batch(ctrl, gains, copt, mf, nom, plants, q0s, dts, ns, refs, dists, noises, out):
    """Evaluate every individual on every scenario; ``out`` shape (n_ind, n_scen, N_METRICS).

    Scenario s uses plants[s], q0s[s], dts[s], ns[s], refs[s], dists[s], noises[s]. Memory is
    O(n_ind x n_scen) plus one scratch vector: no time series are kept.
    """
    nmax = 0
    for s in range(ns.shape[0]):
        nmax = max(nmax, ns[s])
    scratch = np.empty(nmax + 1)
    nolog = np.empty((0, N_LOG))
    for i in range(gains.shape[0]):
        for s in range(ns.shape[0]):
            _run(ctrl, gains[i], copt, mf, nom, plants[s], q0s[s], dts[s], ns[s], refs[s],
                 dists[s], noises[s], nolog, scratch, out[i, s])


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment: a reference, a start pose, a horizon and the plant.

    Attributes
    ----------
    trajectory : str or Path — 'line', 'eight', 'circle' or a user :class:`Path`
    q0 : (x [m], y [m], theta [rad]) — initial pose; v = omega = 0
    T : float — horizon [s]; dt : float — sample time [s]; n = round(T / dt) steps
    plant : RobotParams or None — the plant's parameters (None: the nominal model's)
    disturbance : ndarray, shape (2 n + 1, 2), optional — (tau_dv [N], tau_domega [N m]) at
        t = j dt / 2, j = 0 .. 2n (see :mod:`twmr_core.disturbances`)
    noise : ndarray, shape (n + 1, 5), optional — additive noise on the measured
        (x, y, theta, v, omega) at each sample
    name : str — a label for tables
    """

    trajectory: str | Path = "eight"
    q0: tuple = (0.0, 0.0, 0.0)
    T: float = 5.0
    dt: float = 1e-3
    plant: RobotParams | None = None
    disturbance: np.ndarray | None = field(default=None, compare=False, repr=False)
    noise: np.ndarray | None = field(default=None, compare=False, repr=False)
    name: str = ""

    def __post_init__(self):
        q0 = tuple(float(v) for v in self.q0)
        if len(q0) != 3 or not all(math.isfinite(v) for v in q0):
            raise ValueError(f"q0 must be 3 finite numbers (x, y, theta), got {self.q0!r}")
        object.__setattr__(self, "q0", q0)
        for key in ("T", "dt"):
            val = getattr(self, key)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ValueError(f"{key} must be a finite number > 0, got {val!r}")
        if self.dt > self.T:
            raise ValueError(f"dt = {self.dt} must not exceed T = {self.T}")
        if self.n > MAX_STEPS:
            raise ValueError(f"T / dt = {self.n:,} steps is more than the {MAX_STEPS:,} a run "
                             "may have (a logged run keeps ~360 bytes per sample)")
        get_path(self.trajectory)  # validates the name
        n = self.n
        if self.disturbance is not None:
            d = np.ascontiguousarray(self.disturbance, dtype=float)
            if d.shape != (2 * n + 1, 2):
                raise ValueError(f"disturbance must have shape ({2 * n + 1}, 2), got {d.shape}")
            object.__setattr__(self, "disturbance", d)
        if self.noise is not None:
            z = np.ascontiguousarray(self.noise, dtype=float)
            if z.shape != (n + 1, 5):
                raise ValueError(f"noise must have shape ({n + 1}, 5), got {z.shape}")
            object.__setattr__(self, "noise", z)
        if not self.name:
            traj = self.trajectory if isinstance(self.trajectory, str) else self.trajectory.name
            object.__setattr__(self, "name",
                               f"{traj} [{q0[0]:g}, {q0[1]:g}, {q0[2]:.4g}]")

    @property
    def n(self) -> int:
        return int(round(self.T / self.dt))

    @property
    def path(self) -> Path:
        return get_path(self.trajectory)

    def reference(self) -> np.ndarray:
        """Reference samples, shape (n + 1, 7), at t_k = k dt."""
        return self.path.sample(np.arange(self.n + 1) * self.dt)

    def describe(self) -> dict:
        traj = self.trajectory if isinstance(self.trajectory, str) else self.trajectory.name
        return {"name": self.name, "trajectory": traj, "q0": list(self.q0), "T": self.T,
                "dt": self.dt, "plant": None if self.plant is None else self.plant.as_dict(),
                "disturbance": self.disturbance is not None, "noise": self.noise is not None}


THESIS_SCENARIOS = (
    Scenario("line", (0.0, 0.0, 0.0)),
    Scenario("line", (2.0, 1.0, math.pi / 2)),
    Scenario("eight", (0.0, 0.0, 0.0)),
    Scenario("eight", (1.0, 2.0, math.pi / 2)),
)


@dataclass
class SimResult:
    """A logged run: the time series (``log``, one row per sample) and its metrics.

    Attributes
    ----------
    time : ndarray, shape (n_samples,) [s]
    states : ndarray, shape (n_samples, 5) — x [m], y [m], theta [rad], v [m/s], omega [rad/s]
    log : ndarray, shape (n_samples, len(LOG_COLUMNS))
    metrics : dict — SPEC §8 metrics by name
    params : dict — everything that defines the run
    """

    log: np.ndarray
    metrics: dict
    params: dict

    @property
    def time(self) -> np.ndarray:
        return self.log[:, 0]

    @property
    def states(self) -> np.ndarray:
        return self.log[:, 1:6]

    @property
    def diverged(self) -> bool:
        return bool(self.metrics["diverged"])

    def column(self, name: str) -> np.ndarray:
        return self.log[:, LOG_COLUMNS.index(name)]

    def to_pandas(self, columns: Sequence[str] = LOG_COLUMNS):
        """The time series as a DataFrame (default: every logged column)."""
        import pandas as pd

        idx = [LOG_COLUMNS.index(c) for c in columns]
        return pd.DataFrame(self.log[:, idx], columns=list(columns))


def _kernel_inputs(controller, options, nominal):
    options = options or ControllerOptions()
    nominal = nominal or RobotParams()
    return controller_code(controller), options, nominal


def simulate(controller: str = "afsmc", gains=None, scenario: Scenario | None = None,
             nominal: RobotParams | None = None,
             options: ControllerOptions | None = None) -> SimResult:
    """Run one logged closed-loop simulation.

    Parameters
    ----------
    controller : {'afsmc', 'smc', 'kanayama'}
    gains : array_like, optional — the controller's genes (11, or 9 for kanayama); defaults to
        the thesis's Table 5.2 (afsmc) or 5.1 (smc)
    scenario : Scenario, optional — default: the eight from [1, 2, pi/2], T = 5 s
    nominal : RobotParams, optional — the controller's model (Table 3.1); the plant is
        ``scenario.plant`` or, if None, the same parameters
    options : ControllerOptions, optional

    Returns
    -------
    SimResult
    """
    from .params import DEFAULT_GAINS

    code, options, nominal = _kernel_inputs(controller, options, nominal)
    scenario = scenario or Scenario("eight", (1.0, 2.0, math.pi / 2))
    genes = DEFAULT_GAINS[controller] if gains is None else gains
    g = gains_to_kernel(controller, genes)
    if g.ndim != 1:
        raise ValueError("simulate takes one gain vector; use evaluate_batch for a matrix")
    plant = scenario.plant or nominal
    n = scenario.n
    log = np.zeros((n + 1, N_LOG))
    met = np.zeros(N_METRICS)
    n_done = _run(code, g, options.to_array(), options.membership, nominal.to_array(),
                  plant.to_array(), np.array(scenario.q0), float(scenario.dt), n,
                  scenario.reference(), _dist(scenario), _noise(scenario), log,
                  np.empty(n + 1), met)
    metrics = dict(zip(METRIC_NAMES, met.tolist(), strict=True))
    params = {"controller": controller, "gains": np.asarray(genes, float).tolist(),
              "scenario": scenario.describe(), "nominal": nominal.as_dict(),
              "plant": plant.as_dict(), "options": options.as_dict()}
    return SimResult(log[:n_done], metrics, params)


def _dist(sc: Scenario) -> np.ndarray:
    return np.zeros((0, 2)) if sc.disturbance is None else sc.disturbance


def _noise(sc: Scenario) -> np.ndarray:
    return np.zeros((0, 5)) if sc.noise is None else sc.noise


@dataclass(frozen=True)
class PackedScenarios:
    """A scenario set in the kernel's padded-array layout (built once, shared by all batches)."""

    plants: np.ndarray
    q0s: np.ndarray
    dts: np.ndarray
    ns: np.ndarray
    refs: np.ndarray
    dists: np.ndarray
    noises: np.ndarray

    @property
    def n_scenarios(self) -> int:
        return self.ns.shape[0]


def pack_scenarios(scenarios: Sequence[Scenario], nominal: RobotParams | None = None
                   ) -> PackedScenarios:
    """Sample each scenario's reference once and pad everything into arrays for ``_batch``."""
    nominal = nominal or RobotParams()
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("the scenario set is empty")
    ns = np.array([sc.n for sc in scenarios], dtype=np.int64)
    nmax = int(ns.max())
    refs = np.zeros((len(scenarios), nmax + 1, 7))
    any_dist = any(sc.disturbance is not None for sc in scenarios)
    any_noise = any(sc.noise is not None for sc in scenarios)
    dists = np.zeros((len(scenarios), (2 * nmax + 1) if any_dist else 0, 2))
    noises = np.zeros((len(scenarios), (nmax + 1) if any_noise else 0, 5))
    for s, sc in enumerate(scenarios):
        refs[s, : sc.n + 1] = sc.reference()
        if sc.disturbance is not None:
            dists[s, : 2 * sc.n + 1] = sc.disturbance
        if sc.noise is not None:
            noises[s, : sc.n + 1] = sc.noise
    plants = np.stack([(sc.plant or nominal).to_array() for sc in scenarios])
    q0s = np.array([sc.q0 for sc in scenarios])
    dts = np.array([sc.dt for sc in scenarios])
    return PackedScenarios(plants, q0s, dts, ns, refs, dists, noises)


def split_over_threads(task, n_items: int, n_threads: int = 1, executor=None) -> list:
    """Run ``task(lo, hi)`` over contiguous pieces of ``range(n_items)`` on up to ``n_threads``
    threads (the kernels release the GIL) and return the results in order.

    ``executor`` is a thread pool to reuse; by default one is made for the call. With one
    thread the task runs in the calling thread.
    """
    n_threads = max(1, min(int(n_threads), n_items))
    if n_threads == 1:
        return [task(0, n_items)]
    edges = np.linspace(0, n_items, n_threads + 1).round().astype(int)
    pieces = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    if executor is None:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(n_threads) as pool:
            return [f.result() for f in [pool.submit(task, a, b) for a, b in pieces]]
    return [f.result() for f in [executor.submit(task, a, b) for a, b in pieces]]


def evaluate_batch(controller: str, gains, scenarios: Sequence[Scenario] | PackedScenarios,
                   nominal: RobotParams | None = None,
                   options: ControllerOptions | None = None, kernel: str = "auto",
                   n_threads: int = 1, executor=None) -> np.ndarray:
    """Metrics of every individual on every scenario, with no time series stored.

    Parameters
    ----------
    controller : {'afsmc', 'smc', 'kanayama'}
    gains : array_like, shape (n_individuals, n_genes)
    scenarios : sequence of Scenario, or the PackedScenarios of ``pack_scenarios``
    nominal, options : as in :func:`simulate`
    kernel : {'auto', 'fast', 'plain'}
        'plain' runs the reference kernel ``_run`` per individual and scenario. 'fast' runs the
        SIMD kernel of :mod:`twmr_core.fast` (about 10x faster; it agrees with 'plain' to
        rounding, and covers everything but the DC motor model and measurement noise). 'auto'
        takes 'fast' where it applies and 'plain' otherwise.
    n_threads : int
        Split the work over this many threads (the kernels release the GIL): the fast kernel's
        (scenario, block of 32 individuals) items, or the plain kernel's rows. The result does
        not depend on it, bit for bit.
    executor : concurrent.futures.Executor, optional
        A thread pool to run on (keep one open across GA generations); by default one is made
        for the call when ``n_threads > 1``.

    Returns
    -------
    ndarray, shape (n_individuals, n_scenarios, N_METRICS) — columns in ``METRIC_NAMES`` order.
    A diverged run has ``diverged = 1`` and the penalty ITAE; it never raises.
    """
    if kernel not in ("auto", "fast", "plain"):
        raise ValueError(f"kernel must be 'auto', 'fast' or 'plain', got {kernel!r}")
    code, options, nominal = _kernel_inputs(controller, options, nominal)
    g = gains_to_kernel(controller, np.atleast_2d(np.asarray(gains, dtype=float)))
    packed = scenarios if isinstance(scenarios, PackedScenarios) else pack_scenarios(
        scenarios, nominal)
    out = np.zeros((g.shape[0], packed.n_scenarios, N_METRICS))
    if kernel != "plain":
        from . import fast

        if fast.supports(packed.plants, packed.noises, options.membership):
            fast.run_batch(code, g, options.to_array(), options.membership, nominal.to_array(),
                           packed, out, n_threads=n_threads, executor=executor)
            return out
        if kernel == "fast":
            raise ValueError("kernel='fast' does not cover the DC motor model, measurement "
                             "noise or a degenerate membership triangle; use 'auto' or 'plain'")
    args = (options.to_array(), options.membership, nominal.to_array(), packed.plants,
            packed.q0s, packed.dts, packed.ns, packed.refs, packed.dists, packed.noises)
    split_over_threads(lambda a, b: _batch(code, g[a:b], *args, out[a:b]), g.shape[0],
                       n_threads, executor)
    return out
