"""Bound handling shared by the algorithms: the normalised gene space and its reflection.

Every algorithm searches the unit cube [0, 1]^n; :func:`to_genes` maps it to the experiment's
bounds. A point outside the cube is folded back by :func:`reflect`, the period-2 triangle wave
(x -> x mod 2, then 2 - x on (1, 2)): it maps the whole real line onto [0, 1] without piling
samples on a bound, as clipping does, so a distribution centred near a bound keeps its shape on
the inside and a bound optimum (Kp1 = Kp2 = 100 in the thesis's best AFSMC gains) is reached
without a bias away from it.
"""

from __future__ import annotations

import numpy as np


def reflect(x: np.ndarray) -> np.ndarray:
    """Fold ``x`` into [0, 1] by mirroring at 0 and 1, periodically (period 2).

    Parameters
    ----------
    x : ndarray — any shape, normalised coordinates [-]

    Returns
    -------
    ndarray, same shape, every entry in [0, 1]
    """
    t = np.mod(np.asarray(x, dtype=float), 2.0)
    return np.where(t > 1.0, 2.0 - t, t)


def flips(x: np.ndarray) -> np.ndarray:
    """True where :func:`reflect` mirrors ``x`` an odd number of times (x mod 2 in (1, 2))."""
    return np.mod(np.asarray(x, dtype=float), 2.0) > 1.0


def to_genes(u: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Genes from normalised coordinates.

    Parameters
    ----------
    u : ndarray, shape (k, n) — points of [0, 1]^n
    bounds : ndarray, shape (n, 2) — lo, hi of each gene (lo = hi fixes the gene)

    Returns
    -------
    ndarray, shape (k, n) — lo + u (hi - lo), clipped to [lo, hi] against rounding
    """
    lo, hi = bounds[:, 0], bounds[:, 1]
    return np.clip(lo + np.asarray(u, dtype=float) * (hi - lo), lo, hi)
