"""The top of the report: what it was built from, and the headline table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core.metrics import METRIC_UNITS

from ..divergence import quantile_diverged
from ..markdown import Part, Section, fmt_fitness, md_table, na_missing
from ..results import ResultSet, Setup, report_label, table_metadata
from ..thesis import table_no, thesis_reported


def plant_text(setup: Setup) -> str:
    """The plant's actuator in words, for table captions."""
    pl = setup.plant
    if not (pl.saturation or pl.motor):
        return "ideal actuators (no torque limit, as in the thesis)"
    parts = []
    if pl.saturation:
        parts.append(f"|τ| ≤ τ_max = {pl.tau_max:g} N m")
    if pl.motor:
        parts.append("DC motor model")
    return (" and ".join(parts) + f" in the plant (anti-windup: {setup.options.anti_windup})")


FIXED_SECTIONS = (("1 gains", "1. Gains (Tables 5.1, 5.2)"),
                  ("2 tracking", "2. Tracking (Tables 5.3–5.6)"),
                  ("3 SMC vs AFSMC", "3. SMC against AFSMC over seeds"),
                  ("4 feasibility", "4. Feasibility: peak wheel torque against τ_max"),
                  ("5 reproduction notes", "5. Reproduction notes"),
                  ("6 figures", "6. Figures"))
# the same sections for a robot that is not the thesis's: no thesis table to name
OWN_ROBOT_SECTIONS = (("1 gains", "1. Gains"), ("2 tracking", "2. Tracking"),
                      ("3 controllers", "3. The controllers over seeds"),
                      FIXED_SECTIONS[3], FIXED_SECTIONS[4], FIXED_SECTIONS[5])
TITLE = "twmr report: the thesis's AFSMC/SMC comparison, reproduced"  # the page's heading
OWN_ROBOT_TITLE = "twmr report: tuned controllers of experiment {name}"
FIRST_OPTIONAL = 7  # the number of the first optional section (Document.next_section)


def heading(number: int, thesis: bool = True) -> str:
    """The heading of fixed section ``number`` (1-6): naming the thesis's tables where the
    thesis applies (:func:`pipeline.report.thesis.thesis_applies`), plain where it does not."""
    return (FIXED_SECTIONS if thesis else OWN_ROBOT_SECTIONS)[number - 1][1]


def anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation but '-' and '_' dropped,
    spaces as '-' ('7. Robustness' -> '7-robustness')."""
    kept = "".join(ch for ch in heading.strip().lower()
                   if ch.isalnum() or ch in "-_ ")
    return kept.replace(" ", "-")


def contents(optional: list[tuple[str, str]] = (), thesis: bool = True) -> str:
    """The contents line: the six fixed sections, then the ``optional`` ones, each (short
    name, heading title without its number) in the order the report writes them, numbered as
    :meth:`pipeline.report.markdown.Document.section` numbers them."""
    fixed = FIXED_SECTIONS if thesis else OWN_ROBOT_SECTIONS
    entries = list(fixed) + [(f"{i} {short}", f"{i}. {title}") for i, (short, title)
                                      in enumerate(optional, start=FIRST_OPTIONAL)]
    return "- contents: " + ", ".join(f"[{short}](#{anchor(title)})"
                                      for short, title in entries)


def intro(results: Path, result_sets: list[ResultSet], setup: Setup,
          optional: list[tuple[str, str]] = (), thesis: bool = True) -> str:
    """The opening paragraph: sources, experiments, scenarios and the contents line
    (:func:`contents`, with the ``optional`` sections the report has)."""
    lines = ["Built by `twmr report` from the tune results under "
             f"`{results.as_posix()}/`. Every number here is computed from those Parquet files "
             "or simulated by this project; "
             + ("the thesis's own numbers appear only in the columns marked *thesis* "
                "(SPEC §10)." if thesis else
                "the main experiment's robot is not the thesis's (Table 3.1), so the thesis's "
                "gains and reported numbers, which are for that robot, are left out.")]
    for rs in result_sets:
        meta = table_metadata(rs.path / "runs.parquet")
        ctrls = ", ".join(dict.fromkeys(rs.runs["controller"]))
        lines.append(f"- experiment `{rs.name}`: {ctrls}; {rs.runs['seed'].nunique()} seeds; "
                     f"{plant_text(rs.setup)}; "
                     f"git commit {meta.get('git_commit') or 'unknown'}"
                     + (f"; **left out (unfinished or missing): {', '.join(rs.left_out)}**"
                        if rs.left_out else ""))
    sc = setup.scenarios
    plant = "" if result_sets else f"; plant: {plant_text(setup)}"
    names = "; ".join(report_label(s) for s in sc)
    lines.append(f"- scenarios: {names} (T = {sc[0].T:g} s, "
                 f"dt = {sc[0].dt * 1e3:g} ms){plant}")
    lines.append(contents(optional, thesis))
    return "\n".join(lines)


def section_intro(results: Path, result_sets: list[ResultSet], setup: Setup,
                  optional: list[tuple[str, str]] = (), thesis: bool = True) -> Part:
    """The report's title and opening paragraph (:func:`intro`)."""
    sec = Section()
    sec.h(1, TITLE if thesis else OWN_ROBOT_TITLE.format(name=setup.config.name))
    sec.p(intro(results, result_sets, setup, optional, thesis))
    return sec.part()


