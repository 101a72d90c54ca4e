"""The "Tuning for the real robot" section, from a constrained / robust tune with
held-out validation (``experiments/real_robot.toml``) and its ``twmr robustness`` table.

:func:`section_real_robot` reads ``<results>/<name>/`` (runs, pareto, validation, metrics and,
if present, robustness.parquet), draws the trade-off figure
(:func:`pipeline.report.figures.real_robot.tradeoff`) and writes the tables and a verdict
computed from them. The trade-off figure needs the final population of each run and the
thesis's gains on the experiment's nominal scenarios (one batch per run): it reads them from
``sims`` (:class:`pipeline.report_data.Simulations`), it simulates nothing itself.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core import THESIS_GAINS
from twmr_core.metrics import METRIC_NAMES
from twmr_core.params import GENE_NAMES

from ...config import experiment_from_dict
from ...robustness import OUT_FILE, SUCCESS_TOL, condition_label, stale_reason, summarize
from ...study import selection
from ...study.objective import fitness_scenarios, nominal_scenarios, violation
from ...tableset import read_tables, table_meta
from ..figures.real_robot import fronts, tradeoff
from ..markdown import Part, Section, fmt, pct

NAME = "real_robot"
TITLE = "Tuning for the real robot"  # the section's heading (after its number)
PARETO_NAME = "real_robot_pareto"  # experiments/real_robot_pareto.toml: NSGA-II (RMS, chattering)
_TAU = METRIC_NAMES.index("max_abs_tau")
_RMS = METRIC_NAMES.index("rms_e_pos")
_DIV = METRIC_NAMES.index("diverged")


def has_results(results: Path, name: str = NAME) -> bool:
    """Whether ``results/<name>`` holds a tune with held-out validation."""
    return (Path(results) / name / "validation.parquet").exists()


def run_violations(runs: pd.DataFrame, evaluations: pd.DataFrame) -> pd.Series:
    """The violation of each run's chosen gains, indexed like ``runs``
    (:func:`pipeline.study.selection.with_run_scores`)."""
    return selection.with_run_scores(runs, evaluations).chosen_violation


def chosen_runs(runs: pd.DataFrame, evaluations: pd.DataFrame, exp=None,
                picks: pd.DataFrame | None = None) -> pd.DataFrame:
    """Each controller's chosen run (:func:`pipeline.study.selection.chosen_flags`: with a
    final_pick table ``picks`` and its experiment ``exp`` the run the final pick chooses on
    its plants; else, or for a controller none of whose runs finished, the best by Deb's rules
    over the runs' chosen gains), with a ``violation`` column."""
    r = selection.with_run_scores(runs, evaluations)
    r = r.assign(violation=r.chosen_violation)
    return r[selection.chosen_flags(exp, r, picks)].reset_index(drop=True)


def _choice_text(exp, picks) -> str:
    """How each controller's run was chosen, in words."""
    if picks is None:
        return "Each controller's chosen run is its Deb-best seed"
    sel = exp.final_pick
    return (f"Each run's gains were picked among its {sel.candidates} best candidates on "
            f"{sel.draws} fresh perturbed plants (final_pick.draw_seed = {sel.draw_seed}, held "
            f"out from the tuning and the robustness draws): the lowest objective among those "
            f"that succeed on at least {pct(sel.min_success)} of the draw-scenarios (final "
            f"e_pos < {sel.success_tol:g} m), and each controller's run by the same rule")


def _feasible(exp, controller: str, genes: np.ndarray, sims) -> np.ndarray:
    """Whether each gain vector meets the experiment's constraints (Deb's violation 0) on its
    fitness scenarios, as a tuned individual is judged."""
    met = sims.evaluate(controller, genes, fitness_scenarios(exp), exp.nominal, exp.options)
    return violation(exp, met) <= 0


