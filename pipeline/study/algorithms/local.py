"""The local phase at the end of a JADE budget: a (1 + lambda) evolution strategy around the best
point, in the normalised gene space, with the comparisons of the run (Deb's rules, or the
epsilon level, under constraints).

Why: differential evolution's steps are differences of population members, as large as the
population's spread, also when the run is refining one point; a local search that starts at the
spread per gene and shrinks its step when nothing improves spends the last evaluations next to
the best point instead. It is a setting, off by default: on the real-robot problem it did not
beat JADE's own last generations (docs/research/tuner-comparison.md).

- Centre: the best point of the JADE population when the phase starts; it moves to the best
  point of a batch when that one is better by the run's rules (an elitist (1 + lambda)).
- Samples: ``centre + m * sigma * N(0, I)`` folded into [0, 1] by
  :func:`pipeline.study.algorithms.bounds.reflect` (a bound optimum stays reachable), with
  ``sigma`` the population's standard deviation per gene at the start times ``local_step``
  (floored at 1e-4) and ``m`` a step multiplier.
- Step size: the 1/5 success rule on each batch (Kern et al., "Learning probability
  distributions in continuous evolutionary algorithms", Natural Computing 3, 2004):
  m <- m exp((p_s - 0.2) / 0.8), with p_s the share of the batch better than the centre.
- Screening: with the run's surrogate screening on, each sample is the one of ``screen``
  candidates that the model predicts best, as in the JADE generations.

The phase's state is the ``"local"`` entry of the JADE state: plain numbers and arrays.
"""

from __future__ import annotations

import numpy as np

from .bounds import reflect

_TARGET = 0.2  # the success share the step size aims at (the 1/5 rule)


def start(x: np.ndarray, best: int, f: np.ndarray, v: np.ndarray | None, step: float) -> dict:
    """The local phase's state, centred on population member ``best``.

    Parameters
    ----------
    x : ndarray, shape (npop, n) — the population, normalised [-]
    best : int — index of its best member (by the run's rules)
    f, v : its fitness and violations (``v`` None: unconstrained)
    step : float — the first step in units of the population's spread per gene [-]
    """
    sigma = np.maximum(step * x.std(axis=0), 1e-4)
    return {"x": x[best].copy(), "f": float(f[best]),
            "v": None if v is None else float(v[best]), "sigma": sigma, "m": 1.0}


def sample(loc: dict, rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` points around the centre, shape (k, n), in [0, 1]."""
    z = rng.standard_normal((k, len(loc["x"])))
    return reflect(loc["x"] + loc["m"] * loc["sigma"] * z)


def update(loc: dict, u: np.ndarray, better: np.ndarray, best: int | None, fit: np.ndarray,
           viol: np.ndarray | None) -> None:
    """Move the centre and adapt the step after one batch.

    Parameters
    ----------
    u : ndarray, shape (k, n) — the batch
    better : ndarray of bool, shape (k,) — which points are better than the centre
    best : int or None — the batch's best point, when it is better than the centre
    fit, viol : the batch's fitness and violations (``viol`` None: unconstrained)
    """
    if best is not None:
        loc["x"], loc["f"] = u[best].copy(), float(fit[best])
        if viol is not None:
            loc["v"] = float(viol[best])
    loc["m"] = float(loc["m"] * np.exp((better.mean() - _TARGET) / (1.0 - _TARGET)))
