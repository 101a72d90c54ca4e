"""Disturbance torques and measurement noise, drawn in Python and handed to the kernels as arrays.

The kernel evaluates a disturbance at every RK4 stage time, so disturbances are sampled on the
half-step grid t_j = j dt / 2, j = 0 .. 2n (shape (2n + 1, 2): tau_dv [N], tau_domega [N m]).
Measurement noise is one row per sample t_k = k dt (shape (n + 1, 5): x [m], y [m], theta [rad],
v [m/s], omega [rad/s]). Random draws come only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import numpy as np


def half_step_times(n: int, dt: float) -> np.ndarray:
    """t_j = j dt / 2 for j = 0 .. 2n [s]."""
    return np.arange(2 * n + 1) * (0.5 * dt)


def step(n: int, dt: float, amplitude=(0.0, 0.0), t0: float = 1.0) -> np.ndarray:
    """A step of ``amplitude`` (tau_dv [N], tau_domega [N m]) switched on at ``t0`` [s]."""
    t = half_step_times(n, dt)
    return (t[:, None] >= t0) * np.asarray(amplitude, dtype=float)[None, :]


def sinusoid(n: int, dt: float, amplitude=(0.0, 0.0), freq: float = 1.0,
             phase: float = 0.0) -> np.ndarray:
    """amplitude * sin(2 pi freq t + phase), freq [Hz]."""
    t = half_step_times(n, dt)
    return np.sin(2 * np.pi * freq * t + phase)[:, None] * np.asarray(amplitude, float)[None, :]


def band_limited(n: int, dt: float, rng: np.random.Generator, std=(0.0, 0.0),
                 cutoff: float = 2.0) -> np.ndarray:
    """Band-limited random torque: white Gaussian noise through a first-order low-pass filter of
    corner ``cutoff`` [Hz], scaled so that its stationary standard deviation is ``std``.

    The filter runs on the half-step grid and starts from its stationary distribution, so the
    signal is statistically the same at every t.
    """
    std = np.asarray(std, dtype=float)
    h = 0.5 * dt
    a = np.exp(-2 * np.pi * cutoff * h)          # AR(1) pole of the sampled low-pass filter
    w = rng.standard_normal((2 * n + 1, 2))
    out = np.empty_like(w)
    out[0] = w[0]
    scale = np.sqrt(1.0 - a * a)
    for j in range(1, out.shape[0]):
        out[j] = a * out[j - 1] + scale * w[j]
    return out * std[None, :]


def measurement_noise(n: int, rng: np.random.Generator, std=(0.0,) * 5) -> np.ndarray:
    """White Gaussian noise on (x, y, theta, v, omega), one row per sample, shape (n + 1, 5)."""
    std = np.asarray(std, dtype=float)
    if std.shape != (5,):
        raise ValueError(f"noise std must have 5 entries (x, y, theta, v, omega), got {std.shape}")
    return rng.standard_normal((n + 1, 5)) * std[None, :]


def make_disturbance(spec: dict | None, n: int, dt: float,
                     rng: np.random.Generator | None = None) -> np.ndarray | None:
    """Build a disturbance array from a config mapping, or None for no disturbance.

    ``spec`` keys: ``kind`` in {'none', 'step', 'sinusoid', 'random'}; ``amplitude``
    (tau_dv [N], tau_domega [N m]) for step and sinusoid, ``std`` for random; ``t0`` [s] (step),
    ``freq`` [Hz] and ``phase`` [rad] (sinusoid), ``cutoff`` [Hz] (random).
    """
    if not spec or spec.get("kind", "none") == "none":
        return None
    kind = spec["kind"]
    if kind == "step":
        return step(n, dt, spec.get("amplitude", (0.0, 0.0)), spec.get("t0", 1.0))
    if kind == "sinusoid":
        return sinusoid(n, dt, spec.get("amplitude", (0.0, 0.0)), spec.get("freq", 1.0),
                        spec.get("phase", 0.0))
    if kind == "random":
        if rng is None:
            raise ValueError("a random disturbance needs a numpy Generator (a seed)")
        return band_limited(n, dt, rng, spec.get("std", (0.0, 0.0)), spec.get("cutoff", 2.0))
    raise ValueError(f"unknown disturbance kind {kind!r}; choose none, step, sinusoid or random")
