"""The robustness section of the report, from the robustness.parquet of ``twmr robustness``.

:func:`section_robustness` reads every ``<results>/<experiment>/robustness.parquet`` (or
``<results>/robustness.parquet`` itself), writes its figures to ``<out>/figures/`` and its tables
to ``<out>/tables/``, and returns a :class:`pipeline.report.markdown.Part`: the Markdown
(level-3 headings and below; the caller writes the section heading) and the figures it drew.
Its figures are drawn by :mod:`pipeline.report.figures.robustness`; nothing is simulated here.

Each thesis claim gets one plain sentence with the numbers behind it, for the ideal actuator (the
thesis's setting) and for the saturated one (|tau| <= tau_max), judged by fixed criteria stated
in the text (:func:`criteria`), computed on each controller's run that ``twmr robustness``
marked ``is_best``: the run the tune's final pick chose (``[final_pick]``, read from
final_pick.parquet) -- the page calls it the *chosen* run, so that it is not confused with the
*best* run of the other sections (lowest tuning fitness) -- else the best run by Deb's rules on
the nominal fitness (:func:`choice_text` says which, per experiment):

- robust to uncertainty: AFSMC succeeds on at least 90 % of the perturbed robots, no disturbance;
- robust to disturbances: with the disturbance, AFSMC succeeds on at least 90 % and on no more
  than 5 points fewer than without it (the same robots);
- better than SMC: on the same (robot, scenario) pairs AFSMC has the lower RMS e_pos more than
  half of the time (a diverged run always loses) and a success rate no lower than SMC's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core import RobotParams

from ...config import experiment_from_dict
from ...robustness import (
    OUT_FILE,
    SUCCESS_TOL,
    load_picks,
    stale_reason,
    summarize,
    without_noise,
)
from ...study import final_pick
from ...tables import scenario_label
from ..figures.robustness import CONDITION_LABELS, boxes, success_bars
from ..markdown import Part, md_table, pct, short, with_scenario_labels
from ..results import table_metadata

TITLE = "Robustness"       # the section's heading (after its number)
SUPPORT_SUCCESS = 0.90     # success rate that counts as robust [-]
SUPPORT_DROP = 0.05        # largest drop of the success rate a disturbance may cause [-]


def criteria(word: str = "best") -> str:
    """The fixed criteria of the claims, in words, for the AFSMC run called ``word`` run
    ('best' or 'chosen', as :func:`choice_text` names it)."""
    return (f"A claim is *supported* when the {word} AFSMC run succeeds (final e_pos below the "
            f"success tolerance, no divergence) on at least {SUPPORT_SUCCESS:.0%} of the "
            f"perturbed runs (robust to uncertainty); when, with the disturbance, it also "
            f"succeeds on at least {SUPPORT_SUCCESS:.0%} and on no more than "
            f"{SUPPORT_DROP * 100:.0f} points fewer than without it (robust to disturbances); "
            f"and when, on the same (robot, scenario) pairs, its RMS e_pos is lower than SMC's "
            f"in more than half of the pairs and its success rate is not lower (better than "
            f"SMC).")


def choice_text(folder: Path, cfg: dict, best: pd.DataFrame) -> tuple[str, str]:
    """Which rule chose each controller's ``is_best`` run, in words.

    Parameters
    ----------
    folder : the experiment's results folder (its final_pick.parquet, if any)
    cfg : the experiment's config (the robustness table's metadata)
    best : the robustness rows of the ``is_best`` runs

    Returns
    -------
    (word, sentence) — 'chosen' when the final pick chose some controller's run, else
    'best'; and a sentence naming the rule and the runs, per rule
    """
    picks = load_picks(folder)
    exp = experiment_from_dict(cfg, str(folder / OUT_FILE)) if picks is not None else None
    runs = best.drop_duplicates("controller")
    by_pick = [final_pick.chosen_run(exp, picks, [r]) is not None for r in runs.run_id]
    listed = runs.run_id.tolist()
    picked = [t for t, b in zip(listed, by_pick, strict=True) if b]
    deb = [t for t, b in zip(listed, by_pick, strict=True) if not b]
    parts = []
    if picked:
        sel = exp.final_pick
        parts.append(
            f"each controller's *chosen* run ({', '.join(picked)}): the tune's final pick "
            f"re-simulated each run's {sel.candidates} best candidates on {sel.draws} held-out "
            f"perturbed plants and kept the qualifying one (success on at least "
            f"{pct(sel.min_success)} of them) with the lowest objective, else the most "
            f"successful, and each controller's run by the same rule, so this is not "
            f"necessarily the run of lowest tuning fitness that the other sections call the "
            f"best run")
    if deb:
        parts.append(f"{'for the others' if picked else 'each controller'}'s best run "
                     f"({', '.join(deb)}): the lowest nominal fitness (a feasible run first, "
                     f"by Deb's rules, when the experiment has constraints)")
    return ("chosen" if picked else "best"), "The figures and the table use " + "; ".join(parts)


def find_tables(results_dir: str | Path) -> list[Path]:
    """The robustness tables under ``results_dir`` (itself or its experiment folders)."""
    results_dir = Path(results_dir)
    if (results_dir / OUT_FILE).is_file():
        return [results_dir / OUT_FILE]
    # the thesis's own experiment first, the others by name
    return sorted(results_dir.glob(f"*/{OUT_FILE}"), key=lambda p: (p.parent.name != "thesis",
                                                                       p.parent.name))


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
        parts.append(f"{act[sat]} **{verdict}** (AFSMC succeeds on {pct(r)} of {n} perturbed "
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
                     f"{pct(r1)} with the disturbance against {pct(r0)} without; median "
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
                         f"the lower RMS e_pos on {pct(w)} of {n} paired runs; success "
                         f"{pct(ra)} against SMC's {pct(rs)})")
        out.append("*Better than SMC*: " + "; ".join(parts) + ".")
    if "kanayama" in ctrls:
        w, n = _paired_wins(best, "afsmc", "kanayama", True, False)
        w0, _ = _paired_wins(best, "afsmc", "kanayama", False, False)
        out.append(f"For reference, against the classic Kanayama law AFSMC has the lower RMS "
                   f"e_pos on {pct(w0)} of the paired runs with the ideal actuator and on "
                   f"{pct(w)} with saturation.")
    return out


# --------------------------------------------------------------------------------------------
# The section
# --------------------------------------------------------------------------------------------


def experiment_section(path: Path, out_dir: Path) -> Part:
    """Markdown, figures and tables for one robustness table (its four ideal/saturated x
    quiet/disturbed conditions; the sensor-noise condition is the deploy section's)."""
    tab = without_noise(pd.read_parquet(path))
    meta = table_metadata(path)
    cfg = meta.get("config") or {}
    rob = meta.get("robustness") or {}
    name = cfg.get("name") or path.parent.name
    default = RobotParams()
    tau_max = float(rob.get("saturation_condition", {}).get(
        "tau_max", (cfg.get("robot", {}).get("plant") or {}).get("tau_max", default.tau_max)))
    tol = rob.get("success_tol", SUCCESS_TOL)
    nom = cfg.get("robot", {}).get("nominal") or {}
    r_nom, l_nom = float(nom.get("r", default.r)), float(nom.get("L", default.L))
    plant = cfg.get("robot", {}).get("plant") or {}
    # the experiment's name may equal a condition label ("saturated"): say what it tuned with
    tuned = (f"tuned with |τ| ≤ {float(plant.get('tau_max', tau_max)):g} N m"
             if plant.get("saturation") else "tuned with ideal actuators")
    exp_title = f"experiment: {name} ({tuned})"
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    best = tab[tab.is_best]
    word, choice = choice_text(path.parent, cfg, best)
    summ = summarize(tab, best_only=True)
    all_rates = summarize(tab, best_only=False)[["controller", "saturation", "disturbed",
                                                 "success_rate"]]
    summ = summ.merge(all_rates.rename(columns={"success_rate": "success_rate_all_runs"}),
                      on=["controller", "saturation", "disturbed"])
    stem = f"robustness_{name}"
    per_scen = (best.groupby(["controller", "saturation", "disturbed", "scenario"], sort=False)
                .agg(success_rate=("success", "mean"), median_rms_e_pos=("rms_e_pos", "median"),
                     median_max_abs_tau=("max_abs_tau", "median")).reset_index())
    titles = {sc["name"]: scenario_label(sc["trajectory"], sc["q0"])
              for sc in cfg.get("scenarios") or [] if "name" in sc}
    tables = {f"{stem}_summary": summ,
              f"{stem}_scenarios": with_scenario_labels(per_scen, titles)}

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
             f"{n_runs} tuned runs were evaluated. {choice}. Success: final e_pos < "
             f"{tol:g} m and no divergence. max |τ| is the *commanded* wheel torque.\n"]
    md = summ.copy()
    md["condition"] = [CONDITION_LABELS[(s, d)]
                       for s, d in zip(md.saturation, md.disturbed, strict=True)]
    md = md[["controller", "condition", "n", "success_rate", "success_rate_all_runs",
             "diverged_rate", "median_rms_e_pos", "p90_rms_e_pos", "median_max_abs_tau",
             "median_sat_share"]]
    md = md.assign(**{c: md[c].map(pct) for c in ("success_rate", "success_rate_all_runs",
                                                   "diverged_rate", "median_sat_share")},
                   **{c: md[c].map(short) for c in ("median_rms_e_pos", "p90_rms_e_pos",
                                                    "median_max_abs_tau")})
    md.columns = ["controller", "condition", "samples", "success", "success (all runs)",
                  "diverged", "median RMS e_pos [m]", "p90 RMS e_pos [m]",
                  "median max |τ| [N m]", "median share at the limit"]
    lines.append(md_table(md))
    lines.append(f"CSV: [tables/{stem}_summary.csv](tables/{stem}_summary.csv), per scenario: "
                 f"[tables/{stem}_scenarios.csv](tables/{stem}_scenarios.csv)\n")

    figs = [
        (boxes(best, "rms_e_pos", "RMS e_pos [m]",
                f"{exp_title}: RMS position error over {n_draws} perturbed robots x scenarios",
                fig_dir / f"{stem}_rms_e_pos.png", titles=titles),
         f"RMS e_pos over the draws, per scenario and controller ({word} run), for the four "
         "conditions"),
        (boxes(best, "max_abs_tau", "max |τ| commanded [N m]",
                f"{exp_title}: peak commanded wheel torque over the draws",
                fig_dir / f"{stem}_max_tau.png", hline=tau_max,
                hlabel=f"τ_max = {tau_max:g} N m", ymax=1e9, titles=titles),
         "Peak commanded wheel torque over the draws (dashed: the actuator limit; "
         "'k ↑': k runs above the top of the axis, 10^9 N m)"),
        (success_bars(summ, f"{exp_title}\nsuccess rate per evaluation condition (final "
                             f"e_pos < {tol:g} m, no divergence)",
                       fig_dir / f"{stem}_success.png"),
         "Success rate per controller and condition"),
    ]
    for p, cap in figs:
        rel = p.relative_to(out_dir).as_posix()
        lines.append(f"![{cap}]({rel})\n\n*{cap}*\n")
    lines.append("**The thesis's claims against these measurements.** " + criteria(word) + "\n")
    lines.extend(f"- {s}" for s in claims(best, tau_max))
    return Part("\n".join(lines) + "\n", tuple(p for p, _ in figs), tables)


