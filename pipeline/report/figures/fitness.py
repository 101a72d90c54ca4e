"""Figures of the GA's fitness: convergence per generation and the best fitness over seeds.

A fitness that holds a divergence penalty is known by its ``diverged`` flag (never by its
size: see :mod:`pipeline.report.divergence`); it is drawn on a red band a decade above the
finite values, on a visibly cut axis, so that it does not squash the scale. Fitness values of
two metrics (e.g. ITAE and RMS e_pos sums) never share an axis: each metric gets its own,
labelled with the metric and its unit (:func:`by_metric`, :func:`metric_label`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import FixedLocator, MaxNLocator, NullFormatter

from twmr_core.metrics import METRIC_UNITS

from ..divergence import quantile_diverged
from .style import bottom_legend, save, subplots

# the reference lines are the reference gains simulated here, not numbers the thesis reports
THESIS_GAINS_HERE = "thesis gains, simulated here"
TEXTBOOK_GAINS_HERE = "textbook gains, simulated here"
REF_STYLES = {THESIS_GAINS_HERE: {"color": "tab:red", "ls": "--"},
              TEXTBOOK_GAINS_HERE: {"color": "tab:purple", "ls": "-."}}


def _ceiling(values, diverged) -> float:
    """The y at which diverged fitness values are drawn: a decade above the largest finite,
    positive value of a run that did not diverge."""
    v = np.asarray(values, dtype=float)
    ok = v[np.isfinite(v) & ~np.asarray(diverged, dtype=bool) & (v > 0)]
    return float(ok.max() * 10.0) if ok.size else 1.0


def _sci(v: float) -> str:
    return f"{v:.1e}".replace("e+", "e")


def _ref_style(name: str) -> dict:
    return REF_STYLES.get(name, REF_STYLES[THESIS_GAINS_HERE])


def _penalty_band(ax, ceil: float, true_values):
    """Mark the capped part of a log fitness axis: diverged values are drawn on a red band at
    ``ceil`` (not to scale). The axis is visibly cut below the band (break marks on both
    spines, a dotted line), the band's tick reads 'diverged', and the band's text gives the
    true values (``true_values``: the diverged ones of this panel)."""
    tv = np.asarray(true_values, dtype=float)
    tv = tv[np.isfinite(tv)]
    ax.axhspan(ceil / 1.6, ceil * 1.6, color="tab:red", alpha=0.12)
    if tv.size:
        true = (_sci(tv.min()) if np.isclose(tv.min(), tv.max(), rtol=0.05)
                else f"{_sci(tv.min())} – {_sci(tv.max())}")
        text = f"axis cut — band: ≥ 1 scenario diverged, true fitness {true} (not to scale)"
    else:
        text = "axis cut — band: diverged (penalty) fitness; none in this panel"
    ax.text(0.01, ceil * 2.4, text, transform=ax.get_yaxis_transform(), ha="left",
            va="bottom", fontsize=7, color="tab:red")
    lo, _ = ax.get_ylim()
    ax.set_ylim(lo, ceil * 12.0)
    brk = ceil / 3.2  # between the largest finite value (ceil / 10) and the band
    ax.axhline(brk, color="grey", ls=":", lw=0.8)
    for x in (0.0, 1.0):
        for dy in (0.9, 1.1):
            ax.plot([x - 0.012, x + 0.012], [brk * dy / 1.15, brk * dy * 1.15], color="black",
                    lw=1.0, transform=ax.get_yaxis_transform(), clip_on=False, zorder=10)
    _log_ticks(ax, lo, brk, band=ceil)


def _log_ticks(ax, lo: float, top: float, band: float | None = None) -> None:
    """Decade ticks of a log fitness axis from ``lo`` to below ``top`` (2, 3 and 5 times a
    decade too when that is less than a decade), plus the 'diverged' tick at ``band``."""
    brk = top
    k0, k1 = int(np.floor(np.log10(lo))), int(np.ceil(np.log10(brk)))
    major = [10.0 ** k for k in range(k0, k1 + 1) if lo <= 10.0 ** k < brk]
    minor = [m * 10.0 ** k for k in range(k0, k1 + 1) for m in range(2, 10)
             if lo <= m * 10.0 ** k < brk]
    labels = [f"$10^{{{int(round(np.log10(t)))}}}$" for t in major]
    if len(major) < 2:  # less than a decade below the cut: 2, 3 and 5 times a decade too
        extra = [t for t in minor if round(t / 10.0 ** np.floor(np.log10(t))) in (2, 3, 5)]
        if len(major) + len(extra) < 2:  # within a factor of about 2: every multiple
            extra = list(minor)
        minor = [t for t in minor if t not in extra]
        major = sorted(major + extra)
        if len(major) < 2:  # narrower still (0.052 to 0.058): evenly spaced round values
            major = [t for t in MaxNLocator(nbins=4).tick_values(lo, brk) if lo <= t < brk]
        labels = [f"{t:g}" for t in major]
    extra, extra_labels = ([band], ["diverged"]) if band is not None else ([], [])
    ax.yaxis.set_major_locator(FixedLocator(major + extra))
    ax.yaxis.set_minor_locator(FixedLocator(minor))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_yticks(major + extra, labels + extra_labels)


def _titles(frame: pd.DataFrame, key: str = "controller") -> dict:
    """{group key: panel/tick title}: the frame's 'title' column when it has one."""
    if "title" in frame:
        return dict(zip(frame[key], frame["title"], strict=True))
    return {k: str(k).upper() for k in frame[key]}


