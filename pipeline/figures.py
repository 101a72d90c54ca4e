"""Figures of the report (matplotlib, Agg backend): one function per figure, each taking plain
DataFrames or arrays and writing one PNG. No simulation and no file reading happens here.

A time-series frame has the columns of ``twmr_core.SimResult.to_pandas()`` (t [s], x [m], ...).
A *set* of runs is a dict ``{label: frame}``; each label keeps one colour across every figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from twmr_core.controllers import triangle  # noqa: E402

DPI = 110
REF_STYLE = {"color": "black", "ls": "--", "lw": 1.2, "label": "reference"}
_PALETTE = ("tab:orange", "tab:blue", "tab:green", "tab:red", "tab:purple", "tab:brown")
_RULES = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
# negative rules blue, ZE dark grey (a diverging map's pale middle would vanish), positive red
_RULE_COLOURS = ("#313695", "#4575b4", "#74add1", "#4d4d4d", "#f46d43", "#d73027", "#a50026")


def colours(labels: Sequence[str]) -> dict:
    """A fixed colour per label, in order."""
    return {lab: _PALETTE[i % len(_PALETTE)] for i, lab in enumerate(labels)}


def _save(fig, path: Path) -> Path:
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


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
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.4 * nrow), squeeze=False)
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
    return _save(fig, path)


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
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.4))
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
    return _save(fig, path)


def velocities_torques(runs: Mapping[str, pd.DataFrame], title: str, path: Path,
                       tau_max: float) -> Path:
    """v and omega with their commands, and both wheel torques with the ±tau_max band.

    The torque axes are symmetric-log with the linear part at ±tau_max, so that both the
    transient (often thousands of N m) and the band stay readable. The speed axes span the
    0.5-99.5 % range of the measured speeds (short spikes of the transient run off the axes).
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.8), sharex=True)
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
    return _save(fig, path)


def betas(scen_runs: Mapping[str, pd.DataFrame], title: str, path: Path) -> Path:
    """The adaptive consequents beta-hat_1j and beta-hat_2j of AFSMC against time, one row
    per scenario."""
    names = list(scen_runs)
    fig, axes = plt.subplots(len(names), 2, figsize=(10, 2.3 * len(names) + 0.8),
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
    return _save(fig, path)


def membership(mf: np.ndarray, path: Path) -> Path:
    """The triangular input membership functions of Table 4.1 (Fig 4.3).

    Parameters
    ----------
    mf : ndarray, shape (2, 7, 3) — (a, b, c) of each rule for sigma*_1 and sigma*_2
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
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
    return _save(fig, path)


def _ceiling(values: np.ndarray, penalty: float) -> float:
    """The y at which fitness values at or above the divergence penalty are drawn: a decade
    above the largest finite, non-penalised value."""
    v = np.asarray(values, dtype=float)
    ok = v[np.isfinite(v) & (v < 0.5 * penalty) & (v > 0)]
    return float(ok.max() * 10.0) if ok.size else 1.0


def _sci(v: float) -> str:
    return f"{v:.1e}".replace("e+", "e")


REF_STYLES = {"thesis gains": {"color": "tab:red", "ls": "--"},
              "textbook gains": {"color": "tab:purple", "ls": "-."}}


def _ref_style(name: str) -> dict:
    return REF_STYLES.get(name, REF_STYLES["thesis gains"])


def _penalty_band(ax, ceil: float, true_values, penalty: float):
    """Mark the capped part of a log fitness axis: values >= penalty / 2 are drawn on a red band
    at ``ceil`` (not to scale). The axis is visibly cut below the band (break marks on both
    spines, a dotted line), the band's tick reads '≥ penalty', and the band's text gives the
    true values."""
    from matplotlib.ticker import FixedLocator, NullFormatter

    tv = np.asarray(true_values, dtype=float)
    tv = tv[np.isfinite(tv) & (tv >= 0.5 * penalty)]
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
                  + [f"≥ {_sci(0.5 * penalty)}"])


def _titles(frame: pd.DataFrame, key: str = "controller") -> dict:
    """{group key: panel/tick title}: the frame's 'title' column when it has one."""
    if "title" in frame:
        return dict(zip(frame[key], frame["title"], strict=True))
    return {k: str(k).upper() for k in frame[key]}


def convergence(gens: pd.DataFrame, path: Path, reference: Mapping[str, float] | None = None,
                ylabel: str = "fitness", penalty: float = 1e12,
                reference_name: Mapping[str, str] | None = None) -> Path:
    """Best fitness per generation, one thin line per seed and the median over seeds in bold,
    one panel per controller, in the frame's order. Values at the divergence penalty are drawn
    on a red band a decade above the finite ones (a visibly cut axis), so that they do not
    squash the scale.

    Parameters
    ----------
    gens : DataFrame with columns controller (the group key), seed, gen, best (the run's
        best-so-far fitness) and optionally title (the panel title, e.g. with the experiment)
    reference : {controller: fitness of reference gains}, drawn as a horizontal line
        (inf or >= penalty: those gains diverge)
    penalty : the fitness of a diverged scenario
    reference_name : {controller: what the reference gains are}, default 'thesis gains'
    """
    from matplotlib.ticker import MaxNLocator

    reference = reference or {}
    names = reference_name or {}
    ctrls = list(dict.fromkeys(gens["controller"]))
    titles = _titles(gens)
    ncol = min(len(ctrls), 3)
    nrow = int(np.ceil(len(ctrls) / ncol))
    refs = [v for c, v in reference.items() if c in ctrls]
    allv = np.concatenate([gens["best"].to_numpy(float), np.asarray(refs, dtype=float)])
    ceil = _ceiling(allv, penalty)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.0 * nrow), squeeze=False,
                             sharey=True)
    for ax in axes.flat[len(ctrls):]:
        ax.set_visible(False)
    any_pen = False
    for ax, ctrl in zip(axes.flat, ctrls, strict=False):
        sub = gens[gens["controller"] == ctrl].copy()
        pen = sub["best"] >= 0.5 * penalty
        any_pen |= bool(pen.any())
        sub.loc[pen, "best"] = ceil
        for seed, g in sub.groupby("seed"):
            ax.plot(g["gen"], g["best"], lw=0.9, alpha=0.7, marker=".", ms=3,
                    label=f"seed {seed}")
        med = gens[gens["controller"] == ctrl].groupby("gen")["best"].median()
        med = med.where(med < 0.5 * penalty, ceil)
        ax.plot(med.index, med.to_numpy(), color="black", lw=2.2, label="median")
        if ctrl in reference:
            r, name = reference[ctrl], names.get(ctrl, "thesis gains")
            if np.isfinite(r) and r < 0.5 * penalty:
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
            own = gens.loc[gens["controller"] == ctrl, "best"].to_numpy(float)
            _penalty_band(ax, ceil, np.append(own, reference.get(ctrl, np.nan)), penalty)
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
    return _save(fig, path)