def _points(exp, runs: pd.DataFrame, pareto: pd.DataFrame, *, sims) -> pd.DataFrame:
    """Commanded peak |τ| and summed RMS e_pos of every final-population member, each run's
    chosen gains (``runs`` with a violation column) and the thesis's gains, on the
    experiment's nominal scenarios. A point that diverges on any of them has ``diverged`` set,
    no RMS (NaN) and is not ``feasible``, whatever its tuning said."""
    scen = nominal_scenarios(exp)
    rows = []

    def add(c, kind, genes, feasible):
        met = sims.evaluate(c, genes, scen, exp.nominal, exp.options)
        ok = ~(met[..., _DIV] != 0).any(axis=1)
        for j in range(len(genes)):
            rows.append({"controller": c, "kind": kind,
                         "feasible": bool(feasible[j]) and bool(ok[j]),
                         "diverged": not ok[j],
                         "max_abs_tau": float(met[j, :, _TAU].max()),
                         "rms_e_pos": float(met[j, :, _RMS].sum()) if ok[j] else np.nan})

    for c in dict.fromkeys(runs.controller):
        names = list(GENE_NAMES[c])
        pop = pareto[pareto.controller == c]
        add(c, "population", pop[names].to_numpy(float), pop.feasible.to_numpy())
        sub = runs[runs.controller == c]
        add(c, "chosen", sub[names].to_numpy(float), (sub.violation <= 0).to_numpy())
        if c in THESIS_GAINS:
            thesis = np.array([THESIS_GAINS[c]])
            add(c, "thesis", thesis, _feasible(exp, c, thesis, sims))
    return pd.DataFrame(rows)


def _robustness_table(path: Path, chosen: pd.DataFrame) -> pd.DataFrame | None:
    if not path.exists() or stale_reason(path) is not None:  # the robustness section says why
        return None
    table = pd.read_parquet(path)
    table = table[table.run_id.isin(set(chosen.run_id))].assign(is_best=True)
    s = summarize(table)
    noisy = s.noisy if "noisy" in s.columns else [False] * len(s)
    s["condition"] = [condition_label(a, b, n)
                      for a, b, n in zip(s.saturation, s.disturbed, noisy, strict=True)]
    return s[["controller", "condition", "n", "success_rate", "median_rms_e_pos",
              "median_max_abs_tau", "median_chattering", "median_sat_share"]]


MEAN_RMS = "mean RMS e_pos over the scenarios not diverged [m]"
WORST = "worst final e_pos [m]"


def _tuning_vs_validation(chosen, metrics, validation) -> pd.DataFrame:
    """Per chosen run and scenario set (tuning, validation): scenarios, successes,
    divergences, the mean RMS e_pos over the scenarios that did not diverge (NaN if all did)
    and the worst final e_pos (NaN when a scenario diverged: a diverged run's error is not
    measured)."""
    rows = []
    for _, r in chosen.iterrows():
        for label, t in (("tuning", metrics), ("validation", validation)):
            sub = t[t.run_id == r.run_id]
            div = sub.diverged.astype(bool)
            ok = (sub.final_e_pos < SUCCESS_TOL) & ~div
            rows.append({"controller": r.controller, "run": r.run_id, "set": label,
                         "scenarios": len(sub), "succeeded": int(ok.sum()),
                         "diverged": int(div.sum()),
                         MEAN_RMS: float(sub.rms_e_pos[~div].mean()) if (~div).any()
                         else np.nan,
                         WORST: np.nan if div.any() else float(sub.final_e_pos.max()),
                         "median peak |τ| commanded [N m]": float(sub.max_abs_tau.median())})
    return pd.DataFrame(rows)


def _div_or(value: float, diverged: bool) -> str:
    """A cell of the page: 'div.' for a diverged run (as elsewhere in the report), else the
    number."""
    return "div." if diverged else fmt(value)


def _per_scenario(validation: pd.DataFrame, chosen: pd.DataFrame) -> pd.DataFrame:
    """The final e_pos [m] and the diverged flag of each chosen run on each validation
    scenario: one row per scenario (``scenario`` key, ``scenario_label``), in the order of
    the validation table, two columns per controller."""
    val = validation[validation.run_id.isin(set(chosen.run_id))]
    out = val.drop_duplicates("scenario")[["scenario", "scenario_label"]].reset_index(drop=True)
    for c in chosen.controller:
        sub = val[val.controller == c].set_index("scenario")
        out[f"{c} final e_pos [m]"] = sub.final_e_pos.reindex(out.scenario).to_numpy()
        out[f"{c} diverged"] = sub.diverged.astype(bool).reindex(out.scenario).to_numpy()
    return out


CHATTER_RATIO = 10.0  # a chosen run chatters: this many times the smoothest one's chattering


