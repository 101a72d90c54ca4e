"""Bound handling shared by the algorithms: the normalised gene space and its reflection.

Every algorithm searches the unit cube [0, 1]^n; :func:`to_genes` maps it to the experiment's
bounds. A point outside the cube is folded back by :func:`reflect`, the period-2 triangle wave
(x -> x mod 2, then 2 - x on (1, 2)): it maps the whole real line onto [0, 1] without piling
samples on a bound, as clipping does, so a distribution centred near a bound keeps its shape on
the inside and a bound optimum (Kp1 = Kp2 = 100 in the thesis's best AFSMC gains) is reached
without a bias away from it.

A core may also search a gene whose lower bound is 0 on a log-like scale
(:func:`zero_warp`): a gain that may vanish (Ki = 0.03 in [0, 10] in the thesis's best AFSMC
gains) then gets finer steps near 0 than near its upper bound.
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


def zero_warp(u: np.ndarray, bounds: np.ndarray, decades: float) -> np.ndarray:
    """Map the coordinates of the genes whose lower bound is 0 onto a log-like scale.

    ``w = (10^(decades u) - 1) / (10^decades - 1)`` keeps 0 -> 0 and 1 -> 1, and its slope at 0
    is 10^decades times smaller than at 1: the same step in ``u`` moves such a gene that many
    times less near 0 than near its upper bound. Genes with a lower bound other than 0 (and a
    fixed gene, lo = hi = 0) keep ``w = u``.

    Parameters
    ----------
    u : ndarray, shape (k, n) — points of [0, 1]^n
    bounds : ndarray, shape (n, 2) — lo, hi of each gene
    decades : float — the ratio of the end slopes, in decades; 0 leaves ``u`` unchanged [-]

    Returns
    -------
    ndarray, shape (k, n) — points of [0, 1]^n
    """
    u = np.asarray(u, dtype=float)
    if decades == 0.0:
        return u
    a = 10.0 ** decades
    warped = (bounds[:, 0] == 0.0) & (bounds[:, 1] > 0.0)
    return np.where(warped, np.expm1(u * np.log(a)) / (a - 1.0), u)


def to_genes(u: np.ndarray, bounds: np.ndarray, zero_decades: float = 0.0) -> np.ndarray:
    """Genes from normalised coordinates.

    Parameters
    ----------
    u : ndarray, shape (k, n) — points of [0, 1]^n
    bounds : ndarray, shape (n, 2) — lo, hi of each gene (lo = hi fixes the gene)
    zero_decades : float — the :func:`zero_warp` of the genes with lower bound 0 (0: linear)

    Returns
    -------
    ndarray, shape (k, n) — lo + w (hi - lo) with ``w = zero_warp(u, bounds, zero_decades)``,
    clipped to [lo, hi] against rounding
    """
    lo, hi = bounds[:, 0], bounds[:, 1]
    return np.clip(lo + zero_warp(u, bounds, zero_decades) * (hi - lo), lo, hi)
