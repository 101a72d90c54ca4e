"""Building the whole report: read every result set, take the simulations it shows from a
:class:`pipeline.report_data.Simulations`, write the sections in order, and put the folder in
place atomically. Nothing here tunes or simulates.

The report is built in a temporary folder next to ``out`` and renamed into place at the end, so
an error never leaves a half-written report.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

import pandas as pd

from twmr_core import THESIS_GAINS

from ..robustness import load_picks
from ..study import selection
from ..writer import refuse_snapshot, replacing, staging_prefixes, swap_folder
from .columns import write_dictionary
from .markdown import Document
from .results import (
    ResultSet,
    Setup,
    best_run,
    find_result_sets,
    labelled_runs,
    load_results,
    report_label,
    run_genes,
    run_metrics,
)
from .sections import deploy as deploy_section
from .sections import real_robot as real_robot_section
from .sections import robustness, tuners
from .sections.feasibility import section_feasibility, section_saturation
from .sections.figures import section_figures
from .sections.notes import section_notes
from .sections.overview import headline_md, headline_table, section_headline, section_intro
from .sections.real_robot import has_results, section_real_robot
from .sections.tracking import section_tracking
from .sections.tuners import find_tuners, section_tuners
from .sections.tuning import section_controllers, section_gains
from .simulations import check_reproduced, log_frame
from .thesis import thesis_applies

DEFAULT_MAIN = "thesis"  # the main experiment when none is named: experiments/thesis.toml's
TABLES = ("gains", "tracking", "controllers", "controllers_best_run", "feasibility",
          "saturation", "notes_filter", "notes_d", "notes_bounds", "notes_smc")


def build_report(results: Path, out: Path, log=print, main: str | None = None, *,
                 sims) -> Path:
    """Write the whole report into ``out`` (replaced atomically-ish: built aside, then renamed).

    Parameters
    ----------
    results : folder with one subfolder per experiment
    out : the report folder
    log : callable taking one str, for progress
    main : name of the main experiment (default: :data:`DEFAULT_MAIN`); see :func:`primary`
    sims : pipeline.report_data.Simulations — every simulation the report shows (see
        :func:`pipeline.report_data.make_report`, which builds one on the results' store)

    Returns
    -------
    Path — ``out``
    """
    results, out = Path(results), refuse_snapshot(Path(out), "--out")
    with replacing(out, "report"):  # one report into ``out`` at a time; a killed one's staging
        tmp = Path(tempfile.mkdtemp(prefix=staging_prefixes(out)[0], dir=out.parent))
        try:
            _write(results, tmp, log, main, sims)
            swap_folder(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return out


def primary(result_sets: list[ResultSet], main: str | None = None
            ) -> tuple[ResultSet | None, str]:
    """The result set and controller whose tuned gains the tracking table shows: the main
    experiment (default: :data:`DEFAULT_MAIN`) if present, else the first; AFSMC (the
    thesis's controller) if it was tuned there, else the first controller."""
    if not result_sets:
        return None, "afsmc"
    main = main or DEFAULT_MAIN
    rs = next((e for e in result_sets if e.name == main), result_sets[0])
    ctrls = list(dict.fromkeys(rs.runs["controller"]))
    return rs, ("afsmc" if "afsmc" in ctrls else ctrls[0])


def _reproduce_best(rs: ResultSet, ctrl: str, setup: Setup, sims
                    ) -> tuple[pd.Series, dict, dict]:
    """The best run of ``ctrl`` in ``rs``, its metrics.parquet rows {scenario: row} and its
    gains re-simulated on ``setup`` {scenario: SimResult}, checked against those rows."""
    best = best_run(rs, ctrl)
    stored = {r["scenario"]: r for _, r in run_metrics(rs, best["run_id"]).iterrows()}
    res = sims.simulate_set(ctrl, run_genes(best), setup)
    check_reproduced(res, stored)
    return best, stored, res


def _same_experiment(a: ResultSet, b: ResultSet) -> bool:
    """Whether ``b`` tuned the experiment of ``a``, perhaps with another algorithm: the stored
    configs are equal but for the name, description, seeds and ``ga`` (algorithm and
    settings)."""
    def core(rs):
        d = rs.setup.config.to_dict()
        for key in ("name", "description", "seeds", "ga"):
            d.pop(key, None)
        return d

    return core(a) == core(b)


def _tuned_rows(result_sets: list[ResultSet]) -> list[dict]:
    """The feasibility rows of every tuned run, from metrics.parquet."""
    rows = []
    for rs in result_sets:
        for _, run in rs.runs.iterrows():
            for _, m in run_metrics(rs, run["run_id"]).iterrows():
                rows.append({"gains": f"tuned, seed {run['seed']}"
                             + (f" ({rs.name})" if len(result_sets) > 1 else ""),
                             "controller": run["controller"], "scenario": m["scenario"],
                             "plant limits τ": rs.setup.plant.saturation,
                             "peak |τ| [N m]": float(m["max_abs_tau"]),
                             "saturated share": float(m["saturated_samples"])
                             / max(float(m["n_samples"]), 1.0),
                             "diverged": bool(m["diverged"])})
    return rows


def _chosen_runs(result_sets: list[ResultSet], runs: pd.DataFrame) -> dict:
    """{label: run_id} of each label's chosen run (:mod:`pipeline.study.selection`: Deb's
    rules, after the final pick where the experiment has one; it need not be the run with the
    lowest tuning fitness)."""
    out = {}
    for rs in result_sets:
        picks = load_picks(rs.path)
        for label, sub in runs[runs["_exp"] == rs.name].groupby("label", sort=False):
            ids = selection.chosen_run_ids(rs.setup.config, selection.with_run_scores(sub),
                                           picks)
            out[label] = ids[sub["controller"].iloc[0]]
    return out


def _write(results: Path, out: Path, log, main: str | None, sims):
    (out / "figures").mkdir(parents=True)
    result_sets = [load_results(p) for p in find_result_sets(results)]
    first, ctrl = primary(result_sets, main)
    if first is not None:  # the main experiment first in every table and figure
        result_sets = [first] + [e for e in result_sets if e is not first]
    setup = first.setup if first else Setup.from_config(None)
    doc = Document(out)
    for sc in [*setup.scenarios, *(s for rs in result_sets for s in rs.setup.scenarios)]:
        doc.scenario_labels.setdefault(sc.name, report_label(sc))

    # the thesis's gains and numbers are for its robot: on another they are left out
    thesis = thesis_applies(setup)
    thesis_af = thesis_smc = thesis_main = None
    if thesis:
        log("report: simulating the thesis's gains")
        thesis_af = sims.simulate_set("afsmc", THESIS_GAINS["afsmc"], setup)
        thesis_smc = sims.simulate_set("smc", THESIS_GAINS["smc"], setup)
        thesis_main = thesis_af if ctrl == "afsmc" else thesis_smc
        (out / "data").mkdir()
        pd.concat([log_frame(thesis_af, "Table 5.2 afsmc"),
                   log_frame(thesis_smc, "Table 5.1 smc")], ignore_index=True).to_parquet(
            out / "data" / "thesis_gains_trajectories.parquet")

    tuned_metrics = tuned_res = tuned_gains = None
    tuned_label = f"tuned {ctrl.upper()}"
    if first is not None:
        log("report: re-simulating the tuned gains")
        best, tuned_metrics, tuned_res = _reproduce_best(first, ctrl, setup, sims)
        tuned_gains = run_genes(best)
        tuned_label = f"tuned {ctrl.upper()} (best seed, {best['seed']})"
    # the same controller tuned by the other experiments (e.g. with saturation), for the figures
    others, retuned, setups = [], [], {}
    names = [sc.name for sc in setup.scenarios]
    for rs in result_sets:
        if (rs is first or ctrl not in set(rs.runs["controller"])
                or [sc.name for sc in rs.setup.scenarios] != names):
            continue
        b, stored, res = _reproduce_best(rs, ctrl, rs.setup, sims)
        others.append((f"tuned {ctrl.upper()}, {rs.name} (seed {b['seed']})", res))
        setups[others[-1][0]] = rs.setup
        if _same_experiment(first, rs):
            retuned.append((rs.name, f"tuned {ctrl.upper()} by {b.get('algorithm', 'ga')} "
                                     f"({rs.name}, best seed, {b['seed']})", stored))

    runs = labelled_runs(result_sets) if result_sets else None
    thesis_fitness = {}  # {label: (fitness, diverged)}
    if runs is not None:
        for label, sub in runs.groupby("label", sort=False):
            rs = next(e for e in result_sets if e.name == sub["_exp"].iloc[0])
            c = sub["controller"].iloc[0]
            if c in THESIS_GAINS and thesis_applies(rs.setup):
                thesis_fitness[label] = sims.fitness(rs.setup.config, c, THESIS_GAINS[c])

    rob_tables = robustness.find_tables(results)
    tuners_table = find_tuners(results)
    real_robot = has_results(results)
    judged = deploy_section.find_folders(results)
    optional = [entry for entry, present in (
        (("robustness", robustness.TITLE), bool(rob_tables)),
        (("tuners", tuners.TITLE), tuners_table is not None),
        (("real robot", real_robot_section.TITLE), real_robot),
        (("deployability", deploy_section.TITLE), bool(judged))) if present]
    labels = doc.scenario_labels
    doc.add(section_intro(results, result_sets, setup, optional, thesis))
    doc.add(section_headline(setup, thesis_main, tuned_metrics, tuned_label, ctrl, runs,
                             thesis_fitness,
                             {rs.name: rs.setup.config.fitness.metric for rs in result_sets},
                             labels=labels))
    doc.headline_md = headline_table(setup, thesis_main, tuned_metrics, tuned_label, ctrl,
                                     labels)
    if runs is not None:
        doc.add(section_gains(runs, _chosen_runs(result_sets, runs), labels=labels,
                              thesis=thesis))
    else:
        doc.h(2, "1. Gains (Tables 5.1, 5.2)")
        doc.p(f"No tune results under {results}: only the thesis's gains are shown below.")
    doc.add(section_tracking(setup, thesis_main, tuned_metrics, tuned_label, ctrl, retuned,
                             labels=labels))
    if runs is not None:
        doc.add(section_controllers(result_sets, runs, thesis_fitness, labels=labels,
                                    thesis=thesis))

    # the thesis's gains as the thesis ran them: ideal actuators
    ideal = {"saturation": False, "motor": False}
    if not thesis:
        sets = []
    elif setup.plant.saturation or setup.plant.motor:
        ideal_setup = replace(setup, scenarios=tuple(
            replace(sc, plant=sc.plant.replace(**ideal)) for sc in setup.scenarios))
        sets = [(f"Table {no}", c, sims.simulate_set(c, THESIS_GAINS[c], ideal_setup, columns=()))
                for no, c in (("5.2", "afsmc"), ("5.1", "smc"))]
    else:
        sets = [("Table 5.2", "afsmc", thesis_af), ("Table 5.1", "smc", thesis_smc)]
    doc.add(section_feasibility(setup, sets, _tuned_rows(result_sets), labels=labels,
                                thesis=thesis))
    sat_sets = [("Table 5.2", "afsmc", THESIS_GAINS["afsmc"])] if thesis else []
    if tuned_gains is not None:
        sat_sets.append((tuned_label, ctrl, tuned_gains))
    doc.add(section_saturation(setup, sat_sets, sims, labels=labels))

    log("report: measuring the reproduction notes")
    doc.add(section_notes(setup, thesis_af, result_sets, sims, labels=labels))

    log("report: drawing the figures")
    if tuned_res is not None:
        others.insert(0, (tuned_label, tuned_res))
    doc.add(section_figures(setup, ctrl, thesis_main, others, result_sets, runs,
                            thesis_fitness, setup.plant.tau_max, setups, sims=sims, out=out,
                            labels=labels))
    if rob_tables:
        doc.section(robustness.TITLE)
        doc.add(robustness.section_robustness(results, out))
    if tuners_table is not None:
        log(f"report: the tuner comparison of {tuners_table}")
        doc.section(tuners.TITLE)
        doc.add(section_tuners(tuners_table, out=out))
    if real_robot:
        log(f"report: the real-robot section from {results / real_robot_section.NAME} "
            "(reads its tune, tunes nothing)")
        doc.section(real_robot_section.TITLE)
        doc.add(section_real_robot(results, sims=sims, out=out, labels=labels))
    if judged:
        log(f"report: the deployability verdict of {', '.join(f.name for f in judged)}")
        doc.section(deploy_section.TITLE)
        for folder in judged:
            doc.add(deploy_section.section_deploy(folder, out))
    (out / "README.md").write_text(doc.text(), encoding="utf-8")
    (out / "headline.md").write_text(headline_md(doc.headline_md), encoding="utf-8")
    write_dictionary(out / "tables")  # tables/COLUMNS.csv and README.md: every CSV's columns
    n_csv = len(list((out / "tables").glob("*.csv")))
    n_png = len(list((out / "figures").glob("*.png")))
    log(f"report: {n_csv} tables (CSV), {n_png} figures (PNG)")