def headline_table(setup: Setup, thesis_runs: dict | None, tuned_metrics: dict | None,
                   tuned_label: str, ctrl: str, labels: dict | None = None) -> str:
    """The headline table (Markdown): RMS e_pos per scenario, reported, with the thesis's
    gains and with the tuned gains; see :func:`section_headline`. ``thesis_runs`` None (the
    thesis does not apply) leaves out the thesis's gains; the reported column is left out
    when no scenario has a reported number."""
    labels = labels or {}
    reported = any(thesis_reported(sc) for sc in setup.scenarios) and thesis_runs is not None
    rows = []
    for sc in setup.scenarios:
        row = {"scenario": labels.get(sc.name, sc.name)}
        if reported:
            row["thesis reported"] = na_missing(thesis_reported(sc).get("rms_e_pos"))
        if thesis_runs is not None:
            row[f"Table {table_no(ctrl)} gains here"] = thesis_runs[sc.name].metrics["rms_e_pos"]
        row[f"{tuned_label} here"] = (None if tuned_metrics is None
                                      else float(tuned_metrics[sc.name]["rms_e_pos"]))
        row["peak commanded |τ|, tuned [N m]"] = (None if tuned_metrics is None
                                                  else float(tuned_metrics[sc.name]["max_abs_tau"]))
        rows.append(row)
    return md_table(pd.DataFrame(rows))


def section_headline(setup: Setup, thesis_runs: dict, tuned_metrics: dict | None,
                     tuned_label: str, ctrl: str, runs: pd.DataFrame | None,
                     thesis_fitness: dict, metrics: dict | None = None, *,
                     labels: dict | None = None) -> Part:
    """The headline: RMS e_pos per scenario (reported, thesis gains, tuned gains), and the
    median best fitness per controller.

    Parameters
    ----------
    thesis_runs : {scenario: SimResult} — the thesis's gains of ``ctrl``, simulated here
    tuned_metrics : {scenario: metrics.parquet row} of the best tuned run, or None
    runs : labelled runs (:func:`pipeline.report.results.labelled_runs`), or None
    thesis_fitness : {label: (fitness, diverged)} of the thesis's gains
    metrics : {experiment: its fitness metric}; the medians of two metrics are listed apart
    """
    sec = Section(scenario_labels=labels or {})
    sec.h(2, "Headline: RMS e_pos [m] per scenario")
    sec.parts.append(headline_table(setup, thesis_runs, tuned_metrics, tuned_label, ctrl,
                                    labels))
    if runs is not None:
        parts = {}  # {fitness metric: [text per label]}
        for label, sub in runs.groupby("label", sort=False):
            f = sub["best_fitness"].to_numpy(dtype=float)
            median = fmt_fitness(float(np.median(f)),
                                 quantile_diverged(f, sub["best_diverged"], 0.5))
            m = (metrics or {}).get(sub["_exp"].iloc[0]) if "_exp" in sub else None
            text = f"{label}: {median}"
            if label in thesis_fitness:
                text += f" (thesis gains: {fmt_fitness(*thesis_fitness[label])})"
            parts.setdefault(m, []).append(text)
        if len(parts) == 1:
            sec.p("Median best fitness over seeds: " + "; ".join(*parts.values()) + ".")
        else:  # never two metrics in one list: an ITAE sum and an RMS sum do not compare
            sec.p("Median best fitness over seeds, per fitness metric: " + " ".join(
                f"Σ {m.upper()} [{METRIC_UNITS.get(m, '-')}]: " + "; ".join(texts) + "."
                for m, texts in parts.items()))
    return sec.part()


def headline_md(table: str) -> str:
    """The headline table for the project's top-level README.md: its link is relative to the
    repository root (where it is pasted), not to report/ where this file is written."""
    return ("<!-- written by `twmr report` to be pasted into the top-level README.md: the link "
            "below is relative to the repository root, so it does not resolve from report/ "
            "itself -->\n"
            "Headline of [report/README.md](report/README.md): RMS position error [m] per "
            "scenario\n\n" + table)
