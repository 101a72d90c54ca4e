"""Control laws as small jitted functions on floats (SPEC §4-§6).

- tracking errors in the world and robot frames (Appendix A7);
- the kinematic sliding surface and equivalent control (4.10)-(4.28), with the singularity guard;
- the fuzzy rule weights of Table 4.1 and (4.30);
- the Kanayama et al. (1990) kinematic law, the classic baseline;
- the NPID nonlinear integral gain (4.54) and the computed-torque law (Appendix A3).

Each function returns a tuple of floats; the step loop in :mod:`twmr_core.simulation` calls them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, nogil=True, error_model="numpy")
def wrap_angle(a):
    """Wrap an angle [rad] into (-pi, pi]."""
    # exact for |a| < pi (no offset round trip), which is every call but the first turns
    r = a - TWO_PI * math.floor((a + math.pi) / TWO_PI)
    if r <= -math.pi:
        r = math.pi
    return r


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
    c = math.cos(th)
    s = math.sin(th)
    return e_x, e_y, e_th, c * e_x + s * e_y, -s * e_x + c * e_y


@njit(cache=True, nogil=True, error_model="numpy")
def sliding_surface(lam1, lam2, lam3, x_e, y_e, th_e, v_r, w_r, den_eps):
    """Sliding variables and equivalent control (4.10)-(4.28).

    Returns
    -------
    sigma*_1, sigma*_2, v_eq [m/s], omega_eq [rad/s], guard (1.0 if |den| < den_eps, else 0.0)
    """
    den = lam2 * x_e + lam3
    guard = 0.0
    if abs(den) < den_eps:
        den = den_eps if den >= 0.0 else -den_eps
        guard = 1.0
    sig2 = lam2 * y_e + lam3 * th_e
    ss1 = -lam1 * lam1 * x_e
    ss2 = lam1 * lam1 * x_e * y_e - den * sig2
    a1 = lam1 * v_r * math.cos(th_e)
    a2 = lam2 * v_r * math.sin(th_e) + lam3 * w_r
    v_eq = a1 / lam1 + (y_e / den) * a2
    w_eq = a2 / den
    return ss1, ss2, v_eq, w_eq, guard


@njit(cache=True, nogil=True, error_model="numpy")
def sign(x):
    """MATLAB's sign: -1, 0 or 1."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, nogil=True, error_model="numpy")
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


@njit(cache=True, nogil=True, error_model="numpy")
def kanayama(kx, ky, kth, x_e, y_e, th_e, v_r, w_r):
    """Kanayama et al. (1990).

    v_c = v_r cos th_e + kx x_e,  w_c = w_r + v_r (ky y_e + kth sin th_e).
    """
    return (v_r * math.cos(th_e) + kx * x_e,
            w_r + v_r * (ky * y_e + kth * math.sin(th_e)))


@njit(cache=True, nogil=True, error_model="numpy")
def npid_gain(e, delta):
    """Nonlinear integral gain g(e) = exp(-e^2 / (2 delta^2)) of (4.54)."""
    return math.exp(-e * e / (2.0 * delta * delta))


@njit(cache=True, nogil=True, error_model="numpy")
def computed_torque(u_v, u_w, v, w, m, inertia, d, r, half):
    """tau = E^-1 (H u + C w) on the nominal model (Appendix A3, (3.88)).

    Returns
    -------
    tau_r [N m], tau_l [N m]
    """
    tsum = r * (m * u_v - m * d * w * w)
    tdiff = (r / half) * (inertia * u_w + m * d * w * v)
    return 0.5 * (tsum + tdiff), 0.5 * (tsum - tdiff)


@njit(cache=True, nogil=True, error_model="numpy")
def inverse_computed_torque(tau_r, tau_l, v, w, m, inertia, d, r, half):
    """The accelerations (u_v, u_w) that torques (tau_r, tau_l) give on the nominal model."""
    u_v = ((tau_r + tau_l) / r + m * d * w * w) / m
    u_w = (half * (tau_r - tau_l) / r - m * d * w * v) / inertia
    return u_v, u_w
