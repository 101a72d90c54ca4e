"""Monte Carlo robustness of tuned gains: every run's best gains on perturbed robots (the
library behind ``twmr robustness``; the study is described in :mod:`pipeline.cli.robustness`).

:func:`run_study` reads a results folder, runs :func:`study` and writes robustness.parquet;
:func:`summarize` condenses the table per controller and condition.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from twmr_core import GENE_NAMES, METRIC_NAMES, evaluate_batch, pack_scenarios
from twmr_core.metrics import sat_share

from .backends import STUDY_BACKENDS, check_execution
from .config import ConfigError, Experiment, experiment_from_dict, parse_toml
from .errors import UserError
from .resources import check_seed, check_study_memory
from .runpool import RunPool
from .storage import provenance, write_table
from .study import selection
from .study.objective import fitness_of_gains
from .study.scenarios import (
    Condition,
    robustness_conditions,
    robustness_draws,
    robustness_plants,
    seed_plan,
)
from .tables import DRAW_FIELDS, ROBUSTNESS_COLUMNS, TABLES, run_id, with_dtypes
from .tableset import check_current, read_manifest, read_tables, table_meta
from .writer import experiment_folder, output_file, writing

RUNS_FILE = "runs.parquet"
OUT_FILE = "robustness.parquet"
SUCCESS_TOL = 0.05  # [m]
CHUNK_DRAWS = 8     # draws per task: about 1 s of kernel time per controller with 5 runs


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------


def load_picks(results_dir: str | Path) -> pd.DataFrame | None:
    """The final_pick table of a results folder (:mod:`pipeline.study.final_pick`), or None
    when the tune had no ``[final_pick]``."""
    if not (Path(results_dir) / "final_pick.parquet").exists():
        return None
    return read_tables(results_dir, ("final_pick",))["final_pick"]


def load_runs(results_dir: str | Path) -> tuple[Experiment, pd.DataFrame]:
    """The experiment (from runs.parquet's metadata) and the runs table of a results folder.

    Raises
    ------
    UserError — if the folder, the file, its config or a needed column is missing
    """
    results_dir = Path(results_dir)
    path = results_dir / RUNS_FILE
    if not results_dir.is_dir():
        raise UserError(f"{results_dir}: no such results folder")
    check_current(results_dir)  # a broken commit point is named, not read as no tables
    if not path.exists():
        inside = sorted(p.parent for p in results_dir.glob(f"*/{RUNS_FILE}"))
        if inside:
            raise UserError(f"{results_dir} holds no {RUNS_FILE} but experiment folders: "
                            f"{', '.join(map(str, inside))}; give one of them to --results")
        raise UserError(f"{path}: no such file (run 'twmr tune' first)")
    # the whole table set is checked against its manifest; an older folder's runs.parquet alone
    check = TABLES if read_manifest(results_dir) is not None else ("runs",)
    runs = read_tables(results_dir, ("runs",), check=check)["runs"]
    meta = table_meta(results_dir)
    config = meta.get("config")
    if not isinstance(config, dict):
        raise UserError(f"{path}: no experiment config in its metadata")
    try:
        exp = experiment_from_dict(config, str(path))
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    for col in ("controller", "seed"):
        if col not in runs.columns:
            raise UserError(f"{path}: no column {col!r}")
    if runs.empty:
        raise UserError(f"{path}: has no runs")
    if "run_id" not in runs.columns:
        runs = runs.assign(run_id=[run_id(c, s) for c, s in zip(runs.controller, runs.seed,
                                                                strict=True)])
    for c in runs.controller.unique():
        if c not in GENE_NAMES:
            raise UserError(f"{path}: unknown controller {c!r}")
        missing = [g for g in GENE_NAMES[c] if g not in runs.columns]
        if missing:
            raise UserError(f"{path}: no gene column {missing[0]!r} for {c}")
        genes = runs.loc[runs.controller == c, list(GENE_NAMES[c])].to_numpy(float)
        if not np.all(np.isfinite(genes)):
            raise UserError(f"{path}: {c} has a non-finite gene")
    return exp, runs.reset_index(drop=True)


def apply_stress(exp: Experiment, path: str | Path) -> Experiment:
    """``exp`` with the [uncertainty], [disturbance] and [noise] of a stress TOML file."""
    p = Path(path)
    try:
        d = parse_toml(p.read_bytes(), path)
    except FileNotFoundError:
        raise UserError(f"{path}: no such stress file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    allowed = ("uncertainty", "disturbance", "noise")
    unknown = [k for k in d if k not in allowed]
    if unknown:
        raise UserError(f"{path}: unknown key {unknown[0]} (allowed: {', '.join(allowed)})")
    try:
        return experiment_from_dict({**exp.to_dict(), **d}, str(path))
    except ConfigError as exc:
        raise UserError(str(exc)) from None


def actuator(plant, saturated: bool):
    """The plant of a saturation condition: an ideal torque source, or the experiment's limits
    (wheel-torque saturation at its tau_max, and its motor model if it has one)."""
    if saturated:
        return plant.replace(saturation=True)
    return plant.replace(saturation=False, motor=False)


def nominal_fitness(exp: Experiment, controller: str, genes: np.ndarray,
                    with_violation: bool = False):
    """The GA's fitness of each gene row on the experiment's own fitness scenarios (n,), and
    with ``with_violation`` also its constraint violation (n,) (0 without constraints):
    :func:`pipeline.study.objective.fitness_of_gains`."""
    ev = fitness_of_gains(exp, controller, genes)
    return (ev.fitness, ev.violation) if with_violation else ev.fitness


# --------------------------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------------------------


def _chosen(exp: Experiment, sub: pd.DataFrame, genes: np.ndarray, picks) -> tuple:
    """Position in ``sub`` (one controller's runs) of its chosen run, and each run's fitness
    on the experiment's fitness scenarios (n,).

    The chosen run is the runs table's ``chosen`` (:mod:`pipeline.study.selection`, as in
    ``twmr tune``'s summary and the report); a table written without that column is judged by
    the same rule, on the fitness, violation and divergence recomputed here and the final
    pick's table ``picks``.
    """
    ev = fitness_of_gains(exp, sub.controller.iloc[0], genes)
    if "chosen" in sub.columns:
        return int(np.flatnonzero(sub.chosen.to_numpy(bool))[0]), ev.fitness
    scored = sub.assign(best_fitness=ev.fitness, chosen_violation=ev.violation,
                        chosen_diverged=ev.diverged)
    flags = selection.chosen_flags(exp, scored, picks)
    return int(np.flatnonzero(flags)[0]), ev.fitness


class TaskKey(NamedTuple):
    """What one task of the study evaluates: draws from ``k0`` on, under a
    :class:`pipeline.study.scenarios.Condition` (disturbance, sensor noise), with or without
    the torque limit, the runs of ``controller``."""

    k0: int
    condition: Condition
    saturation: bool
    controller: str


def _evaluate(key, controller, genes, packed, nominal, options):
    """One task (top level, picklable): metrics of a block of runs on a block of scenarios."""
    return key, evaluate_batch(controller, genes, packed, nominal, options)


def _tasks(exp, conds, genes, draws, seed, chunk):
    """Tasks in a fixed order: each chunk of draws of :func:`pipeline.study.scenarios.
    robustness_draws`, under each condition, without and with the torque limit, for each
    controller."""
    from joblib import delayed

    for k0, cond, scen in robustness_draws(exp, conds, seed, draws, chunk):
        packed = pack_scenarios(scen, exp.nominal)
        for sat in (False, True):
            pk = dataclasses.replace(packed, plants=np.stack(
                [actuator(sc.plant, sat).to_array() for sc in scen]))
            for ctrl, g in genes.items():
                yield delayed(_evaluate)(TaskKey(k0, cond, sat, ctrl), ctrl, g, pk,
                                         exp.nominal, exp.options)


class _Progress:
    """The study's progress: a tqdm bar over its tasks on a terminal; otherwise plain lines as
    the work goes, one each time another tenth of the tasks is done (done / total, elapsed),
    and one per run when the last task of its controller is done (run_id, the run's nominal
    fitness, the elapsed time then). Disabled: silent.

    Parameters
    ----------
    keys : the :class:`TaskKey` of every task
    run_info : [{'controller', 'run_id', 'run_fitness', ...}] — the runs of the study
    enabled : bool
    stream : file, optional — where to write (default: stderr)
    """

    def __init__(self, keys: list[TaskKey], run_info: list, enabled: bool, stream=None):
        from tqdm.auto import tqdm

        self.stream = sys.stderr if stream is None else stream
        self.enabled, self.t0 = enabled, time.perf_counter()
        self.left = Counter(k.controller for k in keys)
        self.total, self.n_done = len(keys), 0
        self.step = max(1, math.ceil(self.total / 10))
        self.run_info = run_info
        self.lines = enabled and not self.stream.isatty()
        self.bar = tqdm(total=len(keys), desc="robustness", unit="task", file=self.stream,
                        disable=None if enabled and not self.lines else True)

    def __enter__(self) -> _Progress:
        return self

    def __exit__(self, *exc):
        self.bar.close()

    def _print(self, text: str):
        print(f"twmr robustness: {text}, {time.perf_counter() - self.t0:.1f} s",
              file=self.stream, flush=True)

    def done(self, result):
        """Count one finished task (``(key, metrics)`` of :func:`_evaluate`); returns it."""
        key, _ = result
        ctrl = key.controller
        self.bar.update(1)
        self.left[ctrl] -= 1
        self.n_done += 1
        if not self.lines:
            return result
        if self.n_done % self.step == 0 or self.n_done == self.total:
            self._print(f"{self.n_done}/{self.total} tasks done "
                        f"({100 * self.n_done / self.total:.0f} %)")
        if self.left[ctrl] == 0:
            for r in (r for r in self.run_info if r["controller"] == ctrl):
                self._print(f"{r['run_id']} done: run fitness {r['run_fitness']:.6g}")
        return result


def study(exp: Experiment, runs: pd.DataFrame, draws: int, seed: int, n_jobs: int = 1,
          backend: str = "threading", success_tol: float = SUCCESS_TOL,
          only_best: bool = False, chunk: int = CHUNK_DRAWS,
          progress: bool = False, picks: pd.DataFrame | None = None,
          noise: bool = False, scheduler: str | None = None) -> pd.DataFrame:
    """Run the Monte Carlo study (described in :mod:`pipeline.cli.robustness`) and return its table.

    Parameters
    ----------
    exp : Experiment — supplies scenarios, nominal model, plant, options, [uncertainty],
        [disturbance], [noise]
    runs : DataFrame — columns controller, seed, run_id and each controller's genes
    draws : int >= 1 — perturbed robots
    seed : int >= 0
    n_jobs : int >= 1; backend : 'threading', 'loky' or 'dask' (``scheduler``: the cluster's
        address; one task per block of draws) — the result does not depend on them
    success_tol : float — final e_pos threshold of success [m]
    only_best : bool — evaluate only each controller's chosen run (``is_best``: the tune's
        final pick, else the best by Deb's rules on the tuning fitness)
    chunk : int — draws per task
    progress : bool — a progress bar on a terminal; else plain lines on stderr (every tenth
        of the tasks, then one per run; see :class:`_Progress`)
    picks : DataFrame, optional — the tune's final_pick table (:func:`load_picks`): its
        chosen runs are the ``is_best`` ones
    noise : bool — add the sensor-noise condition (disturbed and ``noisy``: the disturbance
        with :data:`pipeline.study.scenarios.STUDY_NOISE`); its rows are extra, the others'
        are the same with or without it

    Returns
    -------
    DataFrame — one row per run x saturation x condition (disturbed, noisy) x draw x
    scenario, sorted in that order
    """
    from joblib import Parallel

    if backend not in STUDY_BACKENDS:
        raise UserError(f"unknown backend {backend!r}; choose one of "
                        f"{', '.join(STUDY_BACKENDS)}")
    check_execution(n_jobs, backend, scheduler)
    if not (math.isfinite(success_tol) and success_tol > 0):
        raise UserError(f"success_tol must be a finite number > 0, got {success_tol!r}")
    ctrl_order = [c for c in exp.controllers if c in set(runs.controller)]
    ctrl_order += [c for c in runs.controller.unique() if c not in ctrl_order]
    run_info = []
    genes = {}
    for c in ctrl_order:
        sub = runs[runs.controller == c]
        g = np.ascontiguousarray(sub[list(GENE_NAMES[c])].to_numpy(float))
        best, fit = _chosen(exp, sub, g, picks)
        keep = [best] if only_best else list(range(len(sub)))
        genes[c] = g[keep]
        for j in keep:
            row = sub.iloc[j]
            run_info.append({"controller": c, "run_id": row.run_id, "seed": row.seed,
                             "is_best": j == best, "run_fitness": float(fit[j])})
    conds = robustness_conditions(exp, noise)
    n_base = len(exp.scenarios)
    built = [s.build() for s in exp.scenarios]
    names, labels = [sc.name for sc in built], [sc.label for sc in built]
    draw_tab = pd.DataFrame([d.as_dict() for d in robustness_plants(exp, seed, draws)]
                            ).set_index("draw")

    tasks = list(_tasks(exp, conds, genes, draws, seed, chunk))
    keys = [args[0] for _, args, _ in tasks]
    if backend == "dask":
        with (RunPool(n_jobs, backend, scheduler) as pool,
              _Progress(keys, run_info, enabled=progress) as bar):
            futures = [pool.submit(f, *a) for f, a, _ in tasks]
            results = [bar.done(r) for r in pool.in_order(futures)]
    else:
        if n_jobs == 1:
            done = (f(*a, **kw) for f, a, kw in tasks)
        else:
            done = Parallel(n_jobs=n_jobs, backend=backend, return_as="generator")(tasks)
        with _Progress(keys, run_info, enabled=progress) as bar:
            results = [bar.done(r) for r in done]

    info = {c: [r for r in run_info if r["controller"] == c] for c in ctrl_order}
    frames = []
    for (k0, cond, sat, ctrl), met in results:
        n_scen = met.shape[1]
        k = k0 + np.arange(n_scen) // n_base
        b = np.arange(n_scen) % n_base
        for i, ri in enumerate(info[ctrl]):
            df = pd.DataFrame(met[i], columns=list(METRIC_NAMES))
            df.insert(0, "scenario_label", [labels[j] for j in b])
            df.insert(0, "scenario", [names[j] for j in b])
            df.insert(0, "scenario_index", b)
            df.insert(0, "draw", k)
            df.insert(0, "noisy", cond.noisy)
            df.insert(0, "disturbed", cond.disturbed)
            df.insert(0, "saturation", sat)
            for key in reversed(("controller", "run_id", "seed", "is_best", "run_fitness")):
                df.insert(0, key, ri[key])
            frames.append(df)
    out = pd.concat(frames, ignore_index=True)
    for f in DRAW_FIELDS:
        out[f] = draw_tab[f].to_numpy()[out["draw"].to_numpy()]
    out["diverged"] = out["diverged"] != 0
    out["success"] = (out["final_e_pos"] < success_tol) & ~out["diverged"]
    order = {c: i for i, c in enumerate(ctrl_order)}
    run_pos = {(r["controller"], r["run_id"]): i for i, r in enumerate(run_info)}
    out["_r"] = [run_pos[(c, r)] for c, r in zip(out.controller, out.run_id, strict=True)]
    out["_c"] = out.controller.map(order)
    out = out.sort_values(["_c", "_r", "saturation", "disturbed", "noisy", "draw",
                           "scenario_index"], kind="stable")
    out = out.drop(columns=["_c", "_r"]).reset_index(drop=True)
    return with_dtypes(out[list(ROBUSTNESS_COLUMNS)])


def without_noise(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of the four ideal/saturated x quiet/disturbed conditions: ``table`` without
    the sensor-noise condition's (a table written before that condition has none)."""
    if "noisy" not in table.columns:
        return table
    return table[~table.noisy.astype(bool)].reset_index(drop=True)


def condition_label(saturation: bool, disturbed: bool, noisy: bool = False) -> str:
    """A condition's name in words, as the report and the deploy verdict write it."""
    return (("saturated" if saturation else "ideal actuator")
            + (" + disturbance" if disturbed else "") + (" + sensor noise" if noisy else ""))


def summarize(table: pd.DataFrame, best_only: bool = True) -> pd.DataFrame:
    """Per controller and condition: runs, samples, success rate, divergence rate, the
    median and 90th percentile of RMS e_pos [m] and max |tau| [N m] (commanded), and the
    median chattering [rad/s] and share of the samples at the torque limit (sat_share [-]);
    with the sensor-noise condition in the table (``noisy`` rows) a ``noisy`` column keeps it
    apart."""
    t = table[table.is_best] if best_only else table
    t = t.assign(sat_share=sat_share(t.saturated_samples, t.n_samples))
    keys = ["controller", "saturation", "disturbed"]
    if "noisy" in t.columns and t.noisy.any():
        keys.append("noisy")
    g = t.groupby(keys, sort=False)
    out = g.agg(n=("success", "size"), success_rate=("success", "mean"),
                diverged_rate=("diverged", "mean"),
                median_rms_e_pos=("rms_e_pos", "median"),
                p90_rms_e_pos=("rms_e_pos", lambda x: float(np.quantile(x, 0.9))),
                median_max_abs_tau=("max_abs_tau", "median"),
                p90_max_abs_tau=("max_abs_tau", lambda x: float(np.quantile(x, 0.9))),
                median_chattering=("chattering", "median"),
                median_sat_share=("sat_share", "median"))
    return out.reset_index()


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def run_study(results: str | Path, *, draws: int = 200, seed: int | None = None,
              n_jobs: int = 2, backend: str = "threading", runs: str = "all",
              success_tol: float | None = None, stress: str | Path | None = None,
              out: str | Path | None = None, progress: bool = False,
              wait: bool = False, noise: bool | None = None, scheduler: str | None = None
              ) -> tuple[pd.DataFrame, Path, float]:
    """Run the study on a results folder and write its table (``twmr robustness``).

    Parameters
    ----------
    results : path — an experiment's results folder (with runs.parquet)
    draws : int >= 1 — perturbed robots
    seed : int >= 0, optional — seed of the draws (default: the seed plan's test seed,
        :func:`pipeline.study.scenarios.seed_plan`)
    n_jobs, backend, scheduler : workers, and where they run (joblib's threading or loky, or
        a Dask cluster at ``scheduler``)
    runs : 'all' or 'best' — every run, or each controller's best
    success_tol : float > 0, optional — final e_pos threshold of success [m] (default:
        :data:`SUCCESS_TOL`)
    stress : path, optional — TOML replacing [uncertainty], [disturbance] and/or [noise]
    out : path, optional — the table (default: <results>/robustness.parquet)
    progress : bool — show progress on stderr (see :class:`_Progress`)
    wait : bool — wait for another process that holds the results folder (a tune or another
        study, :mod:`pipeline.lock`) instead of failing at once
    noise : bool, optional — add the sensor-noise condition (:func:`study`); default: when
        the experiment's ``[deploy]`` judges it (``deploy.conditions``), else not, so that an
        experiment without it gets the four conditions it always had

    Returns
    -------
    (table, path written, elapsed [s])

    Raises
    ------
    UserError — on a bad argument or an unreadable results folder, naming the option
    """
    if draws < 1:
        raise UserError(f"--draws must be an integer >= 1, got {draws}")
    if seed is not None and seed < 0:
        raise UserError(f"--seed must be an integer >= 0, got {seed}")
    if seed is not None:
        check_seed(seed, "--seed")
    check_execution(n_jobs, backend, scheduler)
    success_tol = SUCCESS_TOL if success_tol is None else success_tol
    if not (math.isfinite(success_tol) and success_tol > 0):
        raise UserError(f"--success-tol must be a finite number > 0, got {success_tol}")
    results = experiment_folder(results, "--results")
    out = output_file(out, "--out", "the study's table") if out else None
    if not Path(results).is_dir():
        raise UserError(f"{results}: no such results folder")
    with writing(results, "robustness", wait=wait):
        runs_mode = runs
        exp, runs = load_runs(results)
        if "finished" in runs.columns and not runs.finished.all():
            print(f"twmr robustness: note: {int((~runs.finished).sum())} run(s) did not "
                  "finish all generations; their best-so-far gains are evaluated",
                  file=sys.stderr)
        if stress:
            exp = apply_stress(exp, stress)
        plan = seed_plan(exp)
        seed = plan.test if seed is None else seed
        if exp.fitness.robust != "none" and seed == plan.tuning:
            print(f"twmr robustness: note: seed {seed} is the GA's fitness.draw_seed: the "
                  f"first {exp.fitness.draws} draws are the ones the gains were tuned on",
                  file=sys.stderr)
        if exp.final_pick.active and seed == plan.pick:
            print(f"twmr robustness: note: seed {seed} is the experiment's "
                  "final_pick.draw_seed: the test plants may be those the gains were "
                  "picked on", file=sys.stderr)
        if noise is None:
            noise = needs_noise(exp)
        out_path = Path(out) if out else Path(results) / OUT_FILE
        n_runs = runs.controller.nunique() if runs_mode == "best" else len(runs)
        rows = check_study_memory(n_runs, draws, [s.n + 1 for s in exp.scenarios],
                                  len(ROBUSTNESS_COLUMNS), "--draws")
        if progress:
            print(f"twmr robustness: {n_runs} runs x {6 if noise else 4} conditions x "
                  f"{draws} draws x "
                  f"{len(exp.scenarios)} scenarios = {rows:,} rows, into {out_path}",
                  file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        table = study(exp, runs, draws, seed, n_jobs=n_jobs, backend=backend,
                      success_tol=success_tol, only_best=runs_mode == "best", progress=progress,
                      picks=load_picks(results), noise=noise, scheduler=scheduler)
        elapsed = time.perf_counter() - t0
        conds = robustness_conditions(exp, noise)
        extra = ({"noise_condition": {"noise": conds[Condition(True, True)].noise.as_dict()}}
                 if noise else {})
        meta = provenance(exp.to_dict(), robustness={
            "draws": draws, "seed": seed, "runs": runs_mode, "success_tol": success_tol,
            "stress": stress, "results": str(results),
            "disturbed_condition": {"disturbance": conds[Condition(True)].disturbance.as_dict(),
                                    "noise": conds[Condition(True)].noise.as_dict()},
            **extra,
            "saturation_condition": {"tau_max": exp.plant.tau_max, "motor": exp.plant.motor},
            "gains": _gains_meta(runs),
            "elapsed_s": round(elapsed, 3), "n_jobs": n_jobs, "backend": backend},
            seed_plan={**plan.as_dict(), "test": seed})
        write_table(table, out_path, meta)
        return table, out_path, elapsed


def needs_noise(exp: Experiment) -> bool:
    """Whether the experiment's ``[deploy]`` judges the sensor-noise condition."""
    return exp.deploy is not None and any("noise" in c for c in exp.deploy.conditions)


def _gains_meta(runs: pd.DataFrame) -> dict:
    out = {}
    for _, r in runs.iterrows():
        out[str(r.run_id)] = {"controller": r.controller,
                              "genes": [float(r[g]) for g in GENE_NAMES[r.controller]]}
    return out


def stale_reason(path: str | Path) -> str | None:
    """Why the robustness table at ``path`` no longer describes the runs of the results folder
    it sits in (their tune ran again since, or went on with --resume), or None when it does:
    every run it scored still holds the gains it scored (bit for bit, from the table's
    metadata), and each controller's chosen run is among them. A table without the gains in
    its metadata, or a folder whose runs cannot be read, is left to the code that reads it."""
    import json

    import pyarrow.parquet as pq

    path = Path(path)
    try:
        meta = json.loads((pq.read_schema(path).metadata or {}).get(b"twmr", b"{}"))
        runs = read_tables(path.parent, ("runs",))["runs"].set_index("run_id")
    except Exception:  # noqa: BLE001 - unreadable: the section that reads it says so
        return None
    gains = (meta.get("robustness") or {}).get("gains")
    if not gains:
        return None
    gone = [rid for rid in gains if rid not in runs.index]
    if gone:
        return f"it scored run {gone[0]}, which the runs table no longer holds"
    now = _gains_meta(runs.loc[list(gains)].reset_index())  # as run_study recorded them
    changed = [rid for rid in gains if now[rid] != gains[rid]]
    if changed:
        return f"the gains of run {changed[0]} changed since it was computed"
    for c, sub in runs.groupby("controller", sort=False) if "chosen" in runs else ():
        picked = sub.index[sub["chosen"].astype(bool)]
        if len(picked) and picked[0] not in gains:
            return f"{c}'s chosen run, {picked[0]}, is not among the runs it scored"
    return None
