"""Metrics of one run (SPEC §8): names, their place in the kernel's output, the per-sample
costs, the divergence test and the final metrics that both kernels share, and a NumPy
recomputation from a logged time series (used to cross-check the kernel's one-pass sums)."""

from __future__ import annotations

import math

import numpy as np

from .kernels.jitcache import njit

METRIC_NAMES = (
    "rms_e_x", "rms_e_y", "rms_e_theta", "rms_e_pos",
    "peak_e_pos", "peak_time", "settling_time",
    "itae", "iae", "ise",
    "effort", "max_abs_tau", "saturated_samples",
    "chattering", "diverged", "guard_count",
    "final_e_pos", "n_samples",
)
(M_RMS_EX, M_RMS_EY, M_RMS_ETH, M_RMS_EPOS, M_PEAK, M_PEAK_T, M_SETTLE, M_ITAE, M_IAE, M_ISE,
 M_EFFORT, M_MAXTAU, M_NSAT, M_CHAT, M_DIVERGED, M_GUARD, M_FINAL, M_NSAMP) = range(18)
N_METRICS = len(METRIC_NAMES)

# Metrics derived from the kernel's columns outside the kernel, so that its output (and every
# table written from it) stays as it is: the share of the samples with a wheel at its torque
# (or voltage) limit, saturated_samples / n_samples [-], in [0, 1].
DERIVED_METRICS = ("sat_share",)

METRIC_UNITS = {
    "rms_e_x": "m", "rms_e_y": "m", "rms_e_theta": "rad", "rms_e_pos": "m",
    "peak_e_pos": "m", "peak_time": "s", "settling_time": "s",
    "itae": "mixed·s²", "iae": "mixed·s", "ise": "mixed²·s",
    "effort": "N²m²s", "max_abs_tau": "N m", "saturated_samples": "-",
    "chattering": "rad/s", "diverged": "-", "guard_count": "-",
    "final_e_pos": "m", "n_samples": "-",
    "sat_share": "-",
}

SETTLE_FRACTION = 0.02  # band: 2 % of the peak ...
SETTLE_FLOOR = 1e-3     # ... or 1 mm, whichever is larger [m]


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def sample_costs(x_e, y_e, e_th, ev, ew, t, dt):
    """The ITAE, IAE and ISE increments of sample k at t = k dt [s] (SPEC §8): the errors x_e,
    y_e [m], theta_e [rad] and the velocity-loop errors ev [m/s], ew [rad/s], summed unweighted."""
    esum = abs(x_e) + abs(y_e) + abs(e_th) + abs(ev) + abs(ew)
    return (t * esum * dt, esum * dt,
            (x_e * x_e + y_e * y_e + e_th * e_th + ev * ev + ew * ew) * dt)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def in_bounds(x, y, th, v, w, v_c, w_c, max_state):
    """The divergence test after a step: False when the state (x, y [m], theta [rad], v [m/s],
    omega [rad/s]) is not finite or |x|, |y|, |v|, |omega| or the command |v_c|, |omega_c| is
    beyond ``max_state`` (a blown-up command diverges even where a torque limit keeps the plant
    finite)."""
    return (math.isfinite(x) & math.isfinite(y) & math.isfinite(th) & math.isfinite(v)
            & math.isfinite(w) & (abs(x) <= max_state) & (abs(y) <= max_state)
            & (abs(v) <= max_state) & (abs(w) <= max_state) & (abs(v_c) <= max_state)
            & (abs(w_c) <= max_state))


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def finish_metrics(met, n_done, dt, diverged, penalty, sx2, sy2, sth2, sp2, peak, peak_t,
                   last_out, itae, iae, ise, effort, max_tau, n_sat, chat, guards, e_pos):
    """Write the SPEC §8 metrics of a run into ``met`` (shape (N_METRICS,)) from its sums.

    n_done : samples taken; dt [s]; diverged : bool; penalty : the ITAE, IAE and ISE of a
    diverged run; sx2 .. sp2 : sums of squared e_x, e_y, e_theta, e_pos; peak [m], peak_t [s];
    last_out : the last sample with e_pos above the final band max(2 % peak, 1 mm), -1 if none;
    itae, iae, ise, effort, max_tau, n_sat, chat, guards : the running sums and counts;
    e_pos : the last sample's position error [m].
    """
    nd = float(n_done)
    met[M_RMS_EX] = math.sqrt(sx2 / nd)
    met[M_RMS_EY] = math.sqrt(sy2 / nd)
    met[M_RMS_ETH] = math.sqrt(sth2 / nd)
    met[M_RMS_EPOS] = math.sqrt(sp2 / nd)
    met[M_PEAK] = peak
    met[M_PEAK_T] = peak_t
    if diverged or last_out == n_done - 1:
        met[M_SETTLE] = np.nan
    elif last_out < 0:
        met[M_SETTLE] = 0.0
    else:
        met[M_SETTLE] = (last_out + 1) * dt
    if diverged:
        met[M_ITAE], met[M_IAE], met[M_ISE] = penalty, penalty, penalty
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