def section_robustness(results_dir: str | Path, out_dir: str | Path) -> Part:
    """The robustness section: one subsection per experiment with a robustness.parquet.

    Parameters
    ----------
    results_dir : path — a results root (``results/``) or one experiment's folder
    out_dir : path — the report's staging folder; the figures are drawn under ``figures/``

    Returns
    -------
    Part — the Markdown (headings of level 3 and below; a short note if there is no table)
    the figures drawn, and the tables (``robustness_<experiment>_summary`` and
    ``_scenarios``) for the build to write
    """
    out_dir = Path(out_dir)
    paths = find_tables(results_dir)
    if not paths:
        return Part("No robustness results: run `twmr robustness --results "
                    "results/<experiment>` to add this section.\n")
    parts = []
    for p in paths:
        reason = stale_reason(p)
        if reason is None:
            parts.append(experiment_section(p, out_dir))
        else:  # another tune's robustness shown as this one's would be a silent error
            parts.append(Part(f"### Experiment `{p.parent.name}` (out of date)\n\n`{p}` is out "
                              f"of date: {reason}. It is left out; run `twmr robustness "
                              f"--results {p.parent}` again to add it.\n"))
    return Part("\n".join(p.text for p in parts), tuple(f for p in parts for f in p.figures),
                {k: v for p in parts for k, v in p.tables.items()})
