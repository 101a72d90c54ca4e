"""Figures of single runs: paths, tracking errors, velocities and torques, the adaptive
consequents, and the membership functions of Table 4.1.

A time-series frame has the columns of ``twmr_core.SimResult.to_pandas()`` (t [s], x [m], ...).
A *set* of runs is a dict ``{label: frame}``; each label keeps one colour across every figure.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core.controllers import triangle

from .style import REF_STYLE, colours, save, subplots

_RULES = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
# negative rules blue, ZE dark grey (a diverging map's pale middle would vanish), positive red
_RULE_COLOURS = ("#313695", "#4575b4", "#74add1", "#4d4d4d", "#f46d43", "#d73027", "#a50026")


def xy_paths(scen_runs: Mapping[str, Mapping[str, pd.DataFrame]], path: Path) -> Path:
    """The XY path of every run against the reference, one panel per scenario (Figs 5.5, 5.9,
    5.14).

    Parameters
    ----------
    scen_runs : {scenario name: {label: frame}}
    path : output PNG
    """
    names = list(scen_runs)
    ncol = 2 if len(names) > 1 else 1
    nrow = int(np.ceil(len(names) / ncol))
    fig, axes = subplots(nrow, ncol, figsize=(5.2 * ncol, 4.4 * nrow), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        runs = scen_runs[name]
        col = colours(list(runs))
        first = next(iter(runs.values()))
        for lab, df in runs.items():
            ax.plot(df["x"], df["y"], color=col[lab], lw=1.4, label=lab, zorder=2)
        # the reference on top of the robot paths (a good run hides it otherwise)
        ax.plot(first["x_ref"], first["y_ref"], **REF_STYLE, zorder=4)
        for lab, df in runs.items():
            ax.plot(df["x"].iloc[0], df["y"].iloc[0], "o", mfc=col[lab], mec="black", mew=1.0,
                    ms=8, zorder=5)
        ax.plot(first["x_ref"].iloc[0], first["y_ref"].iloc[0], "s", mfc="white", mec="black",
                mew=1.5, ms=7, zorder=6)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(names):]:
        ax.set_visible(False)
    fig.suptitle("Robot path against the reference (●: start of the robot, □: start of the "
                 "reference)", fontsize=10)
    _figure_legend(fig, axes.flat[0], 0.06 / nrow)
    return save(fig, path)


def _figure_legend(fig, ax, bottom: float):
    """One legend under all panels (from ``ax``'s labelled lines), so that it hides no data."""
    handles, labels = ax.get_legend_handles_labels()
    fig.tight_layout(rect=(0, bottom, 1, 1))
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=8,
               frameon=False)


def errors(runs: Mapping[str, pd.DataFrame], title: str, path: Path,
           zoom: float | None = 1.0) -> Path:
    """e_x, e_y, e_theta and e_pos against time (Figs 5.3, 5.10, 5.15) over the full horizon,
    plus e_pos over the first ``zoom`` seconds and e_pos on a log scale (the residual error)."""
    fig, axes = subplots(2, 3, figsize=(13, 6.4))
    col = colours(list(runs))
    spec = (("e_x", "e_x [m]"), ("e_y", "e_y [m]"), ("e_theta", "e_θ [rad]"),
            ("e_pos", "e_pos [m]"))
    for ax, (c, lab) in zip(axes.flat, spec, strict=False):
        for name, df in runs.items():
            ax.plot(df["t"], df[c], color=col[name], lw=1.2, label=name)
        ax.axhline(0.0, color="grey", lw=0.6)
        ax.set_ylabel(lab)
    t_end = max(float(df["t"].iloc[-1]) for df in runs.values())
    zoom = t_end if zoom is None else min(zoom, t_end)
    ax = axes[1, 1]
    for name, df in runs.items():
        sel = df["t"] <= zoom
        ax.plot(df["t"][sel], df["e_pos"][sel], color=col[name], lw=1.2)
    ax.set_ylabel("e_pos [m]")
    ax.set_title(f"e_pos, first {zoom:g} s", fontsize=9)
    ax = axes[1, 2]
    for name, df in runs.items():
        ax.plot(df["t"], np.maximum(df["e_pos"], 1e-6), color=col[name], lw=1.2)
    ax.set_yscale("log")
    ax.set_ylabel("e_pos [m] (log scale)")
    ax.set_title("e_pos, log scale (floored at 1 µm)", fontsize=9)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    for ax in axes[0]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    _figure_legend(fig, axes[0, 0], 0.05)
    return save(fig, path)