# the integral costs sum errors of several units (x_e, y_e [m], e_θ [rad], the v and ω
# tracking errors [m/s, rad/s]), which METRIC_UNITS calls "mixed"; an axis says which
_SUMMED_UNITS = {"itae": "m·s² + rad·s² + m·s + rad·s", "iae": "m·s + rad·s + m + rad",
                 "ise": "m²·s + rad²·s + m²/s + rad²/s"}


def metric_label(metric: str | None) -> str:
    """A fitness's name and unit on an axis: 'fitness: weighted Σ RMS_E_POS [m]', and for the
    integral costs the units they add up, on a second line ('fitness: weighted Σ ITAE\\n[m·s²
    + rad·s² + m·s + rad·s]'); only 'fitness' for None, a frame without a metric column."""
    if metric is None:
        return "fitness"
    if metric in _SUMMED_UNITS:
        return f"fitness: weighted Σ {metric.upper()}\n[{_SUMMED_UNITS[metric]}]"
    unit = METRIC_UNITS.get(metric)
    return f"fitness: weighted Σ {metric.upper()}" + (f" [{unit}]" if unit else "")


def by_metric(frame: pd.DataFrame) -> dict:
    """{fitness metric: [group keys]} of a frame's 'controller' column, in the frame's order,
    the metrics in the order they first appear; one metric None when the frame has no
    'metric' column. Fitness values of two metrics never share an axis."""
    if "metric" not in frame:
        return {None: list(dict.fromkeys(frame["controller"]))}
    out = {}
    for ctrl, metric in dict(zip(frame["controller"], frame["metric"], strict=True)).items():
        out.setdefault(metric, []).append(ctrl)
    return out


def _references(reference, ctrls) -> tuple[dict, np.ndarray, np.ndarray]:
    """The references of these controllers, and their values and flags as arrays."""
    refs = {c: v for c, v in (reference or {}).items() if c in ctrls}
    vals = np.array([v for v, _ in refs.values()], dtype=float)
    flags = np.array([d for _, d in refs.values()], dtype=bool)
    return refs, vals, flags


def carried_median(runs: pd.DataFrame) -> tuple[pd.Series, np.ndarray]:
    """The median over seeds of the best-so-far fitness per generation, a run that stopped
    before the last generation counted with the best it reached (its best so far does not
    change after its last generation), so that the median never rises.

    Parameters
    ----------
    runs : DataFrame with columns seed, gen, best, diverged of one panel

    Returns
    -------
    median : Series indexed by gen
    diverged : ndarray of bool — whether a diverged run's value enters each median
    """
    best = runs.pivot(index="gen", columns="seed", values="best").sort_index().ffill()
    div = runs.pivot(index="gen", columns="seed", values="diverged").sort_index().ffill()
    flags = [quantile_diverged(b[b.notna()], d[b.notna()].astype(bool), 0.5)
             for (_, b), (_, d) in zip(best.iterrows(), div.iterrows(), strict=True)]
    return best.median(axis=1), np.asarray(flags, dtype=bool)


