"""Metrics of one run (SPEC §8): names, their place in the kernel's output, and a NumPy
recomputation from a logged time series (used to cross-check the kernel's one-pass sums)."""

from __future__ import annotations

import numpy as np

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

METRIC_UNITS = {
    "rms_e_x": "m", "rms_e_y": "m", "rms_e_theta": "rad", "rms_e_pos": "m",
    "peak_e_pos": "m", "peak_time": "s", "settling_time": "s",
    "itae": "mixed·s²", "iae": "mixed·s", "ise": "mixed²·s",
    "effort": "N²m²s", "max_abs_tau": "N m", "saturated_samples": "-",
    "chattering": "rad/s", "diverged": "-", "guard_count": "-",
    "final_e_pos": "m", "n_samples": "-",
}

SETTLE_FRACTION = 0.02  # band: 2 % of the peak ...
SETTLE_FLOOR = 1e-3     # ... or 1 mm, whichever is larger [m]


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
