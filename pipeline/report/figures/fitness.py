"""Figures of the GA's fitness: convergence per generation and the best fitness over seeds.

A fitness that holds a divergence penalty is known by its ``diverged`` flag (never by its
size: see :mod:`pipeline.report.divergence`); it is drawn on a red band a decade above the
finite values, on a visibly cut axis, so that it does not squash the scale.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import FixedLocator, MaxNLocator, NullFormatter

from ..divergence import quantile_diverged
from .style import save, subplots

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
    # ticks only below the cut, plus one on the band
    k0, k1 = int(np.floor(np.log10(lo))), int(np.ceil(np.log10(brk)))
    major = [10.0 ** k for k in range(k0, k1 + 1) if lo <= 10.0 ** k < brk]
    minor = [m * 10.0 ** k for k in range(k0, k1 + 1) for m in range(2, 10)
             if lo <= m * 10.0 ** k < brk]
    ax.yaxis.set_major_locator(FixedLocator(major + [ceil]))
    ax.yaxis.set_minor_locator(FixedLocator(minor))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_yticks(major + [ceil], [f"$10^{{{int(round(np.log10(t)))}}}$" for t in major]
                  + ["diverged"])


def _titles(frame: pd.DataFrame, key: str = "controller") -> dict:
    """{group key: panel/tick title}: the frame's 'title' column when it has one."""
    if "title" in frame:
        return dict(zip(frame[key], frame["title"], strict=True))
    return {k: str(k).upper() for k in frame[key]}


def _references(reference, ctrls) -> tuple[dict, np.ndarray, np.ndarray]:
    """The references of these controllers, and their values and flags as arrays."""
    refs = {c: v for c, v in (reference or {}).items() if c in ctrls}
    vals = np.array([v for v, _ in refs.values()], dtype=float)
    flags = np.array([d for _, d in refs.values()], dtype=bool)
    return refs, vals, flags


def convergence(gens: pd.DataFrame, path: Path,
                reference: Mapping[str, tuple[float, bool]] | None = None,
                ylabel: str = "fitness",
                reference_name: Mapping[str, str] | None = None) -> Path:
    """Best fitness per generation, one thin line per seed and the median over seeds in bold,
    one panel per controller, in the frame's order.

    Parameters
    ----------
    gens : DataFrame with columns controller (the group key), seed, gen, best (the run's
        best-so-far fitness), diverged (bool: the best-so-far individual diverged) and
        optionally title (the panel title, e.g. with the experiment)
    reference : {controller: (fitness, diverged)} of reference gains, drawn as a horizontal line
    reference_name : {controller: what the reference gains are}, default
        :data:`THESIS_GAINS_HERE`
    """
    names = reference_name or {}
    ctrls = list(dict.fromkeys(gens["controller"]))
    titles = _titles(gens)
    ncol = min(len(ctrls), 3)
    nrow = int(np.ceil(len(ctrls) / ncol))
    refs, ref_vals, ref_div = _references(reference, ctrls)
    ceil = _ceiling(np.concatenate([gens["best"].to_numpy(float), ref_vals]),
                    np.concatenate([gens["diverged"].to_numpy(bool), ref_div]))
    fig, axes = subplots(nrow, ncol, figsize=(5.2 * ncol, 4.0 * nrow), squeeze=False,
                         sharey=True)
    for ax in axes.flat[len(ctrls):]:
        ax.set_visible(False)
    any_pen = False
    for ax, ctrl in zip(axes.flat, ctrls, strict=False):
        sub = gens[gens["controller"] == ctrl].copy()
        pen = sub["diverged"].to_numpy(bool)
        any_pen |= bool(pen.any())
        sub.loc[pen, "best"] = ceil
        for seed, g in sub.groupby("seed"):
            ax.plot(g["gen"], g["best"], lw=0.9, alpha=0.7, marker=".", ms=3,
                    label=f"seed {seed}")
        own = gens[gens["controller"] == ctrl]
        med = own.groupby("gen")["best"].median()
        med_div = [quantile_diverged(g["best"], g["diverged"], 0.5)
                   for _, g in own.groupby("gen")]
        med = med.where(~np.asarray(med_div, dtype=bool), ceil)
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
    if any_pen:
        for ax, ctrl in zip(axes.flat, ctrls, strict=False):
            own = gens[(gens["controller"] == ctrl) & gens["diverged"]]["best"].to_numpy(float)
            if ctrl in refs and refs[ctrl][1]:
                own = np.append(own, refs[ctrl][0])
            _penalty_band(ax, ceil, own)
    for row in axes:
        row[0].set_ylabel(f"best so far, {ylabel}")
    # one legend for all panels, below them, so that it hides no line
    handles = {}
    for ax in axes.flat[:len(ctrls)]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    fig.tight_layout(rect=(0, 0.08 / nrow, 1, 1))
    fig.legend(handles.values(), handles.keys(), loc="lower center", fontsize=8,
               ncol=min(len(handles), 8), frameon=False)
    return save(fig, path)


def fitness_box(best: pd.DataFrame, path: Path,
                reference: Mapping[str, tuple[float, bool]] | None = None,
                ylabel: str = "fitness",
                reference_name: Mapping[str, str] | None = None) -> Path:
    """Box plot of the best fitness per controller over seeds, each seed as a dot; a seed whose
    best diverged is drawn on the red penalty band (see :func:`convergence`).

    Parameters
    ----------
    best : DataFrame with columns controller (the group key), best_fitness, diverged (bool)
        and optionally title (the tick label)
    reference, reference_name : as in :func:`convergence`
    """
    names = reference_name or {}
    ctrls = list(dict.fromkeys(best["controller"]))
    titles = _titles(best)
    refs, ref_vals, ref_div = _references(reference, ctrls)
    allv = np.concatenate([best["best_fitness"].to_numpy(float), ref_vals])
    alld = np.concatenate([best["diverged"].to_numpy(bool), ref_div])
    ceil = _ceiling(allv, alld)
    data = []
    for c in ctrls:
        sel = best["controller"] == c
        d = best.loc[sel, "best_fitness"].to_numpy(dtype=float)
        data.append(np.where(best.loc[sel, "diverged"].to_numpy(bool), ceil, d))
    fig, ax = subplots(figsize=(1.9 * len(ctrls) + 3.0, 4.4))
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
    ax.set_ylabel(f"best {ylabel}")
    ax.set_title("Best fitness per controller over seeds (whiskers: min-max)", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    if labelled:
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return save(fig, path)
