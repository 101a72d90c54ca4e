"""What a logged run returns: the logged columns (their names and units) and :class:`SimResult`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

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
LOG_BETA0 = LOG_COLUMNS.index("beta1_1")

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