def _chattering(chosen: pd.DataFrame, metrics: pd.DataFrame) -> pd.DataFrame:
    """Per chosen run and nominal (tuning) scenario, from metrics.parquet: the chattering
    metric (total variation of the angular-velocity command [rad/s]), the share of the
    samples at which a wheel torque was at its limit, and the diverged flag."""
    m = metrics[metrics.run_id.isin(set(chosen.run_id))]
    m = m.set_index("run_id").loc[chosen.run_id].reset_index()
    return pd.DataFrame({"controller": m.controller, "run": m.run_id, "scenario": m.scenario,
                         "scenario_label": m.scenario_label,
                         "chattering": m.chattering.astype(float),
                         "saturated share": m.saturated_samples / m.n_samples,
                         "diverged": m.diverged.astype(bool)})


def chatterers(ch: pd.DataFrame) -> list[str]:
    """The controllers whose chosen run chatters: on some scenario that it did not diverge
    on, its chattering is at least :data:`CHATTER_RATIO` times the smallest chattering of
    a chosen run that did not diverge there (diverged runs are left out: their metric covers
    only the samples before the blow-up)."""
    ok = ch[~ch.diverged]
    floor = ok.groupby("scenario").chattering.transform("min")
    hit = ok[ok.chattering >= CHATTER_RATIO * floor]
    return list(dict.fromkeys(c for c in ok.controller if c in set(hit.controller)))


def chatter_text(ch: pd.DataFrame) -> str:
    """The sentence under the chattering table: which chosen runs chatter, by how much, and
    how much of the time their torque sits at the limit."""
    names = chatterers(ch)
    rule = (f"≥ {CHATTER_RATIO:g} × the smoothest chosen run's on the same scenario, "
            "diverged scenarios left out")
    if not names:
        return f"No chosen run chatters by this measure (chattering {rule})."
    ok = ch[~ch.diverged]
    smooth = [c for c in dict.fromkeys(ok.controller) if c not in names]

    def span(v, f):
        return f(v.min()) if v.min() == v.max() else f"{f(v.min())}–{f(v.max())}"

    parts = []
    for c in names:
        sub = ok[ok.controller == c]
        top = sub.loc[sub.chattering.idxmax()]
        parts.append(f"{c} (run {top.run}: up to {fmt(top.chattering)} rad/s, on "
                     f"{top.scenario_label}; {span(sub['saturated share'], pct)} of the samples at "
                     "the torque limit)")
    tail = ("" if not smooth else " The smoothest: " + "; ".join(
        f"{c}, at most {fmt(ok[ok.controller == c].chattering.max())} rad/s" for c in smooth)
        + ".")
    return (f"**Chattering:** the chosen gains of {'; '.join(parts)} chatter: the total "
            f"variation of their angular-velocity command is {rule}." + tail)


def _misses(per: pd.DataFrame, c: str) -> list[str]:
    """The held-out scenarios ``c``'s chosen run fails on, with the final e_pos and the margin
    by which it misses the tolerance (or 'diverged')."""
    out = []
    for lab, e, d in zip(per.scenario_label, per[f"{c} final e_pos [m]"],
                         per[f"{c} diverged"], strict=True):
        if d:
            out.append(f"{lab} (diverged)")
        elif not e < SUCCESS_TOL:
            out.append(f"{lab} ({fmt(e)} m, {1e3 * (e - SUCCESS_TOL):.1f} mm over)")
    return out


def _times_tau(tau: float, tau_max: float) -> str:
    """A commanded peak [N m] and the multiple of τ_max it is."""
    return f"{tau:.3g} N m ({fmt(tau / tau_max, 3)} × τ_max)"


