"""Named metrics of a batch: a view of ``twmr_core.evaluate_batch``'s bare
(n_individuals, n_scenarios, N_METRICS) array, so that nobody needs ``METRIC_NAMES`` to read it.

>>> bm = BatchMetrics.evaluate("afsmc", genes, scenarios)   # doctest: +SKIP
>>> bm["itae"]             # (n_individuals, n_scenarios) float64
>>> bm["diverged"]         # (n_individuals, n_scenarios) bool
>>> bm.to_pandas()         # one row per individual and scenario, the metrics as columns
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from twmr_core import evaluate_batch
from twmr_core.metrics import METRIC_NAMES, N_METRICS

from .tables import COLUMNS


class BatchMetrics:
    """The metrics of every individual on every scenario, by name.

    Parameters
    ----------
    values : ndarray, shape (n_individuals, n_scenarios, N_METRICS)
        what ``evaluate_batch`` returns (columns in ``METRIC_NAMES`` order)
    scenarios : sequence of str, optional — a name per scenario (default: '0', '1', ...)
    labels : sequence of str, optional — a readable label per scenario ('line [2, 1, π/2]',
        :attr:`twmr_core.Scenario.label`; default: the names)

    Attributes
    ----------
    values : the array, unchanged (float64; counts and the diverged flag as 0/1)
    scenarios : tuple of str
    labels : tuple of str
    """

    names = METRIC_NAMES

    def __init__(self, values: np.ndarray, scenarios: Sequence[str] | None = None,
                 labels: Sequence[str] | None = None):
        values = np.asarray(values)
        if values.ndim != 3 or values.shape[2] != N_METRICS:
            raise ValueError(f"values must have shape (n, s, {N_METRICS}), got {values.shape}")
        self.values = values
        n_s = values.shape[1]
        self.scenarios = tuple(scenarios) if scenarios is not None else tuple(map(str, range(n_s)))
        if len(self.scenarios) != n_s:
            raise ValueError(f"{len(self.scenarios)} scenario names for {n_s} scenarios")
        self.labels = tuple(labels) if labels is not None else self.scenarios
        if len(self.labels) != n_s:
            raise ValueError(f"{len(self.labels)} scenario labels for {n_s} scenarios")

    @classmethod
    def evaluate(cls, controller: str, gains, scenarios, **kwargs) -> BatchMetrics:
        """``evaluate_batch(controller, gains, scenarios, **kwargs)``, named (scenario names
        and labels from the Scenario objects when ``scenarios`` is a list of them)."""
        names = labels = None
        if isinstance(scenarios, Sequence):
            names, labels = [sc.name for sc in scenarios], [sc.label for sc in scenarios]
        return cls(evaluate_batch(controller, gains, scenarios, **kwargs), names, labels)

    @property
    def shape(self) -> tuple[int, int]:
        """(n_individuals, n_scenarios)."""
        return self.values.shape[:2]

    def __getitem__(self, name: str) -> np.ndarray:
        """One metric, shape (n_individuals, n_scenarios), in its table dtype (bool for
        ``diverged``, int64 for the counts)."""
        if name not in self.names:
            raise KeyError(f"{name!r} is not a metric; the metrics are {', '.join(self.names)}")
        return self.values[:, :, self.names.index(name)].astype(COLUMNS[name].dtype)

    def to_pandas(self) -> pd.DataFrame:
        """One row per (individual, scenario): columns individual, scenario, scenario_label,
        then the metrics in ``METRIC_NAMES`` order with the dtypes of the metrics table."""
        n, s = self.shape
        df = pd.DataFrame({"individual": np.repeat(np.arange(n), s),
                           "scenario": np.tile(np.array(self.scenarios, dtype=object), n),
                           "scenario_label": np.tile(np.array(self.labels, dtype=object), n)})
        for name in self.names:
            df[name] = self[name].reshape(-1)
        return df

    def __repr__(self) -> str:
        n, s = self.shape
        return f"BatchMetrics({n} individuals x {s} scenarios: {', '.join(self.names)})"