def velocities_torques(runs: Mapping[str, pd.DataFrame], title: str, path: Path,
                       tau_max: float) -> Path:
    """v and omega with their commands, and both wheel torques with the ±tau_max band.

    The torque axes are symmetric-log with the linear part at ±tau_max, so that both the
    transient (often thousands of N m) and the band stay readable. The speed axes span the
    0.5-99.5 % range of the measured speeds (short spikes of the transient run off the axes).
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, axes = subplots(2, 2, figsize=(10, 6.8), sharex=True)
    col = colours(list(runs))
    for name, df in runs.items():
        c = col[name]
        axes[0, 0].plot(df["t"], df["v"], color=c, lw=1.3)
        axes[0, 0].plot(df["t"], df["v_c"], color=c, lw=0.9, ls=":")
        axes[0, 1].plot(df["t"], df["omega"], color=c, lw=1.3)
        axes[0, 1].plot(df["t"], df["omega_c"], color=c, lw=0.9, ls=":")
        axes[1, 0].plot(df["t"], df["tau_r"], color=c, lw=1.0)
        axes[1, 1].plot(df["t"], df["tau_l"], color=c, lw=1.0)
    first = next(iter(runs.values()))
    has_ref = "v_ref" in first
    if has_ref:
        axes[0, 0].plot(first["t"], first["v_ref"], **REF_STYLE)
        axes[0, 1].plot(first["t"], first["omega_ref"], **REF_STYLE)
    axes[0, 0].set_ylabel("v [m/s]")
    axes[0, 1].set_ylabel("ω [rad/s]")
    axes[0, 0].set_title("v (solid: measured, dotted: command v_c)", fontsize=9)
    axes[0, 1].set_title("ω (solid: measured, dotted: command ω_c)", fontsize=9)
    for ax, side in ((axes[1, 0], "right"), (axes[1, 1], "left")):
        ax.axhspan(-tau_max, tau_max, color="tab:green", alpha=0.18)
        ax.set_yscale("symlog", linthresh=tau_max)
        lim = max(abs(v) for v in ax.get_ylim())
        decades = [10.0 ** k for k in range(2, int(np.ceil(np.log10(max(lim, 100.0)))) + 1)]
        ticks = [-d for d in decades[::-1]] + [-tau_max, 0.0, tau_max] + decades
        ax.set_yticks(ticks, [f"{t:.4g}" for t in ticks], fontsize=7)
        ax.set_ylim(-lim * 1.2, lim * 1.2)
        ax.set_ylabel(f"τ_{side[0]} ({side} wheel) [N m]")
        ax.set_xlabel("t [s]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    for ax, cols in ((axes[0, 0], ("v", "v_ref")), (axes[0, 1], ("omega", "omega_ref"))):
        vals = np.concatenate([df[c].to_numpy() for df in runs.values() for c in cols
                               if c in df])
        lo, hi = np.nanpercentile(vals, [0.5, 99.5])
        pad = 0.15 * (hi - lo) + 1e-3
        ax.set_ylim(lo - pad, hi + pad)
    handles = [Line2D([], [], color=col[n], lw=1.5, label=n) for n in runs]
    # a line-style key, not a data series: the label says so
    handles += [Line2D([], [], color="grey", lw=1.3,
                       label="line style, any colour: solid = measured v, ω"),
                Line2D([], [], color="grey", lw=0.9, ls=":",
                       label="line style, any colour: dotted = command v_c, ω_c")]
    if has_ref:
        handles.append(Line2D([], [], **{**REF_STYLE, "label": "reference (v_r, ω_r)"}))
    handles.append(Patch(color="tab:green", alpha=0.3, label=f"|τ| ≤ τ_max = {tau_max:g} N m"))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), 3), fontsize=8,
               frameon=False)
    return save(fig, path)


def betas(scen_runs: Mapping[str, pd.DataFrame], title: str, path: Path) -> Path:
    """The adaptive consequents beta-hat_1j and beta-hat_2j of AFSMC against time, one row
    per scenario."""
    names = list(scen_runs)
    fig, axes = subplots(len(names), 2, figsize=(10, 2.3 * len(names) + 0.8),
                             sharex=True, squeeze=False)
    for row, name in zip(axes, names, strict=True):
        df = scen_runs[name]
        for i, ax in enumerate(row, start=1):
            for j in range(1, 8):
                ax.plot(df["t"], df[f"beta{i}_{j}"], color=_RULE_COLOURS[j - 1], lw=1.1,
                        label=_RULES[j - 1])
            ax.set_ylabel(f"β̂_{i}j [{'m/s' if i == 1 else 'rad/s'}]")
            ax.set_title(name, fontsize=9)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.045, 1, 1))
    fig.legend(handles, labels, loc="lower center", ncol=7, fontsize=8, title="rule j",
               title_fontsize=8, frameon=False)
    return save(fig, path)


def membership(mf: np.ndarray, path: Path) -> Path:
    """The triangular input membership functions of Table 4.1 (Fig 4.3).

    Parameters
    ----------
    mf : ndarray, shape (2, 7, 3) — (a, b, c) of each rule for sigma*_1 and sigma*_2
    """
    fig, axes = subplots(1, 2, figsize=(10, 3.4))
    for i, ax in enumerate(axes):
        finite = mf[i][np.isfinite(mf[i])]
        span = finite.max() - finite.min()
        x = np.linspace(finite.min() - 0.2 * span, finite.max() + 0.2 * span, 801)
        for j in range(7):
            a, b, c = mf[i, j]
            ax.plot(x, [triangle(v, a, b, c) for v in x], color=_RULE_COLOURS[j], lw=1.5)
            ax.text(b, 1.04, _RULES[j], ha="center", fontsize=8)
        ax.set_ylim(-0.02, 1.14)
        # sigma*_2 mixes y_e [m] and theta_e [rad] through the gains
        ax.set_xlabel("σ*_1 = −λ1² x_e [m]" if i == 0 else "σ*_2 [m, rad mixed]")
        ax.set_ylabel("membership μ [-]")
        ax.grid(alpha=0.3)
        ax.set_title(f"input of f̂_{i + 1} (Table 4.1)", fontsize=9)
    fig.tight_layout()
    return save(fig, path)
