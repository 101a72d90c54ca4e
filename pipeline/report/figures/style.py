"""What every figure of the report shares: resolution, colours, and making and saving a figure
without pyplot (a ``Figure`` on the Agg canvas: no global figure manager, no backend switch)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 110
REF_STYLE = {"color": "black", "ls": "--", "lw": 1.2, "label": "reference"}
_PALETTE = ("tab:orange", "tab:blue", "tab:green", "tab:red", "tab:purple", "tab:brown")


def colours(labels: Sequence[str]) -> dict:
    """A fixed colour per label, in order."""
    return {lab: _PALETTE[i % len(_PALETTE)] for i, lab in enumerate(labels)}


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple, **kw):
    """A new figure on the Agg canvas and its axes, as ``pyplot.subplots`` returns them.

    Parameters
    ----------
    nrows, ncols : int — the grid of axes
    figsize : (width, height) [inch]
    kw : passed to ``Figure.subplots`` (sharex, sharey, squeeze)
    """
    fig = new_figure(figsize)
    return fig, fig.subplots(nrows, ncols, **kw)


def new_figure(figsize: tuple) -> Figure:
    """An empty figure of ``figsize`` (width, height) [inch] on the Agg canvas."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG at :data:`DPI`; returns ``path``."""
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path
