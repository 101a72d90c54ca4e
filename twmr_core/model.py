"""Plant model: kinematics (3.34), Lagrangian dynamics (3.88) and the optional DC motors.

State s, shape (7,), named here and nowhere else:

    s[0] x [m], s[1] y [m], s[2] theta [rad]   pose of the axle midpoint
    s[3] v [m/s], s[4] omega [rad/s]            forward speed and turn rate
    s[5] i_r [A], s[6] i_l [A]                  armature currents (used only with the motor model)

Input u, shape (4,): u[0], u[1] are the right and left wheel torques [N m], or with the motor model
the right and left armature voltages [V]; u[2], u[3] are the disturbance (tau_dv [N], tau_domega
[N m]) of (3.80), (3.85).

Dynamics (3.88), as printed:

    m v' - m d w^2   = (tau_r + tau_l)/r   - tau_dv
    I w' + m d w v   = L (tau_r - tau_l)/r - tau_domega
"""

from __future__ import annotations

import math

import numpy as np

from .kernels.jitcache import njit
from .params import (
    P_D,
    P_GEAR,
    P_I,
    P_KB,
    P_KM,
    P_L,
    P_LA,
    P_M,
    P_MOTOR_ON,
    P_R,
    P_RA,
    RobotParams,
)

S_X, S_Y, S_TH, S_V, S_W, S_IR, S_IL = 0, 1, 2, 3, 4, 5, 6
N_STATE = 7


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def plant_rates(v, w, c, s, ta, tb, du, dw, d, md, m, inertia, recip):
    """x', y' of (3.34) and v', omega' of (3.88), the one statement both kernels integrate.

    Parameters
    ----------
    v [m/s], w [rad/s] : speeds; c, s : cos, sin theta (passed in)
    ta : (tau_r + tau_l) / r [N]; tb : L (tau_r - tau_l) / r [N m]
    du [N], dw [N m] : the disturbance (tau_dv, tau_domega)
    d [m] : centre-of-mass offset; md : m d [kg m]
    m [kg], inertia [kg m^2] : or their reciprocals where ``recip`` (a literal)

    Returns
    -------
    x' [m/s], y' [m/s], v' [m/s^2], omega' [rad/s^2]
    """
    acc_v = (ta - du) + md * w * w
    acc_w = (tb - dw) - md * w * v
    if recip:
        return v * c - d * w * s, v * s + d * w * c, acc_v * m, acc_w * inertia
    return v * c - d * w * s, v * s + d * w * c, acc_v / m, acc_w / inertia


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def rk4_combine(x, dt6, k1, k2, k3, k4):
    """The classic RK4 update x + dt/6 (k1 + 2 k2 + 2 k3 + k4), with dt6 = dt / 6."""
    return x + dt6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit(cache=True, nogil=True, error_model="numpy")
def _rhs(t, s, u, p, out):
    """Plant right-hand side ds/dt = f(t, s, u; p), written into ``out`` (shape (7,))."""
    m, inertia, d, r, half = p[P_M], p[P_I], p[P_D], p[P_R], p[P_L]
    th, v, w = s[S_TH], s[S_V], s[S_W]
    out[S_TH] = w
    if p[P_MOTOR_ON] > 0.5:
        gear, km = p[P_GEAR], p[P_KM]
        tau_r = gear * km * s[S_IR]
        tau_l = gear * km * s[S_IL]
        # back-EMF from the motor shaft speed, gear times the wheel speed (v +- L w)/r
        wm_r = gear * (v + half * w) / r
        wm_l = gear * (v - half * w) / r
        out[S_IR] = (u[0] - p[P_RA] * s[S_IR] - p[P_KB] * wm_r) / p[P_LA]
        out[S_IL] = (u[1] - p[P_RA] * s[S_IL] - p[P_KB] * wm_l) / p[P_LA]
    else:
        tau_r = u[0]
        tau_l = u[1]
        out[S_IR] = 0.0
        out[S_IL] = 0.0
    out[S_X], out[S_Y], out[S_V], out[S_W] = plant_rates(
        v, w, math.cos(th), math.sin(th), (tau_r + tau_l) / r, half * (tau_r - tau_l) / r, u[2],
        u[3], d, m * d, m, inertia, False)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _rk4_step(t, s, u, dt, p, dist, j, k1, k2, k3, k4, tmp):
    """One classic RK4 step of the plant over [t, t + dt], inputs held, in place on ``s``
    (IR-inlined into its one call site in the reference kernel, where no fastmath applies).

    The disturbance is sampled on the half-step grid: ``dist[j]``, ``dist[j + 1]``,
    ``dist[j + 2]`` are its values at t, t + dt/2 and t + dt (j = 2k). ``dist`` may have no rows,
    which means no disturbance.
    """
    has_dist = dist.shape[0] > 0
    h2 = 0.5 * dt
    if has_dist:
        u[2], u[3] = dist[j, 0], dist[j, 1]
    _rhs(t, s, u, p, k1)
    for i in range(N_STATE):
        tmp[i] = s[i] + h2 * k1[i]
    if has_dist:
        u[2], u[3] = dist[j + 1, 0], dist[j + 1, 1]
    _rhs(t + h2, tmp, u, p, k2)
    for i in range(N_STATE):
        tmp[i] = s[i] + h2 * k2[i]
    _rhs(t + h2, tmp, u, p, k3)
    for i in range(N_STATE):
        tmp[i] = s[i] + dt * k3[i]
    if has_dist:
        u[2], u[3] = dist[j + 2, 0], dist[j + 2, 1]
    _rhs(t + dt, tmp, u, p, k4)
    dt6 = dt / 6.0
    for i in range(N_STATE):
        s[i] = rk4_combine(s[i], dt6, k1[i], k2[i], k3[i], k4[i])


