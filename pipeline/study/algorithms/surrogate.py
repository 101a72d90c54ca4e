"""A full quadratic model of log fitness, fitted by ridge regression on the best evaluations so
far; the algorithms use it to *screen* candidates (rank many, evaluate the few it predicts best),
which costs no evaluation.

In 11 dimensions a quadratic has 1 + 11 + 66 = 78 coefficients; the fit takes the best half of
the evaluated points (at least ``min_points``), so that diverged individuals (the penalty) and
the far, flat part of the landscape do not bend the model near the good region. The logarithm
makes the model's error relative, which suits an ITAE that spans decades.
"""

from __future__ import annotations

import numpy as np


def quadratic_features(u: np.ndarray) -> np.ndarray:
    """[1, u_i, u_i u_j (i <= j)] of each row.

    Parameters
    ----------
    u : ndarray, shape (k, n)

    Returns
    -------
    ndarray, shape (k, 1 + n + n (n + 1) / 2)
    """
    n = u.shape[1]
    i, j = np.triu_indices(n)
    return np.hstack([np.ones((len(u), 1)), u, u[:, i] * u[:, j]])


def fit_log_quadratic(x: np.ndarray, f: np.ndarray, min_points: int = 100,
                      ridge: float = 1e-6) -> np.ndarray:
    """Coefficients of the quadratic model of log f (see :func:`predict`).

    Parameters
    ----------
    x : ndarray, shape (N, n) — evaluated points, normalised [-]
    f : ndarray, shape (N,) — their fitness (> 0; zero is floored at 1e-300)
    min_points : int — fit on the best max(min_points, N / 2) points
    ridge : float — Tikhonov weight per point, on every coefficient [-]

    Returns
    -------
    ndarray, shape (n_features,)
    """
    y = np.log(np.maximum(np.asarray(f, dtype=float), 1e-300))
    keep = np.argsort(y, kind="stable")[: max(min_points, len(y) // 2)]
    a = quadratic_features(np.asarray(x, dtype=float)[keep])
    # einsum, not BLAS: a threaded BLAS fights the simulation's threads for the cores, and
    # costs more than the product itself at this size
    lhs = np.einsum("ki,kj->ij", a, a) + ridge * len(keep) * np.eye(a.shape[1])
    return np.linalg.solve(lhs, np.einsum("ki,k->i", a, y[keep]))


def predict(coef: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Predicted log fitness of each row of ``u`` (shape (k, n)) -> shape (k,)."""
    return np.einsum("ki,i->k", quadratic_features(np.asarray(u, dtype=float)), coef)
