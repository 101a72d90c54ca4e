"""The tuner comparison's figure: best fitness so far against evaluations, per algorithm.

Drawn by ``twmr compare-tuners`` (:mod:`pipeline.compare_tuners`) and shown by the report's
tuner section from a tuners table (algorithm, controller, seed, n_evals, best).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .style import colours, save, subplots


def convergence_figure(table: pd.DataFrame, path: str | Path, metric: str = "itae") -> Path:
    """Median and interquartile band (over the seeds) of the best fitness against the number of
    evaluations, one panel per controller, one colour per algorithm; log fitness axis, limited
    to the range after the first 10 % of the evaluations (before that, divergence penalties of
    1e9 and more would flatten every curve)."""
    ctrls = list(table["controller"].unique())
    algos = list(table["algorithm"].unique())
    col = colours(algos)
    fig, axes = subplots(1, len(ctrls), figsize=(5.6 * len(ctrls), 4.2), squeeze=False)
    for ax, controller in zip(axes[0], ctrls, strict=True):
        lo, hi = np.inf, 0.0
        for algo in algos:
            t = table[(table["controller"] == controller) & (table["algorithm"] == algo)]
            # a run that spent fewer evaluations keeps its final best up to the longest run
            wide = t.pivot(index="n_evals", columns="seed", values="best").ffill()
            q = wide.quantile([0.25, 0.5, 0.75], axis=1).T
            ax.fill_between(q.index, q[0.25], q[0.75], color=col[algo], alpha=0.25, lw=0)
            ax.plot(q.index, q[0.5], color=col[algo], lw=1.6,
                    label=f"{algo} (median, {wide.shape[1]} seeds)")
            late = q[q.index >= 0.1 * q.index.max()]
            lo, hi = min(lo, late[0.25].min()), max(hi, late[0.75].max())
        ax.set_yscale("log")
        if 0 < lo <= hi:
            ax.set_ylim(lo / 1.2, hi * 1.2)
        ax.set_xlabel("evaluations (gene vectors through the fitness) [-]")
        ax.set_ylabel(f"best fitness so far: {metric.upper()} summed over the scenarios")
        ax.set_title(f"{controller}: median and interquartile band over the seeds")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path)
