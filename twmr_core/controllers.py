"""Control laws as small jitted functions on floats (SPEC §4-§6): the one statement of the SPEC
§7 control algebra that both kernels (:mod:`twmr_core.kernels`) inline.

- tracking errors in the world and robot frames (Appendix A7);
- the kinematic sliding surface and equivalent control (4.10)-(4.28), with the singularity guard;
- the SMC reaching law (Appendix A4) and the AFSMC law;
- the fuzzy rule weights of Table 4.1 and (4.30);
- the Kanayama et al. (1990) kinematic law, the classic baseline;
- the NPID update with its nonlinear integral gain (4.54), the computed-torque law (Appendix A3)
  and its inverse, and the anti-windup of the integral.

The helpers marked ``inline="always"`` take and return scalars, so that they vectorise inside
the fast kernel's SIMD loops; Numba inlines them at its IR level, where the caller's fastmath
flags apply. ``wrap_angle``, ``triangle`` and ``sliding_surface`` are IR-inlined too, into their
one call site in the reference kernel (no fastmath there): a function compiled apart costs a
library of its own (compile time). cos, sin and exp are passed in (the fast kernel has its own
branch-free ones). Where the reference kernel divides and the fast kernel multiplies by a
precomputed reciprocal, the helper takes ``recip`` (a literal): with ``recip`` the divisor
arguments are the reciprocals.
"""

from __future__ import annotations

import math

import numpy as np

from .kernels.jitcache import njit
from .params import AW_CLAMP

TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def wrap_angle(a):
    """Wrap an angle [rad] into (-pi, pi]."""
    # exact for |a| < pi (no offset round trip), which is every call but the first turns
    r = a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
    if r <= -math.pi:
        r = math.pi
    return r


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def body_frame(c, s, e_x, e_y):
    """Robot-frame errors x_e, y_e [m] from the world-frame errors and (cos, sin) theta (A7)."""
    return c * e_x + s * e_y, -s * e_x + c * e_y