def _panel_grid(groups: dict, ncol_max: int = 3) -> tuple[int, list]:
    """Columns and, per group, its cells (row, column) of a grid in which every group starts a
    new row, so that no row mixes two groups."""
    ncol = min(max(len(g) for g in groups.values()), ncol_max)
    cells, row = [], 0
    for g in groups.values():
        cells.append([(row + i // ncol, i % ncol) for i in range(len(g))])
        row += int(np.ceil(len(g) / ncol))
    return ncol, cells


def convergence(gens: pd.DataFrame, path: Path,
                reference: Mapping[str, tuple[float, bool]] | None = None,
                reference_name: Mapping[str, str] | None = None) -> Path:
    """Best fitness per generation, one thin line per seed and the median over seeds in bold
    (:func:`carried_median`: a run that stopped earlier keeps its last best so far, drawn
    dotted to the panel's last generation), one panel per controller, in the frame's order.
    Panels of one fitness metric share the y-limits of their finite values, labelled with the
    metric and its unit; each metric starts a new row of panels (:func:`by_metric`). Only a
    panel with a diverged value (a run's or the reference gains') gets the cut axis and its
    red penalty band.

    Parameters
    ----------
    gens : DataFrame with columns controller (the group key), seed, gen, best (the run's
        best-so-far fitness), diverged (bool: the best-so-far individual diverged) and
        optionally title (the panel title, e.g. with the experiment) and metric (the fitness
        metric of the group's experiment, a SPEC §8 name)
    reference : {controller: (fitness, diverged)} of reference gains, drawn as a horizontal line
    reference_name : {controller: what the reference gains are}, default
        :data:`THESIS_GAINS_HERE`
    """
    names = reference_name or {}
    groups = by_metric(gens)
    titles = _titles(gens)
    ncol, cells = _panel_grid(groups)
    nrow = cells[-1][-1][0] + 1
    fig, axes = subplots(nrow, ncol, figsize=(5.2 * ncol, 4.0 * nrow), squeeze=False)
    used = {cell for group in cells for cell in group}
    for (i, j), ax in np.ndenumerate(axes):
        ax.set_visible((i, j) in used)
    for (metric, ctrls), group in zip(groups.items(), cells, strict=True):
        gaxes = [axes[c] for c in group]
        _convergence_group(gens[gens["controller"].isin(ctrls)], ctrls, gaxes, titles,
                           reference, names)
        for ax, (_, j) in zip(gaxes, group, strict=True):
            if j == 0:
                ax.set_ylabel(f"best so far, {metric_label(metric)}")
    # one legend for all panels, below them, so that it hides no line
    handles = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    bottom_legend(fig, list(handles.values()), list(handles), 8)
    return save(fig, path)


def _convergence_group(gens: pd.DataFrame, ctrls: list, axes: list, titles: dict, reference,
                       names: Mapping[str, str]) -> None:
    """The panels of :func:`convergence` of one fitness metric, on one y scale."""
    refs, ref_vals, ref_div = _references(reference, ctrls)
    ceil = _ceiling(np.concatenate([gens["best"].to_numpy(float), ref_vals]),
                    np.concatenate([gens["diverged"].to_numpy(bool), ref_div]))
    any_pen = False
    for ax, ctrl in zip(axes, ctrls, strict=True):
        own = gens[gens["controller"] == ctrl]
        sub = own.copy()
        pen = sub["diverged"].to_numpy(bool)
        any_pen |= bool(pen.any())
        sub.loc[pen, "best"] = ceil
        last_gen = sub["gen"].max()
        for seed, g in sub.groupby("seed"):
            (line,) = ax.plot(g["gen"], g["best"], lw=0.9, alpha=0.7, marker=".", ms=3,
                              label=f"seed {seed}")
            if g["gen"].iloc[-1] < last_gen:  # stopped earlier: its best so far carried on
                ax.plot([g["gen"].iloc[-1], last_gen], [g["best"].iloc[-1]] * 2, lw=0.9,
                        ls=":", color=line.get_color(), alpha=0.7)
        med, med_div = carried_median(own)
        med = med.where(~med_div, ceil)
        ax.plot(med.index, med.to_numpy(), color="black", lw=2.2, label="median")
        if ctrl in refs:
            (r, r_div), name = refs[ctrl], names.get(ctrl, THESIS_GAINS_HERE)
            if np.isfinite(r) and not r_div:
                ax.axhline(r, lw=1.2, label=name, **_ref_style(name))
            else:
                any_pen = True
                ax.axhline(ceil, lw=1.2, label=name, **_ref_style(name))
                ax.text(0.98, ceil / 1.8, f"{name}: {_sci(r)} (diverged)", ha="right",
                        va="top", transform=ax.get_yaxis_transform(), fontsize=7,
                        color=_ref_style(name)["color"])
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("generation")
        ax.set_title(titles[ctrl], fontsize=10)
        ax.grid(alpha=0.3)
    # the finite part of every panel on the same limits; the band only where something diverged
    lo = min(ax.get_ylim()[0] for ax in axes)
    hi = ceil / 3.2 if any_pen else max(ax.get_ylim()[1] for ax in axes)
    for ax, ctrl in zip(axes, ctrls, strict=True):
        ax.set_ylim(lo, hi)
        own = gens[(gens["controller"] == ctrl) & gens["diverged"]]["best"].to_numpy(float)
        if ctrl in refs and refs[ctrl][1]:
            own = np.append(own, refs[ctrl][0])
        if own.size:
            _penalty_band(ax, ceil, own)
        else:
            _log_ticks(ax, lo, hi * 1.0001)


def fitness_box(best: pd.DataFrame, path: Path,
                reference: Mapping[str, tuple[float, bool]] | None = None,
                reference_name: Mapping[str, str] | None = None) -> Path:
    """Box plot of the best fitness per controller over seeds, each seed as a dot; a seed whose
    best diverged is drawn on the red penalty band (see :func:`convergence`). One axis per
    fitness metric (:func:`by_metric`), labelled with the metric and its unit.

    Parameters
    ----------
    best : DataFrame with columns controller (the group key), best_fitness, diverged (bool)
        and optionally title (the tick label) and metric (the fitness metric)
    reference, reference_name : as in :func:`convergence`
    """
    names = reference_name or {}
    groups = by_metric(best)
    titles = _titles(best)
    # one row per metric (side by side, ten boxes made a 5:1 strip unreadable at page width)
    width = 1.9 * max(len(c) for c in groups.values()) + 3.0
    fig, axes = subplots(len(groups), 1, figsize=(width, 4.6 * len(groups)), squeeze=False)
    for ax, (metric, ctrls) in zip(axes[:, 0], groups.items(), strict=True):
        _box_axis(ax, best[best["controller"].isin(ctrls)], ctrls, titles, reference, names)
        ax.set_ylabel(f"best {metric_label(metric)}")
    fig.suptitle("Best fitness per controller over seeds (whiskers: min-max)"
                 + ("; one axis per fitness metric" if len(groups) > 1 else ""), fontsize=9)
    handles = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    if handles:
        bottom_legend(fig, list(handles.values()), list(handles), 4)
    else:
        fig.tight_layout()
    return save(fig, path)


def _box_axis(ax, best: pd.DataFrame, ctrls: list, titles: dict, reference,
              names: Mapping[str, str]) -> None:
    """The boxes of :func:`fitness_box` of one fitness metric, on one y scale."""
    refs, ref_vals, ref_div = _references(reference, ctrls)
    allv = np.concatenate([best["best_fitness"].to_numpy(float), ref_vals])
    alld = np.concatenate([best["diverged"].to_numpy(bool), ref_div])
    ceil = _ceiling(allv, alld)
    data = []
    for c in ctrls:
        sel = best["controller"] == c
        d = best.loc[sel, "best_fitness"].to_numpy(dtype=float)
        data.append(np.where(best.loc[sel, "diverged"].to_numpy(bool), ceil, d))
    ax.boxplot(data, whis=(0, 100), widths=0.5)
    ax.set_xticks(range(1, len(ctrls) + 1), [titles[c] for c in ctrls], fontsize=8)
    rng = np.random.default_rng(0)  # jitter only
    for i, d in enumerate(data, start=1):
        ax.plot(i + rng.uniform(-0.08, 0.08, d.size), d, "o", color="tab:blue", ms=4, alpha=0.7)
    labelled = set()
    for i, c in enumerate(ctrls, start=1):
        if c not in refs:
            continue
        (r, r_div), name = refs[c], names.get(c, THESIS_GAINS_HERE)
        st = _ref_style(name)
        y = r if np.isfinite(r) and not r_div else ceil
        ax.plot([i - 0.3, i + 0.3], [y] * 2, lw=1.3,
                label=name if name not in labelled else None, **st)
        labelled.add(name)
        if y == ceil:
            ax.annotate(f"{name}: {_sci(r)}", (i, ceil * 1.15), ha="center", va="bottom",
                        fontsize=7, color=st["color"])
    pos = allv[allv > 0]
    if pos.size and (ceil / pos.min() > 20 or alld.any()):
        ax.set_yscale("log")
    if alld.any():
        _penalty_band(ax, ceil, allv[alld])
    ax.grid(alpha=0.3, axis="y")