@njit(cache=True, nogil=True, error_model="numpy")
def _open_loop(s0, inputs, dt, p, dist, out):
    """Integrate the plant open loop. ``inputs`` shape (n, 2) held per step; ``out`` (n+1, 7)."""
    n = inputs.shape[0]
    s = s0.copy()
    u = np.zeros(4)
    k1, k2, k3, k4, tmp = (np.empty(N_STATE), np.empty(N_STATE), np.empty(N_STATE),
                           np.empty(N_STATE), np.empty(N_STATE))
    out[0, :] = s
    for k in range(n):
        u[0], u[1] = inputs[k, 0], inputs[k, 1]
        _rk4_step(k * dt, s, u, dt, p, dist, 2 * k, k1, k2, k3, k4, tmp)
        out[k + 1, :] = s


def dynamics(t, s, u, params: RobotParams | None = None, disturbance=(0.0, 0.0)) -> np.ndarray:
    """Checked public right-hand side of the plant.

    Parameters
    ----------
    t : float — time [s] (the plant is time-invariant; kept for the common signature)
    s : array_like, shape (5,) or (7,) — x [m], y [m], theta [rad], v [m/s], omega [rad/s]
        [, i_r [A], i_l [A]]
    u : array_like, shape (2,) — wheel torques [N m] (or armature voltages [V] with the motor)
    params : RobotParams, optional — the plant (Table 3.1 by default)
    disturbance : (tau_dv [N], tau_domega [N m])

    Returns
    -------
    ndarray, same length as ``s`` — ds/dt
    """
    params = params or RobotParams()
    s = np.asarray(s, dtype=float)
    if s.shape not in ((5,), (7,)):
        raise ValueError(f"state must have 5 or 7 entries, got shape {s.shape}")
    full = np.zeros(N_STATE)
    full[: s.size] = s
    uu = np.zeros(4)
    uu[:2] = np.asarray(u, dtype=float)
    uu[2:] = np.asarray(disturbance, dtype=float)
    out = np.empty(N_STATE)
    _rhs(float(t), full, uu, params.to_array(), out)
    return out[: s.size]


def simulate_open_loop(inputs, T: float, dt: float = 1e-3, params: RobotParams | None = None,
                       s0=None, disturbance=None) -> np.ndarray:
    """Open-loop response to held wheel inputs (torques, or voltages with the motor model).

    Parameters
    ----------
    inputs : array_like, shape (2,) or (n, 2) — constant, or one pair per step
    T : float — horizon [s]; n = round(T / dt)
    dt : float — step [s]
    s0 : array_like, shape (5,) or (7,), optional — initial state (zeros by default)
    disturbance : ndarray, shape (2 n + 1, 2), optional — (tau_dv, tau_domega) on the half-step
        grid t = j dt / 2

    Returns
    -------
    ndarray, shape (n + 1, 7) — the state at t_k = k dt
    """
    params = params or RobotParams()
    if not (dt > 0 and T > 0):
        raise ValueError("T and dt must be > 0")
    n = int(round(T / dt))
    u = np.asarray(inputs, dtype=float)
    u = np.broadcast_to(u, (n, 2)).copy() if u.ndim == 1 else np.ascontiguousarray(u)
    if u.shape != (n, 2):
        raise ValueError(f"inputs must have shape (2,) or ({n}, 2), got {u.shape}")
    full = np.zeros(N_STATE)
    if s0 is not None:
        s0 = np.asarray(s0, dtype=float)
        full[: s0.size] = s0
    dist = np.zeros((0, 2)) if disturbance is None else np.ascontiguousarray(disturbance, float)
    if dist.shape[0] not in (0, 2 * n + 1):
        raise ValueError(f"disturbance must have {2 * n + 1} rows (half-step grid)")
    out = np.empty((n + 1, N_STATE))
    _open_loop(full, u, float(dt), params.to_array(), dist, out)
    return out
