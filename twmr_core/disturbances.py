"""Disturbance torques and measurement noise, drawn in Python and handed to the kernels as arrays.

The kernel evaluates a disturbance at every RK4 stage time, so disturbances are sampled on the
half-step grid t_j = j dt / 2, j = 0 .. 2n (shape (2n + 1, 2): tau_dv [N], tau_domega [N m]).
Measurement noise is one row per sample t_k = k dt (shape (n + 1, 5): x [m], y [m], theta [rad],
v [m/s], omega [rad/s]). Random draws come only from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, replace

import numpy as np

DISTURBANCE_KINDS = ("none", "step", "sinusoid", "random")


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
    a = float(np.exp(-2 * np.pi * cutoff * h))   # AR(1) pole of the sampled low-pass filter
    w = rng.standard_normal((2 * n + 1, 2))
    drive = np.sqrt(1.0 - a * a) * w             # scale x w[j], as one array operation
    drive[0] = w[0]
    # the recursion y_j = a y_(j-1) + drive_j, compiled (a real-robot tune draws hundreds of
    # these per run); imported here, so that importing this module does not import Numba
    from .kernels.filters import ar1_inplace

    ar1_inplace(drive, a)
    return drive * std[None, :]


def measurement_noise(n: int, rng: np.random.Generator, std=(0.0,) * 5) -> np.ndarray:
    """White Gaussian noise on (x, y, theta, v, omega), one row per sample, shape (n + 1, 5)."""
    std = np.asarray(std, dtype=float)
    if std.shape != (5,):
        raise ValueError(f"noise std must have 5 entries (x, y, theta, v, omega), got {std.shape}")
    with np.errstate(over="ignore"):  # reported below, once, in words
        noise = rng.standard_normal((n + 1, 5)) * std[None, :]
    if not np.isfinite(noise).all():
        warnings.warn(f"measurement noise std {', '.join(f'{s:g}' for s in std)} overflows "
                      "float64: some samples are infinite, and the runs diverge",
                      RuntimeWarning, stacklevel=2)
    return noise


@dataclass(frozen=True)
class DisturbanceSpec:
    """A torque disturbance of (3.80), (3.85), the ``[disturbance]`` table of an experiment.

    Attributes
    ----------
    kind : {'none', 'step', 'sinusoid', 'random'} — 'random' is band-limited noise
    amplitude : (tau_dv [N], tau_domega [N m]) of a step or sinusoid
    t0 : float — step time [s]
    freq : float — sinusoid frequency [Hz]
    phase : float — sinusoid phase [rad]
    std : (tau_dv [N], tau_domega [N m]) — standard deviation of a random disturbance
    cutoff : float — corner frequency of the random disturbance [Hz]
    """

    kind: str = "none"
    amplitude: tuple = (0.0, 0.0)
    t0: float = 1.0
    freq: float = 1.0
    phase: float = 0.0
    std: tuple = (0.0, 0.0)
    cutoff: float = 2.0

    def __post_init__(self):
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"unknown disturbance kind {self.kind!r}; choose "
                             f"{', '.join(DISTURBANCE_KINDS)}")
        for name in ("amplitude", "std"):
            val = tuple(float(x) for x in getattr(self, name))
            if len(val) != 2 or not all(math.isfinite(x) for x in val):
                raise ValueError(f"DisturbanceSpec.{name} must be 2 finite numbers "
                                 f"(tau_dv [N], tau_domega [N m]), got {getattr(self, name)!r}")
            object.__setattr__(self, name, val)
        for name in ("t0", "freq", "phase", "cutoff"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"DisturbanceSpec.{name} must be finite, "
                                 f"got {getattr(self, name)!r}")
        if self.t0 < 0 or self.freq < 0 or min(self.std) < 0 or not self.cutoff > 0:
            raise ValueError(f"DisturbanceSpec needs t0 >= 0, freq >= 0, std >= 0 and "
                             f"cutoff > 0, got {self!r}")

    def as_dict(self) -> dict:
        """The canonical mapping (tuples as lists), as experiment files and hashes see it."""
        d = asdict(self)
        d["amplitude"], d["std"] = list(self.amplitude), list(self.std)
        return d

    def scaled(self, factor: float) -> DisturbanceSpec:
        """The same disturbance with amplitude and std multiplied by ``factor`` [-]."""
        return replace(self, amplitude=tuple(factor * a for a in self.amplitude),
                       std=tuple(factor * s for s in self.std))


def make_disturbance(spec: DisturbanceSpec | None, n: int, dt: float,
                     rng: np.random.Generator | None = None) -> np.ndarray | None:
    """The disturbance array of ``spec`` on the half-step grid of n steps of dt [s], shape
    (2n + 1, 2), or None for no disturbance (``spec`` None or of kind 'none').

    ``rng`` is required for a 'random' disturbance.
    """
    if spec is None or spec.kind == "none":
        return None
    if spec.kind == "step":
        return step(n, dt, spec.amplitude, spec.t0)
    if spec.kind == "sinusoid":
        return sinusoid(n, dt, spec.amplitude, spec.freq, spec.phase)
    if rng is None:
        raise ValueError("a random disturbance needs a numpy Generator (a seed)")
    return band_limited(n, dt, rng, spec.std, spec.cutoff)
