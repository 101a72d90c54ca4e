"""Which fitness statistics a diverged run sets.

A diverged run is known by its flag (the kernels' ``diverged`` metric, stored by the tune in
evaluations.parquet and metrics.parquet), never by the size of its fitness: with weights below 1
or a robust mean over draws, a fitness that holds the penalty can be far below it.
"""

from __future__ import annotations

import math

import numpy as np


def quantile_diverged(values, diverged, q: float) -> bool:
    """Whether a diverged value enters the ``q`` quantile of ``values``.

    The quantile is the one of ``numpy.quantile`` (linear interpolation between the two sorted
    values around position q (n - 1)); it is flagged when either value it is interpolated
    from, with a non-zero weight, comes from a diverged run.

    Parameters
    ----------
    values : array_like, shape (n,) — fitness values
    diverged : array_like of bool, shape (n,) — the flag of each value
    q : float in [0, 1]

    Returns
    -------
    bool — False for an empty ``values``
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return False
    flags = np.asarray(diverged, dtype=bool)[np.argsort(v, kind="stable")]
    pos = q * (v.size - 1)
    lo, frac = int(math.floor(pos)), pos - math.floor(pos)
    return bool((frac < 1.0 and flags[lo]) or (frac > 0.0 and flags[min(lo + 1, v.size - 1)]))
