"""The figure of the thesis's reported numbers against the same numbers reproduced here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ...tables import COLUMNS
from .style import colours, save, subplots

REPORTED = "thesis, as reported (Tables 5.3-5.6, §5.2.1)"
_MARKERS = ("D", "o", "s", "^", "v", "P")


def reported_vs_reproduced(values: pd.DataFrame, path: Path) -> Path:
    """Per scenario, each metric the thesis reports, as it reports it and as the gain sets
    simulated here give it, on one log axis per scenario.

    Parameters
    ----------
    values : DataFrame with columns scenario (panel title), metric (a metrics-table column),
        source (:data:`REPORTED` or a gain set's label) and value (in the metric's unit);
        the order of the rows gives the order of panels, metrics and sources
    path : output PNG

    A value a log axis cannot show (0, or NaN: e.g. a settling time never reached) is drawn as
    a hollow marker on the bottom edge with its value written next to it.
    """
    scen = list(dict.fromkeys(values["scenario"]))
    sources = list(dict.fromkeys(values["source"]))
    col = colours([s for s in sources if s != REPORTED])
    col[REPORTED] = "black"
    ncol = 2 if len(scen) > 1 else 1
    nrow = int(np.ceil(len(scen) / ncol))
    fig, axes = subplots(nrow, ncol, figsize=(6.0 * ncol, 3.9 * nrow + 0.6), squeeze=False)
    width = 0.8 / max(len(sources), 1)
    for ax, name in zip(axes.flat, scen, strict=False):
        sub = values[values["scenario"] == name]
        metrics = list(dict.fromkeys(sub["metric"]))
        pos = sub["value"].to_numpy(float)
        pos = pos[np.isfinite(pos) & (pos > 0)]
        lo = pos.min() / 4 if pos.size else 1e-4
        for j, src in enumerate(sources):
            s = sub[sub["source"] == src].set_index("metric")["value"]
            for i, m in enumerate(metrics):
                if m not in s:
                    continue
                x, v = i + (j - (len(sources) - 1) / 2) * width, float(s[m])
                mk = _MARKERS[j % len(_MARKERS)]
                if np.isfinite(v) and v > 0:
                    ax.plot(x, v, mk, color=col[src], ms=7, mec="black", mew=0.5, zorder=3)
                else:
                    ax.plot(x, lo, mk, mfc="white", mec=col[src], ms=7, clip_on=False, zorder=3)
                    ax.text(x, lo * 1.35, "NaN" if not np.isfinite(v) else f"{v:g}",
                            fontsize=6.5, ha="center", color=col[src], rotation=90)
        ax.set_yscale("log")
        ax.set_ylim(bottom=lo)
        # label 1-2-5 steps when the panel spans less than two decades (else the decades)
        span = np.log10(ax.get_ylim()[1] / lo)
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0) if span < 2 else (1.0,)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xticks(range(len(metrics)),
                      [f"{m}\n[{COLUMNS[m].unit}]" for m in metrics], fontsize=7)
        ax.set_xlim(-0.6, len(metrics) - 0.4)
        ax.set_ylabel("value, log scale [unit under each metric]", fontsize=8)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3, which="both", axis="y")
    for ax in axes.flat[len(scen):]:
        ax.set_visible(False)
    handles = [Line2D([], [], ls="", marker=_MARKERS[j % len(_MARKERS)], color=col[s],
                      mec="black", mew=0.5, ms=7, label=s) for j, s in enumerate(sources)]
    fig.suptitle("The thesis's reported tracking numbers against the same numbers reproduced "
                 "here\n(hollow marker on the bottom edge: 0, or NaN = never settled; a log axis "
                 "cannot show them)",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0.08 / nrow, 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 3), fontsize=8,
               frameon=False)
    return save(fig, path)