def verdict(rob: pd.DataFrame | None, tv: pd.DataFrame, per: pd.DataFrame, tau_max: float,
            chatter: list[str] = ()) -> str:
    """Plain words from the measurements: the controller with the highest success under the
    saturated, disturbed plant (ties: the lower median RMS e_pos), what that rests on, its
    cost as a multiple of ``tau_max`` [N m], and whether the held-out validation (``tv``, and
    ``per`` from :func:`_per_scenario`) agrees; ``chatter`` names the chattering
    controllers."""
    val = tv[tv.set == "validation"].set_index("controller")
    if rob is None:
        key = val.succeeded.sort_values(ascending=False)
        best = key.index[0]
        return (f"Without a robustness table (run `twmr robustness --results "
                f"results/{NAME} --draws 200`) only the validation speaks: {best} succeeds on "
                f"{int(val.succeeded[best])} / {int(val.scenarios[best])} held-out scenarios.")
    hard = rob[rob.condition == "saturated + disturbance"].set_index("controller")
    order = sorted(hard.index, key=lambda c: (-hard.success_rate[c], hard.median_rms_e_pos[c]))
    best = order[0]
    others = "; ".join(f"{c}: {pct(hard.success_rate[c])}, {hard.median_rms_e_pos[c]:.3f} m"
                       for c in order[1:])
    parts = [f"**Put {best} on this robot**, by the rule of this section: the highest success "
             f"under |τ| ≤ τ_max with the disturbance, on the tuning scenarios' perturbed "
             f"plants (ties: the lower median RMS e_pos). {best} succeeds in "
             f"{pct(hard.success_rate[best])} of its {int(hard.n[best])} perturbed runs with a "
             f"median RMS e_pos of {hard.median_rms_e_pos[best]:.3f} m"
             + (f" ({others})" if others else "") + f"; it commands a median peak of "
             f"{_times_tau(hard.median_max_abs_tau[best], tau_max)}."
             + (" Its chosen gains chatter (above)." if best in chatter else "")]
    n_best, n_all = int(val.succeeded[best]), int(val.scenarios[best])
    most = max(order, key=lambda c: val.succeeded[c])
    miss = _misses(per, best)
    miss_txt = (f"; {best} misses the {SUCCESS_TOL:g} m tolerance on " + ", ".join(miss)
                if miss else "")
    if val.succeeded[most] > n_best:
        better = [c for c in order if val.succeeded[c] > n_best]
        parts.append("**The held-out validation disagrees:** " + ", ".join(
            f"{c} succeeds on {int(val.succeeded[c])} / {int(val.scenarios[c])}"
            for c in better) + f" held-out scenarios, {best} on only {n_best} / {n_all}"
            + miss_txt + ". The robustness success decides here; the validation favours "
            + ", ".join(better) + ".")
    else:
        parts.append(f"The held-out validation agrees: {best} succeeds on {n_best} / {n_all} "
                     f"held-out scenarios, no other controller on more{miss_txt}.")
    for c in order[1:]:
        parts.append(f"{c}: {int(val.succeeded[c])} / {int(val.scenarios[c])} validation "
                     f"scenarios, median commanded peak "
                     f"{_times_tau(hard.median_max_abs_tau[c], tau_max)}.")
    return " ".join(parts)


FRONT_OBJECTIVES = ("obj_rms_e_pos", "obj_chattering")


def front_summary(front: pd.DataFrame) -> pd.DataFrame:
    """Per controller, the first front (rank 0) of a pareto table over (RMS e_pos,
    chattering): its points, how many are feasible, the chattering span [rad/s] and the RMS
    span [m] of the feasible ones (NaN when none is), and the RMS of the smoothest feasible
    point."""
    rows = []
    for c in dict.fromkeys(front.controller):
        fr = front[(front.controller == c) & (front["rank"] == 0)]
        ok = fr[fr.feasible]
        smooth = ok.loc[ok.obj_chattering.idxmin()] if len(ok) else None
        rows.append({"controller": c, "points": len(fr), "feasible": len(ok),
                     "min chattering [rad/s]": ok.obj_chattering.min(),
                     "max chattering [rad/s]": ok.obj_chattering.max(),
                     "min RMS e_pos [m]": ok.obj_rms_e_pos.min(),
                     "RMS e_pos at min chattering [m]": (np.nan if smooth is None
                                                         else smooth.obj_rms_e_pos)})
    return pd.DataFrame(rows)


def smoothness_text(summ: pd.DataFrame) -> str:
    """The sentence under the fronts: the smoothest feasible point of each controller, and
    how many times smoother the smoothest controller is than each other one."""
    ok = summ[summ.feasible > 0]
    if ok.empty:
        return "No controller has a feasible point on its front."
    best = ok.loc[ok["min chattering [rad/s]"].idxmin()]
    floor = float(best["min chattering [rad/s]"])
    parts = [f"{r.controller}: {fmt(r['min chattering [rad/s]'])} rad/s at "
             f"{fmt(r['RMS e_pos at min chattering [m]'])} m"
             + ("" if r.controller == best.controller
                else f" ({fmt(r['min chattering [rad/s]'] / floor, 3)} × {best.controller}'s)")
             for _, r in ok.iterrows()]
    none = [c for c in summ.controller if c not in set(ok.controller)]
    return ("**Smoothest feasible gains** (chattering, RMS e_pos): " + "; ".join(parts) + "."
            + (f" No feasible point: {', '.join(none)}." if none else ""))


