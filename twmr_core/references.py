"""Reference trajectories (thesis 4.1-4.4, 5.1, 5.2).

A path is given by its position and its first and second time derivatives; heading, speed and
turn rate follow from (4.2)-(4.4). References are sampled once per scenario on the time grid
t_k = k dt and shared by every individual of a population.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Columns of a sampled reference, shape (n + 1, N_REF).
R_X, R_Y, R_TH, R_V, R_W, R_COS, R_SIN = 0, 1, 2, 3, 4, 5, 6
N_REF = 7


@dataclass(frozen=True)
class Path:
    """A planar path with analytic derivatives.

    Parameters
    ----------
    name : str
    func : callable
        ``func(t) -> (x, dx, ddx, y, dy, ddy)`` for an ndarray ``t`` [s]; positions in [m],
        velocities in [m/s], accelerations in [m/s^2]. Vectorised over ``t``.
    """

    name: str
    func: Callable

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Sample the reference on times ``t``.

        Returns
        -------
        ndarray, shape (len(t), 7)
            x_r [m], y_r [m], theta_r [rad], v_r [m/s], omega_r [rad/s], cos theta_r, sin theta_r.
        """
        t = np.asarray(t, dtype=float)
        x, dx, ddx, y, dy, ddy = (np.broadcast_to(np.asarray(a, dtype=float), t.shape)
                                  for a in self.func(t))
        speed2 = dx * dx + dy * dy
        if np.any(speed2 <= 0.0):
            k = int(np.argmax(speed2 <= 0.0))
            raise ValueError(f"reference {self.name!r} stops at t = {t[k]:g} s: heading and "
                             "omega_r (4.3)-(4.4) are undefined where the path speed is 0")
        out = np.empty((t.size, N_REF))
        out[:, R_X], out[:, R_Y] = x, y
        out[:, R_TH] = np.arctan2(dy, dx)
        out[:, R_V] = np.sqrt(speed2)
        out[:, R_W] = (ddy * dx - ddx * dy) / speed2
        out[:, R_COS] = np.cos(out[:, R_TH])
        out[:, R_SIN] = np.sin(out[:, R_TH])
        if not np.all(np.isfinite(out)):
            raise ValueError(f"reference {self.name!r} is not finite on the time grid")
        return out


def line(slope_x: float = 1.0, slope_y: float = 2.0) -> Path:
    """Straight line (5.1): x_r = t, y_r = 2 t by default."""
    def f(t):
        z = np.zeros_like(t)
        return slope_x * t, slope_x + z, z, slope_y * t, slope_y + z, z
    return Path("line", f)


def eight(ax: float = 5.0, ay: float = 10.0) -> Path:
    """Figure eight (5.2): x_r = -5 sin(t/5), y_r = 10 sin(t/10), analytic derivatives."""
    def f(t):
        sx, cx = np.sin(t / ax), np.cos(t / ax)
        sy, cy = np.sin(t / ay), np.cos(t / ay)
        return (-ax * sx, -cx, sx / ax, ay * sy, cy, -sy / ay)
    return Path("eight", f)


def circle(radius: float = 2.0, rate: float = 0.5) -> Path:
    """Circle through the origin, heading +x at t = 0, counter-clockwise at ``rate`` [rad/s]."""
    def f(t):
        s, c = np.sin(rate * t), np.cos(rate * t)
        return (radius * s, radius * rate * c, -radius * rate**2 * s,
                radius * (1.0 - c), radius * rate * s, radius * rate**2 * c)
    return Path("circle", f)


TRAJECTORIES = {"line": line, "eight": eight, "circle": circle}


def get_path(name: str | Path) -> Path:
    """A built-in path by name, or ``name`` itself if it already is a :class:`Path`."""
    if isinstance(name, Path):
        return name
    try:
        return TRAJECTORIES[name]()
    except KeyError:
        raise ValueError(f"unknown trajectory {name!r}; choose one of "
                         f"{', '.join(TRAJECTORIES)}") from None