def fitness_box(best: pd.DataFrame, path: Path, reference: Mapping[str, float] | None = None,
                ylabel: str = "fitness", penalty: float = 1e12,
                reference_name: Mapping[str, str] | None = None) -> Path:
    """Box plot of the best fitness per controller over seeds, each seed as a dot; a seed whose
    best still diverges is drawn on the red penalty band (see :func:`convergence`).

    Parameters
    ----------
    best : DataFrame with columns controller (the group key), best_fitness and optionally
        title (the tick label)
    reference, penalty, reference_name : as in :func:`convergence`
    """
    names = reference_name or {}
    ctrls = list(dict.fromkeys(best["controller"]))
    titles = _titles(best)
    refs = {c: v for c, v in (reference or {}).items() if c in ctrls}
    allv = np.concatenate([best["best_fitness"].to_numpy(float),
                           np.asarray(list(refs.values()), dtype=float)])
    ceil = _ceiling(allv, penalty)
    data = []
    for c in ctrls:
        d = best.loc[best["controller"] == c, "best_fitness"].to_numpy(dtype=float)
        data.append(np.where(d >= 0.5 * penalty, ceil, d))
    fig, ax = plt.subplots(figsize=(1.9 * len(ctrls) + 3.0, 4.4))
    ax.boxplot(data, whis=(0, 100), widths=0.5)
    ax.set_xticks(range(1, len(ctrls) + 1), [titles[c] for c in ctrls], fontsize=8)
    rng = np.random.default_rng(0)  # jitter only
    for i, d in enumerate(data, start=1):
        ax.plot(i + rng.uniform(-0.08, 0.08, d.size), d, "o", color="tab:blue", ms=4, alpha=0.7)
    labelled = set()
    for i, c in enumerate(ctrls, start=1):
        if c not in refs:
            continue
        r, name = refs[c], names.get(c, "thesis gains")
        st = _ref_style(name)
        y = r if np.isfinite(r) and r < 0.5 * penalty else ceil
        ax.plot([i - 0.3, i + 0.3], [y] * 2, lw=1.3,
                label=name if name not in labelled else None, **st)
        labelled.add(name)
        if y == ceil:
            ax.annotate(f"{name}: {_sci(r)}", (i, ceil * 1.15), ha="center", va="bottom",
                        fontsize=7, color=st["color"])
    pos = allv[allv > 0]
    diverged = bool(np.any(allv >= 0.5 * penalty))
    if pos.size and (ceil / pos.min() > 20 or diverged):
        ax.set_yscale("log")
    if diverged:
        _penalty_band(ax, ceil, allv, penalty)
    ax.set_ylabel(f"best {ylabel}")
    ax.set_title("Best fitness per controller over seeds (whiskers: min-max)", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    if labelled:
        ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return _save(fig, path)