def _smoothness(sec: Section, folder: Path) -> None:
    """The trade-off of tracking against smoothness, from the pareto table of the NSGA-II
    experiment in ``folder`` (experiments/real_robot_pareto.toml): the fronts on shared axes,
    their summary and its sentence; a line saying how to make it when it is missing."""
    if not (folder / "pareto.parquet").exists():
        sec.p(f"No tracking-against-smoothness front: `{PARETO_NAME}` is not in the results "
              "(make it with `make pareto`, experiments/real_robot_pareto.toml).")
        return
    front = read_tables(folder, ("pareto",))["pareto"]
    missing = [c for c in FRONT_OBJECTIVES if c not in front.columns]
    if missing:
        sec.p(f"No tracking-against-smoothness front: `{PARETO_NAME}`'s pareto table has no "
              f"{', '.join(missing)} (its objectives are not RMS e_pos and chattering).")
        return
    pexp = experiment_from_dict(table_meta(folder)["config"], str(folder / "runs.parquet"))
    summ = front_summary(front)
    path = fronts(front, sec.out / "figures" / "real_robot_smoothness.png")
    sec.table("real_robot_pareto_front", front[front["rank"] == 0], md=summ,
              caption=f"The first fronts of `{PARETO_NAME}` ({pexp.source}: NSGA-II over "
                      f"(RMS e_pos, chattering), robust = '{pexp.fitness.robust}' over K = "
                      f"{pexp.fitness.draws} perturbed plants, constraints "
                      f"{', '.join(pexp.fitness.constraints) or 'none'}, seeds "
                      f"{', '.join(map(str, pexp.seeds))}); the spans are over the feasible "
                      "points:")
    sec.figure(path, "Tracking against smoothness: each controller's NSGA-II first front "
                     "over (RMS e_pos, chattering), on shared log axes (filled: feasible)")
    sec.p(smoothness_text(summ))


