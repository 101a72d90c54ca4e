"""Section 6: every figure of the runs and of the GA."""

from __future__ import annotations

import numpy as np
import pandas as pd

from twmr_core import DEFAULT_GAINS

from ..figures import fitness as fitness_figures
from ..figures import runs as run_figures
from ..markdown import Document
from ..results import ResultSet, Setup, panel_titles
from ..simulations import frames
from ..thesis import table_no
from .tuning import convergence_frame


def section_figures(doc: Document, setup: Setup, ctrl: str, thesis_runs: dict,
                    tuned_sets: list, result_sets: list[ResultSet], runs: pd.DataFrame | None,
                    thesis_fitness: dict, tau_max: float):
    """All figures.

    Parameters
    ----------
    thesis_runs : {scenario: SimResult} — the thesis's gains of ``ctrl``, simulated here
    tuned_sets : [(label, {scenario: SimResult})] — tuned gains, the main experiment's first
    runs : labelled runs (:func:`pipeline.report.results.labelled_runs`), or None
    thesis_fitness : {label: (fitness, diverged)} of the thesis's gains
    tau_max : float — the wheel-torque limit [N m]
    """
    fig_dir = doc.out / "figures"
    doc.h(2, "6. Figures")
    thesis_label = f"Table {table_no(ctrl)} gains"
    by_scen = {}
    for sc in setup.scenarios:
        d = {thesis_label: thesis_runs[sc.name].to_pandas()}
        for label, res in tuned_sets:
            d[label] = res[sc.name].to_pandas()
        by_scen[sc.name] = d
    doc.figure(run_figures.xy_paths(by_scen, fig_dir / "xy_paths.png"),
               f"XY path against the reference, {ctrl.upper()} (Figs 5.5, 5.9, 5.14)")
    for i, (name, d) in enumerate(by_scen.items(), start=1):
        doc.figure(run_figures.errors(d, f"Tracking errors, {ctrl.upper()}, {name}",
                                      fig_dir / f"errors_{i}.png"),
                   f"e_x, e_y, e_θ, e_pos against time, {name} (Figs 5.3, 5.10, 5.15)")
    for i, (name, d) in enumerate(by_scen.items(), start=1):
        doc.figure(run_figures.velocities_torques(
            d, f"Velocities and wheel torques, {ctrl.upper()}, {name}",
            fig_dir / f"velocities_torques_{i}.png", tau_max),
            f"v, ω with their commands; wheel torques with the ±τ_max band (symmetric-log "
            f"axis, linear inside ±τ_max), {name}")
    af_sets = []
    if ctrl == "afsmc":
        af_sets.append(("Table 5.2 gains", thesis_runs))
        af_sets += tuned_sets
    for j, (label, res) in enumerate(af_sets, start=1):
        doc.figure(run_figures.betas(frames(res), f"Adaptive consequents β̂ of AFSMC, {label}",
                                     fig_dir / f"beta_{j}.png"),
                   f"β̂_1j and β̂_2j against time, {label} (4.36)")
    doc.figure(run_figures.membership(np.asarray(setup.options.membership), fig_dir /
                                      "membership.png"),
               "Input membership functions of Table 4.1 (Fig 4.3)")
    if runs is None:
        doc.p("No tune results: the GA figures are left out.")
        return
    ref = dict(thesis_fitness)
    ref_name = dict.fromkeys(ref, "thesis gains")
    # Kanayama has no thesis gains: its textbook-style start (DEFAULT_GAINS) instead
    for label, sub in runs.groupby("label", sort=False):
        c = sub["controller"].iloc[0]
        if label not in ref and c in DEFAULT_GAINS:
            rs = next(e for e in result_sets if e.name == sub["_exp"].iloc[0])
            ref[label] = rs.setup.fitness(c, DEFAULT_GAINS[c])
            ref_name[label] = "textbook gains"
    metrics = {e.setup.config.fitness.metric for e in result_sets}
    ylabel = f"fitness: weighted Σ {'/'.join(sorted(metrics)).upper()}"
    doc.figure(fitness_figures.convergence(convergence_frame(result_sets, runs),
                                           fig_dir / "ga_convergence.png", ref, ylabel=ylabel,
                                           reference_name=ref_name),
               "GA convergence: best fitness so far per generation, one line per seed, "
               "median in black; dashed red: the thesis's gains (Tables 5.1, 5.2); "
               "dash-dotted purple: Kanayama's textbook-style gains (not tuned); the red "
               "band marks a cut axis: diverged (penalty) fitness, not to scale")
    box = runs.rename(columns={"controller": "_c", "label": "controller",
                               "best_diverged": "diverged"})
    box["title"] = box["controller"].map(panel_titles(runs)).str.replace(
        ", experiment ", "\nexperiment ", regex=False)
    doc.figure(fitness_figures.fitness_box(box, fig_dir / "fitness_box.png", ref, ylabel=ylabel,
                                           reference_name=ref_name),
               "Best fitness per controller over seeds (the red band marks a cut axis: "
               "diverged (penalty) fitness, true value in its label)")