@njit(cache=True, nogil=True, error_model="numpy")
def tracking_errors(x_r, y_r, th_r, x, y, th):
    """World-frame and robot-frame errors (Appendix A7).

    Returns
    -------
    e_x [m], e_y [m], e_theta [rad] in (-pi, pi], x_e [m], y_e [m]
    """
    e_x = x_r - x
    e_y = y_r - y
    e_th = wrap_angle(th_r - th)
    x_e, y_e = body_frame(math.cos(th), math.sin(th), e_x, e_y)
    return e_x, e_y, e_th, x_e, y_e


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sliding_terms(lam1, l1sq, lam2, lam3, x_e, y_e, th_e, cos_e, sin_e, v_r, w_r, den_eps):
    """The sliding variables (4.10)-(4.28) and the pieces of the equivalent control.

    ``l1sq`` is lambda1^2 and (cos_e, sin_e) are cos, sin of theta_e. The equivalent control is
    v_eq = a1 / lambda1 + (y_e / den) a2 [m/s] and omega_eq = a2 / den [rad/s]; the callers form
    the quotients (the fast kernel with reciprocals).

    Returns
    -------
    den (guarded: |den| >= den_eps), sigma*_1, sigma*_2, a1, a2, guard (1.0 where it fired)
    """
    den = lam2 * x_e + lam3
    small = abs(den) < den_eps
    den = (den_eps if den >= 0.0 else -den_eps) if small else den
    sig2 = lam2 * y_e + lam3 * th_e
    ss1 = -l1sq * x_e
    ss2 = l1sq * x_e * y_e - den * sig2
    a1 = lam1 * v_r * cos_e
    a2 = lam2 * v_r * sin_e + lam3 * w_r
    return den, ss1, ss2, a1, a2, 1.0 if small else 0.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sliding_surface(lam1, lam2, lam3, x_e, y_e, th_e, v_r, w_r, den_eps):
    """Sliding variables and equivalent control (4.10)-(4.28).

    Returns
    -------
    sigma*_1, sigma*_2, v_eq [m/s], omega_eq [rad/s], guard (1.0 if |den| < den_eps, else 0.0)
    """
    den, ss1, ss2, a1, a2, guard = sliding_terms(lam1, lam1 * lam1, lam2, lam3, x_e, y_e, th_e,
                                                 math.cos(th_e), math.sin(th_e), v_r, w_r,
                                                 den_eps)
    v_eq = a1 / lam1 + (y_e / den) * a2
    w_eq = a2 / den
    return ss1, ss2, v_eq, w_eq, guard


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sign(x):
    """MATLAB's sign: -1, 0 or 1."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def reaching_law(eq, q, expo, ss, k):
    """SMC command eq - q exp(alpha |sigma*|) sign(sigma*) - K sigma* (Appendix A4), with
    ``expo`` = exp(alpha |sigma*|) passed in."""
    return eq - q * expo * sign(ss) - k * ss


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def afsmc_law(eq, f_hat, k, ss):
    """AFSMC command eq - f_hat - k sigma*: the fuzzy compensation f_hat replaces the switching
    term (4.29)."""
    return eq - f_hat - k * ss


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def triangle(x, a, b, c):
    """Triangular membership (4.50) with feet a, c and peak b; an infinite foot makes a shoulder
    that is 1 beyond the peak (NB: 1 for x <= b; PB: 1 for x >= b)."""
    if x <= b:
        if a == -np.inf:
            return 1.0
        if x < a:
            return 0.0
        return (x - a) / (b - a)
    if c == np.inf:
        return 1.0
    if x > c:
        return 0.0
    return (c - x) / (c - b)


@njit(cache=True, nogil=True, error_model="numpy")
def fuzzy_weights(x, mf, phi):
    """Normalised rule weights phi_j = mu_j / sum_k mu_k (4.30), written into ``phi``.

    Parameters
    ----------
    x : float — the input sigma*_i
    mf : ndarray, shape (m, 3) — (a, b, c) of each rule's triangle
    phi : ndarray, shape (m,) — output
    """
    total = 0.0
    for j in range(mf.shape[0]):
        mu = triangle(x, mf[j, 0], mf[j, 1], mf[j, 2])
        phi[j] = mu
        total += mu
    if total > 0.0:
        for j in range(mf.shape[0]):
            phi[j] /= total


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def kanayama(kx, ky, kth, x_e, y_e, cos_e, sin_e, v_r, w_r):
    """Kanayama et al. (1990), with (cos_e, sin_e) = cos, sin of theta_e.

    v_c = v_r cos th_e + kx x_e,  w_c = w_r + v_r (ky y_e + kth sin th_e).
    """
    return v_r * cos_e + kx * x_e, w_r + v_r * (ky * y_e + kth * sin_e)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def npid_exponent(e, two_d2, recip):
    """-e^2 / (2 delta^2), the exponent of the NPID integral gain (4.54); ``two_d2`` is
    2 delta^2 (its reciprocal with ``recip``)."""
    return -e * e * two_d2 if recip else -e * e / two_d2


@njit(cache=True, nogil=True, error_model="numpy")
def npid_gain(e, delta):
    """Nonlinear integral gain g(e) = exp(-e^2 / (2 delta^2)) of (4.54)."""
    return math.exp(npid_exponent(e, 2.0 * delta * delta, False))


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def npid_update(e, e_prev, integ, deriv, gain, dt, nf, fd, recip):
    """One NPID step on the velocity error e: the integral with the nonlinear gain ``gain`` =
    g(e) passed in, and the filtered derivative N s / (s + N) by backward Euler, divided by
    fd = 1 + N dt (its reciprocal with ``recip``). Returns the new integral and derivative."""
    num = deriv + nf * (e - e_prev)
    return integ + dt * gain * e, num * fd if recip else num / fd


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def pid_output(kp, ki, kd, e, integ, deriv):
    """The commanded acceleration kp e + ki integral + kd derivative."""
    return kp * e + ki * integ + kd * deriv


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def torque_from_accel(u_v, u_w, v, w, m, inertia, md, r, r_half):
    """tau = E^-1 (H u + C w) on the nominal model (Appendix A3, (3.88)), with md = m d and
    r_half = r / L formed by the caller. Returns tau_r, tau_l [N m]."""
    tsum = r * (m * u_v - md * w * w)
    tdiff = r_half * (inertia * u_w + md * w * v)
    return 0.5 * (tsum + tdiff), 0.5 * (tsum - tdiff)


@njit(cache=True, nogil=True, error_model="numpy")
def computed_torque(u_v, u_w, v, w, m, inertia, d, r, half):
    """tau = E^-1 (H u + C w) on the nominal model (Appendix A3, (3.88)).

    Returns
    -------
    tau_r [N m], tau_l [N m]
    """
    return torque_from_accel(u_v, u_w, v, w, m, inertia, m * d, r, r / half)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def accel_from_torque(tau_r, tau_l, v, w, m, inertia, md, r, half, recip):
    """The accelerations (u_v [m/s^2], u_w [rad/s^2]) that torques (tau_r, tau_l) give on the
    nominal model; md = m d. With ``recip``, m, inertia and r are their reciprocals."""
    if recip:
        return (((tau_r + tau_l) * r + md * w * w) * m,
                (half * (tau_r - tau_l) * r - md * w * v) * inertia)
    return (((tau_r + tau_l) / r + md * w * w) / m,
            (half * (tau_r - tau_l) / r - md * w * v) / inertia)


@njit(cache=True, nogil=True, error_model="numpy")
def inverse_computed_torque(tau_r, tau_l, v, w, m, inertia, d, r, half):
    """The accelerations (u_v, u_w) that torques (tau_r, tau_l) give on the nominal model."""
    return accel_from_torque(tau_r, tau_l, v, w, m, inertia, m * d, r, half, False)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def anti_windup(mode, limited, integ, integ_old, u, u_eff, e, ki, dt, bc, recip):
    """The NPID integral after an actuator limit (mode AW_CLAMP or AW_BACKCALC).

    Clamp (conditional integration): where ``limited`` and the sample's increment pushes
    further into the limit ((u - u_eff) e > 0), the integral before it, ``integ_old``.
    Back-calculation: integ + dt (u_eff - u) / (aw_tt ki) where limited and ki != 0, with
    bc = aw_tt ki (its reciprocal with ``recip``). u_eff is the acceleration the limited
    torques give (:func:`accel_from_torque`).
    """
    if mode == AW_CLAMP:
        return integ_old if limited and (u - u_eff) * e > 0.0 else integ
    corr = dt * (u_eff - u) * bc if recip else dt * (u_eff - u) / bc
    return integ + corr if limited and ki != 0.0 else integ


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def command_limit(c, prev, step, c_max):
    """A velocity command after the command limits: its change from ``prev`` (the previous
    limited command) clipped to +-``step`` (rate limit x dt), then its magnitude to ``c_max``
    (inf: that limit off). A non-finite command is passed through unchanged, so that the
    divergence test still sees it. Same unit as ``c`` (m/s or rad/s).
    """
    if not math.isfinite(c):
        return c
    return min(max(min(max(c, prev - step), prev + step), -c_max), c_max)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def limit_direction(asked, got):
    """+1.0 where a limit gave less than was asked (it acts upward), -1.0 where it gave more,
    0.0 where it did not act."""
    return 1.0 if asked > got else (-1.0 if asked < got else 0.0)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def adapt_guard(b_new, b_old, cmd_dir, wheel_sum, lo, hi):
    """A rule weight beta-hat_ij after its update under the actuator-aware adaptation (SPEC §5).

    ``cmd_dir`` is the ``limit_direction`` of channel i's command limit and ``wheel_sum`` the
    channel's combination of the wheels' torque-limit directions (s_r + s_l for v, s_r - s_l for
    omega). A rise of beta-hat_ij lowers the command (f_hat enters it with a minus), so the
    update is undone where it rises while a limit acts downward, or falls while one acts
    upward; then the weight is clipped to [lo, hi]. With freeze off the caller passes 0.0 for
    both directions.
    """
    up = cmd_dir > 0.0 or wheel_sum > 0.0
    down = cmd_dir < 0.0 or wheel_sum < 0.0
    b = b_old if (b_new < b_old and up) or (b_new > b_old and down) else b_new
    return min(max(b, lo), hi)
