"""The robustness section of the report, from the robustness.parquet of ``twmr robustness``.

:func:`robustness_section` reads every ``<results>/<experiment>/robustness.parquet`` (or
``<results>/robustness.parquet`` itself), writes its figures to ``<out>/figures/`` and its tables
to ``<out>/tables/``, and returns the Markdown (level-3 headings and below; the caller writes the
section heading). Figures use matplotlib's Agg backend; nothing is simulated here.

Each thesis claim gets one plain sentence with the numbers behind it, for the ideal actuator (the
thesis's setting) and for the saturated one (|tau| <= tau_max), judged by fixed criteria stated
in the text (:data:`CRITERIA`), computed on each controller's best run:

- robust to uncertainty: AFSMC succeeds on at least 90 % of the perturbed robots, no disturbance;
- robust to disturbances: with the disturbance, AFSMC succeeds on at least 90 % and on no more
  than 5 points fewer than without it (the same robots);
- better than SMC: on the same (robot, scenario) pairs AFSMC has the lower RMS e_pos more than
  half of the time (a diverged run always loses) and a success rate no lower than SMC's.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from .robustness import OUT_FILE, summarize  # noqa: E402
from .storage import read_meta  # noqa: E402

DPI = 110
MIN_BOX = 5                # fewer surviving runs than this are drawn as points, not a box
SUPPORT_SUCCESS = 0.90     # success rate that counts as robust [-]
SUPPORT_DROP = 0.05        # largest drop of the success rate a disturbance may cause [-]
CRITERIA = (
    f"A claim is *supported* when the best AFSMC run succeeds (final e_pos below the success "
    f"tolerance, no divergence) on at least {SUPPORT_SUCCESS:.0%} of the perturbed runs "
    f"(robust to uncertainty); when, with the disturbance, it also succeeds on at least "
    f"{SUPPORT_SUCCESS:.0%} and on no more than {SUPPORT_DROP * 100:.0f} points fewer than "
    f"without it (robust to disturbances); and when, on the same (robot, scenario) pairs, its "
    f"RMS e_pos is lower than SMC's in more than half of the pairs and its success rate is not "
    f"lower (better than SMC)."
)
_COND = {(False, False): "ideal actuator", (True, False): "saturated",
         (False, True): "ideal + disturbance", (True, True): "saturated + disturbance"}
_COND_COLOURS = {(False, False): "tab:blue", (True, False): "tab:red",
                 (False, True): "tab:cyan", (True, True): "tab:orange"}


def find_tables(results_dir: str | Path) -> list[Path]:
    """The robustness tables under ``results_dir`` (itself or its experiment folders)."""
    results_dir = Path(results_dir)
    if (results_dir / OUT_FILE).is_file():
        return [results_dir / OUT_FILE]
    # the thesis's own experiment first, the others by name
    return sorted(results_dir.glob(f"*/{OUT_FILE}"), key=lambda p: (p.parent.name != "thesis",
                                                                       p.parent.name))


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def _boxes(best: pd.DataFrame, column: str, ylabel: str, title: str, path: Path,
           hline: float | None = None, hlabel: str = "", ymax: float | None = None) -> Path:
    """One panel per scenario (pooling them would mix errors of very different size); per
    controller a box per condition. Diverged runs are left out of the boxes and counted at the
    bottom of the panel; a condition where every run diverged gets no box but a hatched column
    marked "all diverged", one with fewer than :data:`MIN_BOX` survivors shows them as points;
    with ``ymax``, values above it are counted at the top."""
    ctrls = list(dict.fromkeys(best.controller))
    scen = list(dict.fromkeys(best.sort_values("scenario_index").scenario))
    conds = ((False, False), (False, True), (True, False), (True, True))
    ncol = 2 if len(scen) > 1 else 1
    nrow = int(np.ceil(len(scen) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 3.6 * nrow), squeeze=False,
                             sharey=True)
    for ax, name in zip(axes.flat, scen, strict=False):
        pos, data, cols, notes, above, all_div = [], [], [], [], [], []
        for i, c in enumerate(ctrls):
            for j, (sat, dist_on) in enumerate(conds):
                sel = best[(best.controller == c) & (best.saturation == sat)
                           & (best.disturbed == dist_on) & (best.scenario == name)]
                ok = sel[~sel.diverged][column].to_numpy(float)
                ok = ok[np.isfinite(ok) & (ok > 0)]
                x = 5 * i + j
                n_div = int(sel.diverged.sum())
                if len(sel) and n_div == len(sel):
                    # nothing but diverged runs: no box (a diverged run's metrics stop at the
                    # divergence), a hatched column and the count instead
                    ax.axvspan(x - 0.4, x + 0.4, fc="none", ec="darkred", hatch="///", lw=0,
                               alpha=0.5)
                    all_div.append((x, n_div))
                    continue
                if 0 < ok.size < MIN_BOX:
                    # too few survivors for a box: the values themselves
                    ax.plot([x] * ok.size, ok, "D", color=_COND_COLOURS[(sat, dist_on)],
                            mec="black", ms=4)
                    ok = ok[:0]
                if ok.size:
                    pos.append(x)
                    data.append(ok)
                    cols.append(_COND_COLOURS[(sat, dist_on)])
                if n_div:
                    notes.append((x, n_div))
                if ymax is not None and (ok > ymax).any():
                    above.append((x, int((ok > ymax).sum())))
        if not data:  # keep the box plot's calls below valid
            data, pos, cols = [np.array([np.nan])], [0], ["none"]
        bp = ax.boxplot(data, positions=pos, widths=0.8, patch_artist=True, showfliers=True,
                        flierprops={"ms": 2.5, "alpha": 0.5})
        for patch, col in zip(bp["boxes"], cols, strict=True):
            patch.set_facecolor(col)
            patch.set_alpha(0.6)
        for med in bp["medians"]:
            med.set_color("black")
        if hline is not None:
            ax.axhline(hline, color="black", ls="--", lw=1.0)
        ax.set_yscale("log")
        if ymax is not None:
            ax.set_ylim(top=ymax)
            for x, k in above:
                ax.annotate(f"{k} ↑", (x, 1), xycoords=("data", "axes fraction"),
                            xytext=(0, -9), textcoords="offset points", ha="center",
                            fontsize=6.5, color="black")
        ax.set_xticks([5 * i + 1.5 for i in range(len(ctrls))])
        ax.set_xlim(-1, 5 * len(ctrls) - 1)
        ax.set_xticklabels(ctrls)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
        for x, k in notes:
            ax.annotate(f"{k}\ndiv.", (x, 0), xycoords=("data", "axes fraction"),
                        xytext=(0, 3), textcoords="offset points", ha="center", fontsize=6.5,
                        color="darkred")
        for x, k in all_div:
            ax.annotate(f"all {k}\ndiverged", (x, 0.5), xycoords=("data", "axes fraction"),
                        ha="center", va="center", fontsize=6.5, color="darkred", rotation=90,
                        bbox={"fc": "white", "ec": "none", "alpha": 0.8, "pad": 1})
    for ax in axes.flat[len(scen):]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel(ylabel)
    handles = [plt.Rectangle((0, 0), 1, 1, fc=_COND_COLOURS[k], alpha=0.6) for k in conds]
    labels = [_COND[k] for k in conds]
    if hline is not None:
        handles.append(plt.Line2D([0], [0], color="black", ls="--"))
        labels.append(hlabel)
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=len(labels),
               frameon=False, title="evaluation condition", title_fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _success_bars(summ: pd.DataFrame, title: str, path: Path) -> Path:
    ctrls = list(dict.fromkeys(summ.controller))
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.2
    for j, key in enumerate(((False, False), (False, True), (True, False), (True, True))):
        vals = []
        for c in ctrls:
            r = summ[(summ.controller == c) & (summ.saturation == key[0])
                     & (summ.disturbed == key[1])]
            vals.append(100 * float(r.success_rate.iloc[0]) if len(r) else np.nan)
        x = np.arange(len(ctrls)) + (j - 1.5) * width
        bars = ax.bar(x, vals, width, color=_COND_COLOURS[key], alpha=0.75, label=_COND[key])
        for b, v in zip(bars, vals, strict=True):
            if np.isfinite(v):
                ax.text(b.get_x() + b.get_width() / 2, v + 1, f"{v:.0f}", ha="center",
                        fontsize=7)
    ax.set_xticks(np.arange(len(ctrls)))
    ax.set_xticklabels(ctrls)
    ax.set_ylim(0, 125)
    ax.set_ylabel("success rate [%]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8, ncol=4, loc="upper center", title="evaluation condition",
              title_fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------
# Claims
# --------------------------------------------------------------------------------------------


def _rate(best, c, sat, dist_on):
    sel = best[(best.controller == c) & (best.saturation == sat) & (best.disturbed == dist_on)]
    return (float(sel.success.mean()) if len(sel) else np.nan), len(sel)


def _paired_wins(best, a, b, sat, dist_on) -> tuple[float, int]:
    """Fraction of (draw, scenario) pairs where controller a has the lower RMS e_pos than b
    (a diverged run counts as infinite error; a tie counts half)."""
    key = ["draw", "scenario_index"]

    def err(c):
        sel = best[(best.controller == c) & (best.saturation == sat) & (best.disturbed == dist_on)]
        e = sel.rms_e_pos.where(~sel.diverged & np.isfinite(sel.rms_e_pos), np.inf)
        return pd.Series(e.to_numpy(), index=pd.MultiIndex.from_frame(sel[key]))

    ea, eb = err(a), err(b)
    ea, eb = ea.align(eb, join="inner")
    if ea.empty:
        return np.nan, 0
    wins = (ea < eb).sum() + 0.5 * ((ea == eb).sum())
    return float(wins / len(ea)), len(ea)


def _pct(x: float) -> str:
    """A rate as a percentage; never rounds a failure away (0.9988 is 99.9 %, not 100 %)."""
    if not np.isfinite(x):
        return "n/a"
    if 0 < x < 1:
        return f"{100 * x:.1f} %" if 0.001 <= x <= 0.999 else f"{100 * x:.2f} %"
    return f"{100 * x:.0f} %"


def claims(best: pd.DataFrame, tau_max: float) -> list[str]:
    """One sentence per thesis claim (see the module docstring for the criteria)."""
    ctrls = set(best.controller)
    if "afsmc" not in ctrls:
        return ["The thesis's claims are about AFSMC, which this experiment did not tune."]
    act = {False: "with the ideal actuator", True: f"with |τ| ≤ {tau_max:g} N m"}
    out = []

    parts = []
    for sat in (False, True):
        r, n = _rate(best, "afsmc", sat, False)
        verdict = "supported" if r >= SUPPORT_SUCCESS else "not supported"
        parts.append(f"{act[sat]} **{verdict}** (AFSMC succeeds on {_pct(r)} of {n} perturbed "
                     f"runs)")
    out.append("*Robust to uncertainty*: " + "; ".join(parts) + ".")

    parts = []
    for sat in (False, True):
        r0, _ = _rate(best, "afsmc", sat, False)
        r1, n = _rate(best, "afsmc", sat, True)
        ok = r1 >= SUPPORT_SUCCESS and r0 - r1 <= SUPPORT_DROP
        key = ["draw", "scenario_index"]
        s0 = best[(best.controller == "afsmc") & (best.saturation == sat) & ~best.disturbed]
        s1 = best[(best.controller == "afsmc") & (best.saturation == sat) & best.disturbed]
        m = s0.merge(s1, on=key, suffixes=("_0", "_1"))
        ratio = float(np.median(m.rms_e_pos_1 / m.rms_e_pos_0)) if len(m) else np.nan
        why = (" — it already misses the bar without the disturbance"
               if not ok and r0 < SUPPORT_SUCCESS else "")
        parts.append(f"{act[sat]} **{'supported' if ok else 'not supported'}**{why} (success "
                     f"{_pct(r1)} with the disturbance against {_pct(r0)} without; median "
                     f"change of RMS e_pos on the same robots {100 * (ratio - 1):+.1f} %)")
    out.append("*Robust to disturbances*: " + "; ".join(parts) + ".")

    if "smc" not in ctrls:
        out.append("*Better than SMC*: cannot be tested here (SMC was not tuned in this "
                   "experiment).")
    else:
        parts = []
        for sat in (False, True):
            w, n = _paired_wins(best, "afsmc", "smc", sat, False)
            ra, _ = _rate(best, "afsmc", sat, False)
            rs, _ = _rate(best, "smc", sat, False)
            ok = w > 0.5 and ra >= rs
            parts.append(f"{act[sat]} **{'supported' if ok else 'not supported'}** (AFSMC has "
                         f"the lower RMS e_pos on {_pct(w)} of {n} paired runs; success "
                         f"{_pct(ra)} against SMC's {_pct(rs)})")
        out.append("*Better than SMC*: " + "; ".join(parts) + ".")
    if "kanayama" in ctrls:
        w, n = _paired_wins(best, "afsmc", "kanayama", True, False)
        w0, _ = _paired_wins(best, "afsmc", "kanayama", False, False)
        out.append(f"For reference, against the classic Kanayama law AFSMC has the lower RMS "
                   f"e_pos on {_pct(w0)} of the paired runs with the ideal actuator and on "
                   f"{_pct(w)} with saturation.")
    return out


# --------------------------------------------------------------------------------------------
# The section
# --------------------------------------------------------------------------------------------


def _md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(str(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def _g(x: float) -> str:
    if not np.isfinite(x):
        return "—"
    return f"{x:.3g}" if abs(x) < 1e5 else f"{x:.2e}"


def experiment_section(path: Path, out_dir: Path) -> str:
    """Markdown, figures and CSVs for one robustness table."""
    tab = pd.read_parquet(path)
    meta = read_meta(path)
    cfg = meta.get("config") or {}
    rob = meta.get("robustness") or {}
    name = cfg.get("name") or path.parent.name
    tau_max = float(rob.get("saturation_condition", {}).get(
        "tau_max", (cfg.get("robot", {}).get("plant") or {}).get("tau_max", 20.45)))
    tol = rob.get("success_tol", 0.05)
    nom = cfg.get("robot", {}).get("nominal") or {}
    r_nom, l_nom = float(nom.get("r", 0.135)), float(nom.get("L", 0.33))
    plant = cfg.get("robot", {}).get("plant") or {}
    # the experiment's name may equal a condition label ("saturated"): say what it tuned with
    tuned = (f"tuned with |τ| ≤ {float(plant.get('tau_max', tau_max)):g} N m"
             if plant.get("saturation") else "tuned with ideal actuators")
    exp_title = f"experiment: {name} ({tuned})"
    fig_dir, tab_dir = out_dir / "figures", out_dir / "tables"
    fig_dir.mkdir(parents=True, exist_ok=True)
    tab_dir.mkdir(parents=True, exist_ok=True)
    best = tab[tab.is_best]
    summ = summarize(tab, best_only=True)
    all_rates = summarize(tab, best_only=False)[["controller", "saturation", "disturbed",
                                                 "success_rate"]]
    summ = summ.merge(all_rates.rename(columns={"success_rate": "success_rate_all_runs"}),
                      on=["controller", "saturation", "disturbed"])
    stem = f"robustness_{name}"
    summ.to_csv(tab_dir / f"{stem}_summary.csv", index=False)
    per_scen = (best.groupby(["controller", "saturation", "disturbed", "scenario"], sort=False)
                .agg(success_rate=("success", "mean"), median_rms_e_pos=("rms_e_pos", "median"),
                     median_max_abs_tau=("max_abs_tau", "median")).reset_index())
    per_scen.to_csv(tab_dir / f"{stem}_scenarios.csv", index=False)

    unc = cfg.get("uncertainty", {})
    dist = rob.get("disturbed_condition", {}).get("disturbance", {})
    noise = rob.get("disturbed_condition", {}).get("noise", {}).get("std", [0] * 5)
    n_draws = rob.get("draws", int(tab.draw.max()) + 1)
    n_runs = tab.run_id.nunique()
    keys = {"step": ("amplitude", "t0"), "sinusoid": ("amplitude", "freq", "phase"),
            "random": ("std", "cutoff")}.get(dist.get("kind"), ())
    units = {"amplitude": " (N, N m)", "std": " (N, N m)", "t0": " s", "freq": " Hz",
             "phase": " rad", "cutoff": " Hz"}
    dist_txt = ", ".join([f"kind = {dist.get('kind', 'none')}"]
                         + [f"{k} = {dist[k]}{units[k]}" for k in keys if k in dist])
    lines = [f"### Experiment `{name}` ({tuned})\n",
             f"{n_draws} perturbed robots (seed {rob.get('seed', '?')}) from `[uncertainty]`: "
             f"m × {unc.get('m')}, I × {unc.get('I')}, d ∈ {unc.get('d')} m, r × {unc.get('r')}, "
             f"L × {unc.get('L')}, disturbance scale × {unc.get('disturbance')}. Each robot runs "
             f"every scenario under four conditions: ideal actuator or |τ| ≤ {tau_max:g} N m, "
             f"each without or with a disturbance ({dist_txt}"
             f"{'; measurement noise std ' + str(noise) if any(noise) else ''}; for scale, "
             f"the saturated wheels give at most 2 τ_max / r = {2 * tau_max / r_nom:.0f} N and "
             f"2 L τ_max / r = {2 * l_nom * tau_max / r_nom:.0f} N m). "
             f"{n_runs} tuned runs were evaluated; the figures and the table use each "
             f"controller's best run (lowest nominal fitness). Success: final e_pos < {tol:g} m "
             f"and no divergence. max |τ| is the *commanded* wheel torque.\n"]
    md = summ.copy()
    md["condition"] = [_COND[(s, d)] for s, d in zip(md.saturation, md.disturbed, strict=True)]
    md = md[["controller", "condition", "n", "success_rate", "success_rate_all_runs",
             "diverged_rate", "median_rms_e_pos", "p90_rms_e_pos", "median_max_abs_tau"]]
    md = md.assign(**{c: md[c].map(_pct) for c in ("success_rate", "success_rate_all_runs",
                                                    "diverged_rate")},
                   **{c: md[c].map(_g) for c in ("median_rms_e_pos", "p90_rms_e_pos",
                                                 "median_max_abs_tau")})
    md.columns = ["controller", "condition", "samples", "success", "success (all runs)",
                  "diverged", "median RMS e_pos [m]", "p90 RMS e_pos [m]",
                  "median max \\|τ\\| [N m]"]
    lines.append(_md_table(md))
    lines.append(f"CSV: [tables/{stem}_summary.csv](tables/{stem}_summary.csv), per scenario: "
                 f"[tables/{stem}_scenarios.csv](tables/{stem}_scenarios.csv)\n")

    figs = [
        (_boxes(best, "rms_e_pos", "RMS e_pos [m]",
                f"{exp_title}: RMS position error over {n_draws} perturbed robots x scenarios",
                fig_dir / f"{stem}_rms_e_pos.png"),
         "RMS e_pos over the draws, per scenario and controller (best run), for the four "
         "conditions"),
        (_boxes(best, "max_abs_tau", "max |τ| commanded [N m]",
                f"{exp_title}: peak commanded wheel torque over the draws",
                fig_dir / f"{stem}_max_tau.png", hline=tau_max,
                hlabel=f"τ_max = {tau_max:g} N m", ymax=1e9),
         "Peak commanded wheel torque over the draws (dashed: the actuator limit; "
         "'k ↑': k runs above the top of the axis, 10^9 N m)"),
        (_success_bars(summ, f"{exp_title}\nsuccess rate per evaluation condition (final "
                             f"e_pos < {tol:g} m, no divergence)",
                       fig_dir / f"{stem}_success.png"),
         "Success rate per controller and condition"),
    ]
    for p, cap in figs:
        rel = p.relative_to(out_dir).as_posix()
        lines.append(f"![{cap}]({rel})\n\n*{cap}*\n")
    lines.append("**The thesis's claims against these measurements.** " + CRITERIA + "\n")
    lines.extend(f"- {s}" for s in claims(best, tau_max))
    return "\n".join(lines) + "\n"


def robustness_section(results_dir: str | Path, out_dir: str | Path) -> str:
    """The robustness section: one subsection per experiment with a robustness.parquet.

    Parameters
    ----------
    results_dir : path — a results root (``results/``) or one experiment's folder
    out_dir : path — the report folder; figures go to ``figures/``, CSVs to ``tables/``

    Returns
    -------
    str — Markdown (headings of level 3 and below); a short note if there is no table
    """
    out_dir = Path(out_dir)
    paths = find_tables(results_dir)
    if not paths:
        return ("No robustness results: run `twmr robustness --results results/<experiment>` "
                "to add this section.\n")
    return "\n".join(experiment_section(p, out_dir) for p in paths)