def metric_values(metrics, name: str) -> np.ndarray:
    """One metric of a batch's output, a kernel column or a :data:`DERIVED_METRICS` one.

    Parameters
    ----------
    metrics : ndarray, shape (..., N_METRICS) — in ``METRIC_NAMES`` order
    name : str — a name of ``METRIC_NAMES`` or ``DERIVED_METRICS``

    Returns
    -------
    ndarray, shape (...) — ``sat_share`` is saturated_samples / n_samples (0 for a run with
    no sample)
    """
    metrics = np.asarray(metrics, dtype=float)
    if name == "sat_share":
        return sat_share(metrics[..., M_NSAT], metrics[..., M_NSAMP])
    return metrics[..., METRIC_NAMES.index(name)]


def sat_share(saturated_samples, n_samples) -> np.ndarray:
    """saturated_samples / n_samples [-] elementwise, 0 where a run has no sample."""
    n_sat, n = np.asarray(saturated_samples, dtype=float), np.asarray(n_samples, dtype=float)
    return np.divide(n_sat, n, out=np.zeros(np.broadcast(n_sat, n).shape), where=n > 0)


def settling_time(t: np.ndarray, e_pos: np.ndarray) -> float:
    """First time after which ``e_pos`` stays within max(2 % of its peak, 1 mm).

    Returns 0 if it never leaves the band and NaN if its last sample is still outside.
    """
    band = max(SETTLE_FRACTION * float(np.max(e_pos)), SETTLE_FLOOR)
    outside = np.flatnonzero(e_pos > band)
    if outside.size == 0:
        return 0.0
    j = outside[-1]
    return float("nan") if j == e_pos.size - 1 else float(t[j + 1])


def metrics_from_series(df, dt: float) -> dict:
    """Recompute the tracking metrics from a logged run (the columns of ``SimResult.to_pandas``).

    Only the metrics that the log determines are returned: the RMS errors, peak and its time,
    settling time, final error, ITAE, IAE, ISE (which need the log's extra columns) and chattering.
    """
    t = df["t"].to_numpy()
    e = {c: df[c].to_numpy() for c in ("e_x", "e_y", "e_theta", "e_pos")}
    out = {f"rms_{c}": float(np.sqrt(np.mean(v**2))) for c, v in e.items()}
    k = int(np.argmax(e["e_pos"]))
    out["peak_e_pos"], out["peak_time"] = float(e["e_pos"][k]), float(t[k])
    out["settling_time"] = settling_time(t, e["e_pos"])
    out["final_e_pos"] = float(e["e_pos"][-1])
    if {"x_e", "y_e"} <= set(df.columns):
        terms = np.stack([df["x_e"], df["y_e"], df["e_theta"], df["v_c"] - df["v"],
                          df["omega_c"] - df["omega"]])[:, :-1]
        s = np.abs(terms).sum(axis=0)
        out["itae"] = float(np.sum(t[:-1] * s) * dt)
        out["iae"] = float(np.sum(s) * dt)
        out["ise"] = float(np.sum(terms**2) * dt)
    out["chattering"] = float(np.sum(np.abs(np.diff(df["omega_c"].to_numpy()))))
    return out
