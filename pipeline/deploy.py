"""The deployability verdict of an experiment's ``[deploy]`` table
(:class:`pipeline.config.DeploySettings`), from the tables ``twmr tune`` and ``twmr
robustness`` wrote. It tunes and simulates nothing.

Each controller's chosen run (:mod:`pipeline.study.selection`, the runs table's ``chosen``)
is measured against every bound of ``[deploy]``:

- on the held-out robustness draws (robustness.parquet, the chosen run's rows) of each
  ``deploy.conditions`` entry: the success share (``min_success``); on the first condition
  also the median and the largest chattering Σ|Δω_c| [rad/s] per draw-scenario
  (``max_median_chattering``, ``max_chattering``) and the median and the largest share of
  the samples at the torque limit (``max_median_sat_share``, ``max_sat_share``);
- on the ``[[validation]]`` scenarios (validation.parquet): the success share
  (``min_validation``).

A criterion that the tables cannot measure (no robustness table, no sensor-noise rows, no
validation set) is *not met*: a controller is deployable only on measured evidence. The best
deployable controller is the one with the lowest median ``deploy.rank_by`` on the first
condition's draw-scenarios (ties: the experiment's controller order).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core.metrics import sat_share

from .config import Experiment
from .robustness import OUT_FILE, condition_label, load_picks, load_runs, stale_reason
from .study import selection
from .tableset import read_tables

__all__ = ["CONDITION_FLAGS", "best", "deployable", "judge", "judge_folder", "verdict_lines"]

# deploy.conditions -> (saturation, disturbed, noisy) of the robustness table
CONDITION_FLAGS = {"saturated+disturbed": (True, True, False),
                   "saturated+disturbed+noise": (True, True, True)}
VERDICT_COLUMNS = ("controller", "run", "criterion", "set", "value", "bound", "passed")


def _rows_of(table: pd.DataFrame | None, run_id: str, condition: str) -> pd.DataFrame | None:
    """The robustness rows of one run under one ``deploy.conditions`` entry (None: none)."""
    if table is None:
        return None
    sat, dist, noisy = CONDITION_FLAGS[condition]
    sub = table[(table.run_id == run_id) & (table.saturation == sat)
                & (table.disturbed == dist)]
    has_noisy = "noisy" in sub.columns
    sub = sub[sub.noisy == noisy] if has_noisy else (sub if not noisy else sub.iloc[:0])
    return sub if len(sub) else None


def _values(sub: pd.DataFrame, metric: str) -> np.ndarray:
    """One metric of table rows, a table column or the derived ``sat_share``."""
    if metric == "sat_share":
        return sat_share(sub.saturated_samples, sub.n_samples)
    return sub[metric].to_numpy(float)


def judge(exp: Experiment, chosen: dict, robustness: pd.DataFrame | None,
          validation: pd.DataFrame | None) -> pd.DataFrame:
    """Every criterion of ``exp.deploy`` for each controller's chosen run.

    Parameters
    ----------
    exp : Experiment — with ``deploy``
    chosen : {controller: run_id} — :func:`pipeline.study.selection.chosen_run_ids`
    robustness : DataFrame or None — a robustness table (``twmr robustness``)
    validation : DataFrame or None — the validation table (``[[validation]]``)

    Returns
    -------
    DataFrame — columns :data:`VERDICT_COLUMNS`: one row per controller and criterion; value
    NaN (and passed False) where the tables do not measure it
    """
    dep = exp.deploy
    if dep is None:
        raise ValueError(f"experiment {exp.name} has no [deploy] table")
    rows = []
    for c, rid in chosen.items():
        def add(criterion, where, value, bound, ok, c=c, rid=rid):
            rows.append({"controller": c, "run": rid, "criterion": criterion, "set": where,
                         "value": float(value), "bound": float(bound),
                         "passed": bool(ok) and bool(np.isfinite(value))})

        for i, cond in enumerate(dep.conditions):
            sub = _rows_of(robustness, rid, cond)
            where = condition_label(*CONDITION_FLAGS[cond])
            share = np.nan if sub is None else float(sub.success.mean())
            add("success share >=", where, share, dep.min_success, share >= dep.min_success)
            if i:
                continue
            for metric, stat, bound in (
                    ("chattering", "median", dep.max_median_chattering),
                    ("chattering", "max", dep.max_chattering),
                    ("sat_share", "median", dep.max_median_sat_share),
                    ("sat_share", "max", dep.max_sat_share)):
                if sub is None:
                    v = np.nan
                else:
                    x = _values(sub, metric)
                    v = float(np.median(x) if stat == "median" else np.max(x))
                add(f"{stat} {metric} <=", where, v, bound, v <= bound)
        val = None if validation is None else validation[validation.run_id == rid]
        share = np.nan if val is None or val.empty else float(val.success.mean())
        add("success share >=", "validation", share, dep.min_validation,
            share >= dep.min_validation)
    return pd.DataFrame(rows, columns=list(VERDICT_COLUMNS))


def verdict_lines(verdict: pd.DataFrame, best_controller) -> list:
    """The verdict in plain lines (``twmr robustness`` prints them): each controller with
    DEPLOYABLE or the criteria it fails, then the best one."""
    out = []
    for c, sub in verdict.groupby("controller", sort=False):
        fail = sub[~sub.passed]
        why = "; ".join(f"{r.criterion} {r.bound:g} on {r.set} "
                        f"({'not measured' if np.isnan(r.value) else f'{r.value:.4g}'})"
                        for r in fail.itertuples())
        out.append(f"{c} ({sub.run.iloc[0]}): " + ("DEPLOYABLE" if fail.empty else
                                                   f"fails {why}"))
    out.append(f"best deployable: {best_controller or 'none'}")
    return out


def deployable(verdict: pd.DataFrame) -> list:
    """The controllers of a :func:`judge` table that pass every criterion, in its order."""
    ok = verdict.groupby("controller", sort=False).passed.all()
    return [c for c in ok.index if ok[c]]


def best(exp: Experiment, verdict: pd.DataFrame, robustness: pd.DataFrame | None):
    """The best deployable controller: the lowest median ``deploy.rank_by`` over its chosen
    run's draw-scenarios of the first ``deploy.conditions`` entry; None when none is
    deployable."""
    cands = deployable(verdict)
    if not cands:
        return None
    runs = verdict.drop_duplicates("controller").set_index("controller").run
    cond = exp.deploy.conditions[0]

    def score(c):
        return float(np.median(_values(_rows_of(robustness, runs[c], cond), exp.deploy.rank_by)))

    return min(cands, key=score)


def judge_folder(folder: str | Path, exp: Experiment | None = None) -> tuple:
    """The verdict of an experiment's results folder: (exp, :func:`judge` table, best
    controller or None); (exp, None, None) when the experiment has no ``[deploy]``. ``exp``
    defaults to the one stored with the tables."""
    folder = Path(folder)
    stored, runs = load_runs(folder)
    exp = stored if exp is None else exp
    if exp.deploy is None:
        return exp, None, None
    if "chosen" not in runs.columns:
        evaluations = read_tables(folder, ("evaluations",))["evaluations"]
        runs = selection.with_run_scores(runs, evaluations)
    chosen = (dict(zip(runs.controller[runs.chosen], runs.run_id[runs.chosen], strict=True))
              if "chosen" in runs.columns
              else selection.chosen_run_ids(exp, runs, load_picks(folder)))
    # a table of gains the runs no longer hold judges nothing: its criteria are 'not measured'
    current = (folder / OUT_FILE).exists() and stale_reason(folder / OUT_FILE) is None
    rob = pd.read_parquet(folder / OUT_FILE) if current else None
    val = (read_tables(folder, ("validation",))["validation"]
           if (folder / "validation.parquet").exists() else None)
    verdict = judge(exp, chosen, rob, val)
    return exp, verdict, best(exp, verdict, rob)