def section_real_robot(results: Path, name: str = NAME, *, sims, out: Path,
                       labels: dict | None = None) -> Part:
    """The real-robot section, read from the experiment's tables (it tunes nothing).

    Parameters
    ----------
    results : the results root holding ``<name>/``
    name : the experiment folder
    sims : pipeline.report_data.Simulations — the trade-off figure's batches
    out : the report's staging folder; the trade-off figure is drawn under its figures/
    labels : {scenario key: readable label}
    """
    sec = Section(out, labels or {})
    folder = Path(results) / name
    names = ("runs", "evaluations", "metrics", "validation") + tuple(
        t for t in ("pareto", "final_pick") if (folder / f"{t}.parquet").exists())
    t = read_tables(folder, names, columns={"evaluations": ["run_id", "fitness", "violation"]})
    runs, evaluations, metrics, validation = (t["runs"], t["evaluations"], t["metrics"],
                                              t["validation"])
    exp = experiment_from_dict(table_meta(folder)["config"], str(folder / "runs.parquet"))
    picks = t.get("final_pick")
    chosen = chosen_runs(runs, evaluations, exp, picks)
    f = exp.fitness
    sec.p(f"Experiment `{name}` ({exp.source}): controllers {', '.join(exp.controllers)}, "
          f"seeds {', '.join(map(str, exp.seeds))}; the plant limits |τ| ≤ "
          f"{exp.plant.tau_max:g} N m per wheel; objective(s) {', '.join(f.objective_names)} "
          f"with robust = '{f.robust}' over K = {f.draws} perturbed plants (the same for every "
          f"individual), constraints {', '.join(f.constraints) or 'none'} by Deb's rules, "
          f"algorithm '{exp.ga.algorithm}'; {len(exp.validation)} held-out validation "
          "scenarios that the fitness never sees. " + _choice_text(exp, picks)
          + f": {', '.join(chosen.run_id)}.")
    if picks is not None:
        sec.table("real_robot_final_pick", picks[picks.chosen][
            ["run_id", "candidate", "fitness", "violation", "pick_success",
             "pick_objective"]],
            caption="The final pick: each run's chosen candidate (its place by Deb's rules on "
                    "the tuning fitness), its tuning fitness and violation, and its success "
                    "share and objective on the pick's fresh plants:",
            formats={"pick_success": pct})
    if "pareto" in t:
        pts = _points(exp, runs.assign(violation=run_violations(runs, evaluations)),
                      t["pareto"], sims=sims)
        path = tradeoff(pts, exp.plant.tau_max, sec.out / "figures" / "real_robot_tradeoff.png")
        summ = pts.groupby(["controller", "kind"], sort=False).agg(
            points=("rms_e_pos", "size"), feasible=("feasible", "sum"),
            diverged=("diverged", "sum"),
            min_peak_tau=("max_abs_tau", "min"), median_peak_tau=("max_abs_tau", "median"),
            min_rms=("rms_e_pos", "min"), median_rms=("rms_e_pos", "median")).reset_index()
        all_div = {c: (lambda v: "div." if np.isnan(v) else fmt(v))
                   for c in ("min_rms", "median_rms")}  # NaN: every point diverged
        sec.table("real_robot_tradeoff", pts, md=summ, formats=all_div,
                  caption="Commanded peak |τ| [N m] and summed RMS e_pos [m] on the nominal "
                          "scenarios (saturated plant, the experiment's disturbance); a point "
                          "that diverges on any of them has no RMS and is not feasible; "
                          "'thesis': the thesis's own gains (Table 5.2 / 5.1):")
        sec.figure(path, "Tracking against commanded peak torque on the nominal scenarios: "
                         "final populations, chosen gains and the thesis's own gains, with "
                         "τ_max; every panel on the same axes, so that the controllers' "
                         "torques compare at a glance")
    _smoothness(sec, Path(results) / PARETO_NAME)
    rob = _robustness_table(folder / OUT_FILE, chosen)
    if rob is not None:
        sec.table("real_robot_robustness", rob,
                  formats={"success_rate": pct, "median_sat_share": pct},
                  caption="Robustness of the chosen gains (`twmr robustness`, its draws held "
                          "out from the tuning draws):")
    tv = _tuning_vs_validation(chosen, metrics, validation)
    sec.table("real_robot_validation", tv,
              md=tv.assign(**{WORST: [_div_or(w, d > 0) for w, d in
                                      zip(tv[WORST], tv.diverged, strict=True)]}),
              caption="Tuning scenarios against held-out validation scenarios, chosen gains, "
                      f"success = final e_pos < {SUCCESS_TOL:g} m and not diverged; the mean "
                      "RMS e_pos is over the scenarios that did not diverge, and 'div.' "
                      "marks a worst final e_pos that a diverged scenario makes unmeasured:")
    per = _per_scenario(validation, chosen)
    page = pd.DataFrame({"scenario": per.scenario_label})
    for c in chosen.controller:
        page[f"{c} final e_pos [m]"] = [_div_or(v, d) for v, d in zip(
            per[f"{c} final e_pos [m]"], per[f"{c} diverged"], strict=True)]
    sec.table("real_robot_validation_scenarios", per, md=page,
              caption="Final e_pos [m] of the chosen gains on each validation scenario "
                      "('div.': the run diverged there):")
    ch = _chattering(chosen, metrics)
    sec.table("real_robot_chattering", ch, md=ch.drop(columns="scenario_label").assign(
        chattering=[fmt(v) + (" (div.)" if d else "") for v, d in zip(ch.chattering,
                                                                       ch.diverged,
                                                                       strict=True)]),
              formats={"saturated share": pct},
              caption="Chattering of the chosen gains on the nominal (tuning) scenarios, from "
                      "metrics.parquet: the total variation Σ |ω_c,k − ω_c,k−1| of the "
                      "angular-velocity command [rad/s], and the share of the samples at which "
                      "a wheel torque was at its limit ('(div.)': the run diverged; the number "
                      "covers the samples before):")
    sec.p(chatter_text(ch))
    sec.p(verdict(rob, tv, per, exp.plant.tau_max, chatterers(ch)))
    return sec.part()
