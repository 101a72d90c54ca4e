"""Tune controller gains over an experiment: one run of its algorithm per controller and seed,
then the tables (the library behind ``twmr tune``; see :mod:`pipeline.cli.tune`).

:func:`tune_experiment` takes a validated :class:`pipeline.config.Experiment` and writes under
``out/<experiment>/`` the tables of :mod:`pipeline.tables` (runs, generations, evaluations,
metrics, trajectories) and one checkpoint per run; :func:`summary` is the closing text.
Each run is :func:`pipeline.api.minimize` of the registry's algorithm for ``exp.ga.algorithm``
(:mod:`pipeline.study.algorithms`), with a :class:`pipeline.api.Checkpoint` per run and a
progress bar as its callbacks; this module adds the tables, the folder's lock and the summary.
The runs of a batch go side by side on the workers (:mod:`pipeline.runpool`): each computes
its run and that run's table rows, encoded as Parquet parts (:func:`_tune_one`, writing only
its own checkpoint and its parts' staged files), and this process commits them, one run at a
time in the batch's order, through the table set's one writer
(:class:`pipeline.tableset.TableWriter`), which then only renames the parts into place.
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import nullcontext
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core.params import DEFAULT_GAINS, GENE_NAMES, thesis_robot

from .api import Checkpoint, Problem, Progress, minimize
from .backends import check_execution
from .config import Experiment
from .errors import UserError
from .parallel import BatchEvaluator
from .replay import metric_row, simulate_on, trajectory_frame
from .resources import check_run_memory
from .runpool import RunPool, StopWhenSet, split_jobs
from .storage import provenance, remove_stale_temporaries
from .study import final_pick, selection
from .study.algorithms import get_algorithm
from .study.loop import Callback, check_identity
from .study.objective import ExperimentFitness, fitness_of_gains
from .study.problem import run_key
from .study.scenarios import (
    fitness_scenarios,
    nominal_scenarios,
    pick_scenarios,
    seed_plan,
    validation_scenarios,
)
from .study.shared import Shared
from .study.state import RunState, load_checkpoint, write_checkpoint
from .tables import (
    ALL_GENES,
    EVALUATIONS_COLUMNS,
    FINAL_PICK_COLUMNS,
    GA_COLUMNS,
    GENERATIONS_COLUMNS,
    TABLES,
    experiment_tables,
    run_id,
    with_dtypes,
)
from .tableset import (
    TableWriter,
    encode_parts,
    remove_old_snapshots,
    repair_current,
)
from .writer import check_tune_folder, refuse_snapshot, writing

# --------------------------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------------------------


@dataclass
class TuneResult:
    """What :func:`tune_experiment` produced: the run states, the tables and where they are."""

    experiment: Experiment
    out_dir: Path
    runs: dict = field(default_factory=dict)          # run_id -> RunState
    tables: dict = field(default_factory=dict)        # name -> DataFrame
    reference_fitness: dict = field(default_factory=dict)   # controller -> fitness
    reference_diverged: dict = field(default_factory=dict)  # controller -> bool
    wall_s: float = 0.0


def _gene_row(controller: str, genes) -> dict:
    row = dict.fromkeys(ALL_GENES, np.nan)
    row.update(zip(GENE_NAMES[controller], (float(g) for g in genes), strict=True))
    return row


def _metric_rows(exp: Experiment, rid: str, res: RunState, scenarios: list,
                 trajectories: bool) -> tuple:
    """The metrics rows (and, with ``trajectories``, the logged time series) of the run's
    chosen gains on ``scenarios``, each simulated by the reference kernel
    (:func:`pipeline.replay.simulate_on`, as ``twmr simulate --gains-from`` replays them)."""
    met_rows, trajs = [], []
    for sc, sim in zip(scenarios, simulate_on(exp, res.controller, res.chosen_genes, scenarios),
                       strict=True):
        met_rows.append({"run_id": rid, "controller": res.controller, "seed": res.seed,
                         **metric_row(sc, sim)})
        if trajectories:
            trajs.append(trajectory_frame(sc, sim, rid, res.controller))
    return pd.DataFrame(met_rows), trajs


def _run_tables(exp: Experiment, rid: str, res: RunState, scenarios: list,
                held_out: list, picked: pd.DataFrame | None = None) -> dict:
    """The rows one run contributes to each table (``held_out``: the validation scenarios;
    ``picked``: the final pick's candidates, :func:`pipeline.study.final_pick.select`)."""
    ga = exp.ga.as_dict()
    pick = selection.chosen_candidate(res)
    run = {"run_id": rid, "experiment": exp.name, "controller": res.controller,
           "seed": res.seed, "config_hash": exp.config_hash(), "algorithm": res.algorithm,
           **{k: ga[k] for k in GA_COLUMNS}, "best_fitness": pick.fitness,
           **_gene_row(res.controller, pick.genes), "n_evaluations": res.n_evaluations,
           "generations_done": res.gen, "wall_s": res.wall_s, "finished": res.finished,
           "chosen_violation": pick.violation, "chosen_diverged": pick.diverged,
           "chosen": False}  # set across the controller's runs by _mark_chosen
    gens = pd.DataFrame(list(res.logbook))
    if "hypervolume" not in gens.columns:
        gens["hypervolume"] = np.nan
    gens.insert(0, "controller", res.controller)
    gens.insert(0, "run_id", rid)
    gen, genes, fit, div = res.evaluations()
    names = GENE_NAMES[res.controller]
    ev = pd.DataFrame({"run_id": rid, "gen": gen.astype(np.int64)})
    for g in ALL_GENES:
        ev[g] = genes[:, names.index(g)] if g in names else np.nan
    ev["fitness"], ev["diverged"], ev["violation"] = fit, div.astype(bool), res.violations()

    metrics, trajs = _metric_rows(exp, rid, res, scenarios, trajectories=True)
    out = {"runs": pd.DataFrame([run]), "generations": gens[list(GENERATIONS_COLUMNS)],
           "evaluations": ev[list(EVALUATIONS_COLUMNS)], "metrics": metrics,
           "trajectories": pd.concat(trajs, ignore_index=True)}
    spec = get_algorithm(res.algorithm)
    if spec.pareto:  # the algorithm's module makes the table of its front
        pareto = spec.load().pareto_table(res, exp.fitness.objective_names,
                                          GENE_NAMES[res.controller], rid)
        for g in ALL_GENES:
            if g not in pareto.columns:
                pareto[g] = np.nan
        out["pareto"] = pareto
    if held_out:
        val, _ = _metric_rows(exp, rid, res, held_out, trajectories=False)
        from .robustness import SUCCESS_TOL  # the robustness study's tolerance, not its code

        val["success"] = (val["final_e_pos"] < SUCCESS_TOL) & ~val["diverged"].astype(bool)
        out["validation"] = val
    if exp.final_pick.active:  # an unfinished run has no pick yet: no rows
        picked = pd.DataFrame(columns=FINAL_PICK_COLUMNS) if picked is None else picked
        for g in ALL_GENES:
            picked[g] = (genes[picked.evaluation.to_numpy(np.int64), names.index(g)]
                         if g in names else np.nan)
        out["final_pick"] = picked
    return out


def _typed(frames: dict, tables: dict) -> dict:
    """One run's tables in their columns' order and the registry's dtypes (:mod:`pipeline.tables`),
    so that every run's part of a table has one schema."""
    return {name: with_dtypes(frames[name][list(cols)]) for name, cols in tables.items()}


def _assemble(parts: list, names) -> dict:
    """The tables of several runs, concatenated in run order."""
    return {name: pd.concat([p[name] for p in parts], ignore_index=True) for name in names}


def reference_fitness(exp: Experiment, controller: str, evaluator) -> tuple[float, bool]:
    """Fitness of the thesis's own gains (Table 5.2 AFSMC, 5.1 SMC; Kanayama: the textbook
    start of DEFAULT_GAINS) on the experiment's fitness scenarios
    (:func:`pipeline.study.objective.fitness_of_gains`), and whether some scenario diverged."""
    ev = fitness_of_gains(exp, controller, DEFAULT_GAINS[controller], evaluator)
    return float(ev.fitness[0]), bool(ev.diverged[0])


def _mark_chosen(exp: Experiment, parts: list, controller: str) -> dict:
    """Set the ``chosen`` flag of ``controller``'s runs among ``parts`` (each run's tables, in
    run order) by :func:`pipeline.study.selection.chosen_flags`; returns {run_id: flag} of the
    runs whose flag changed, whose runs part is to be committed again."""
    mine = [p for p in parts if p["runs"].controller.iloc[0] == controller]
    runs = pd.concat([p["runs"] for p in mine], ignore_index=True)
    picks = ([p["final_pick"] for p in mine if "final_pick" in p and len(p["final_pick"])]
             if exp.final_pick.active else [])
    flags = selection.chosen_flags(exp, runs, pd.concat(picks, ignore_index=True)
                                   if picks else None)
    changed = {}
    for p, flag in zip(mine, flags, strict=True):
        if bool(p["runs"].chosen.iloc[0]) != flag:
            p["runs"] = p["runs"].assign(chosen=flag)
            changed[p["runs"].run_id.iloc[0]] = flag
    return changed


def tune_experiment(exp: Experiment, out: str | Path = "results", *, n_jobs: int = 2,
                    backend: str = "threading", scheduler: str | None = None, resume: bool = False,
                    stop_after: int | None = None, progress: bool = True,
                    force: bool = False, wait: bool = False) -> TuneResult:
    """Run ``exp``'s algorithm for every (controller, seed) and write the tables to
    ``out/<name>/``.

    Parameters
    ----------
    exp : Experiment
    out : path — results root
    n_jobs, backend, scheduler : the workers and where they run: with several runs, the runs go
        side by side (:mod:`pipeline.runpool`; on Dask one task per run) and each run's
        generations are split over what is left; one run splits its generations over all of
        them (:mod:`pipeline.parallel`). The tables do not depend on them.
    resume : bool — continue from the checkpoints in ``out/<name>/checkpoints``
    stop_after : int, optional — stop each run after this generation
    progress : bool — show a tqdm bar per run (only when stderr is a terminal)
    force : bool — tune from the start over the tables in ``out/<name>/``, another
        configuration's or this one's (by default both are refused, so that e.g. a
        ``--seeds 1`` run cannot silently replace a five-seed batch, and a stopped re-tune
        cannot leave fewer runs than the folder held; ``resume`` continues this one's)
    wait : bool — wait for another process that holds ``out/<name>/`` (see
        :mod:`pipeline.lock`) instead of failing at once

    Returns
    -------
    TuneResult
    """
    try:
        check_execution(n_jobs, backend, scheduler)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    algorithm = get_algorithm(exp.ga.algorithm).from_experiment(exp)
    for section in exp.unused_settings():
        print(f"twmr tune: warning: [{section}] is set but ga.algorithm = "
              f"{exp.ga.algorithm!r} does not read it (it changes the config hash, not the run)",
              file=sys.stderr)
    if stop_after is not None and stop_after < 0:
        raise UserError(f"--stop-after must be >= 0, got {stop_after}")

    check_run_memory(exp)
    t0 = time.perf_counter()
    out_dir = refuse_snapshot(Path(out) / exp.name, "--out")
    with writing(out_dir, "tune", wait=wait):
        if (out_dir / "checkpoints").is_dir():
            remove_stale_temporaries(out_dir / "checkpoints")
        repaired = repair_current(out_dir, TABLES) if resume or force else None
        if repaired:
            print(f"twmr tune: {repaired}", file=sys.stderr)
        remove_old_snapshots(out_dir)
        check_tune_folder(out_dir, exp, resume, force)
        return _tune_runs(exp, out_dir, algorithm, t0, n_jobs=n_jobs, backend=backend,
                          scheduler=scheduler, resume=resume, stop_after=stop_after,
                          progress=progress)


def _finished_line(rid: str, res: RunState, seconds: float) -> str:
    """The plain line of a finished run (for logs: stderr not a terminal), ``seconds`` its
    wall time."""
    state = "finished" if res.finished else f"stopped at generation {res.gen}"
    return f"twmr tune: {rid} {state}: best {res.chosen_fitness:.6g}, {seconds:.1f} s"


class _TenthLines:
    """A tqdm-like bar shared by every run of a batch that prints one plain line at each tenth
    of the batch's generations: what a log (stderr not a terminal) sees of a long tune between
    its start line and its per-run lines."""

    def __init__(self, total: int, t0: float, stream=None):
        self.total, self.t0, self.done = max(1, total), t0, 0
        self.stream = stream if stream is not None else sys.stderr
        self._tenth = 0
        self._lock = threading.Lock()  # runs side by side on threads share it

    def update(self, n: int = 1) -> None:
        with self._lock:
            self._update(n)

    def _update(self, n: int) -> None:
        self.done = min(self.total, self.done + n)
        tenth = (10 * self.done) // self.total
        if tenth > self._tenth and tenth < 10:  # the last tenth is the summary's
            self._tenth = tenth
            print(f"twmr tune: {10 * tenth} % of the generations ({self.done}/{self.total}), "
                  f"{time.perf_counter() - self.t0:.1f} s", file=self.stream, flush=True)

    def set_postfix_str(self, s: str) -> None:
        pass


@dataclass
class _RunJob:
    """What one run of a batch needs, wherever it runs (this process, a worker process, a Dask
    worker): everything picklable."""

    exp: Experiment
    algorithm: object    # the registry's algorithm object, built once for the batch
    controller: str
    seed: int
    out_dir: Path
    resume: bool
    stop_after: int | None
    n_jobs: int          # the split of each generation
    backend: str
    scheduler: str | None
    bar: bool            # a tqdm bar for the run (its process's stderr is ours)
    position: int | None = None  # the bar's line among the runs side by side
    # On a cluster the worker may not see this machine's files: the checkpoint travels with
    # the run instead (``shipped``: the state read from it here, or None), and the worker
    # hands back the final one for this process to write; so do the run's table parts.
    ship: bool = False
    shipped: RunState | None = None
    meta: dict = field(default_factory=dict)  # the provenance stored in each table part
    staging: Path | None = None  # where the parts are staged (TableWriter.staging), or None
    shared: Shared = field(default_factory=Shared)  # the batch's common scenario sets
    threads: object = None  # a run in this process: threads per evaluation now (RunPool.share)


@dataclass
class _RunOutcome:
    """What one run returns to the process that commits the tables."""

    rid: str
    state: RunState
    parts: dict          # table name -> this run's rows, typed
    encoded: dict        # table name -> those rows as a pipeline.tableset.Part (not runs)
    runs_parts: dict     # the runs row as a Part with chosen False and with chosen True
    reference: tuple     # (fitness, diverged) of the thesis gains for the run's controller
    t_run: float         # its wall time [s]
    checkpoint: dict | None = None  # a shipped run's last checkpoint, to be written here


class _ShippedCheckpoint(Callback):
    """The checkpoint of a run on a cluster's worker: restored from the state the committing
    process read (:attr:`_RunJob.shipped`), and kept in memory after every generation (the
    last one goes back with the results)."""

    def __init__(self, state: RunState | None, path: Path, resume: bool):
        self.state, self.path, self.resume, self.saved = state, path, resume, None

    def restore(self, identity_: tuple) -> RunState | None:
        if not self.resume or self.state is None:
            return None
        return check_identity(self.state, identity_, self.path)

    def on_generation(self, runner, state: RunState) -> None:
        self.saved = state.to_state()


def _bar(job: _RunJob, rid: str):
    """The run's tqdm bar (a context manager), or a context of None when the run shows none:
    tqdm is then not even imported (a log's run, a worker process's)."""
    if not job.bar:
        return nullcontext(None)
    from tqdm.auto import tqdm

    return tqdm(total=job.exp.ga.generations, desc=rid, unit="gen", disable=None,
                file=sys.stderr, dynamic_ncols=True, leave=True, position=job.position)


def _tune_one(job: _RunJob, extra_callbacks=()) -> _RunOutcome:
    """One run of the batch and the rows it contributes to every table, encoded as parts;
    writes nothing but the run's checkpoint and the parts' staged files (the caller commits).
    A top-level function: a worker process runs it."""
    exp, controller, seed = job.exp, job.controller, job.seed
    t_run = time.perf_counter()
    rid = run_id(controller, seed)
    shared = job.shared  # the scenario sets every run of the batch shares, made once
    held_out = shared.get("validation", lambda: validation_scenarios(exp))
    tables = experiment_tables(get_algorithm(exp.ga.algorithm).pareto,
                               exp.fitness.objective_names, bool(held_out), exp.final_pick.active)
    split = {"n_jobs": job.n_jobs, "backend": job.backend, "scheduler": job.scheduler,
             "threads": job.threads}
    with BatchEvaluator(controller, shared.packed("fitness", exp, fitness_scenarios), exp.nominal,
                        exp.options, **split) as evaluator:
        problem = Problem(exp, controller, ExperimentFitness(exp, evaluator), run_key=run_key(exp))
        with _bar(job, rid) as bar:
            path = job.out_dir / "checkpoints" / f"{rid}.pkl"
            ckpt = (_ShippedCheckpoint(job.shipped, path, job.resume) if job.ship
                    else Checkpoint(path, job.resume))
            shown = [Progress(bar)] if bar is not None else []
            res = minimize(problem, job.algorithm, seed=seed, stop_after=job.stop_after,
                           callbacks=[ckpt, *shown, *extra_callbacks]).state
        # made after the run (as the pick's scenarios): a run beside it may have made it meanwhile
        reference = shared.get(("reference", controller),
                               lambda: reference_fitness(exp, controller, evaluator))
    picked = None
    if exp.final_pick.active and res.finished:
        with BatchEvaluator(controller, shared.packed("pick", exp, pick_scenarios), exp.nominal,
                            exp.options, **split) as sel_eval:
            picked = final_pick.select(exp, res, sel_eval, rid)
    nominal = shared.get("nominal", lambda: nominal_scenarios(exp))
    parts = _typed(_run_tables(exp, rid, res, nominal, held_out, picked), tables)
    encoded = encode_parts(job.out_dir, rid, {t: df for t, df in parts.items() if t != "runs"},
                           job.meta, job.staging)
    # the chosen flag is set across the controller's runs by the committing process, maybe
    # more than once (_mark_chosen): the row is encoded here with either value
    runs_parts = {flag: encode_parts(job.out_dir, rid, {"runs": parts["runs"].assign(chosen=flag)},
                                     job.meta)["runs"] for flag in (False, True)}
    return _RunOutcome(rid, res, parts, encoded, runs_parts, reference,
                       time.perf_counter() - t_run, ckpt.saved if job.ship else None)


def _tune_runs(exp: Experiment, out_dir: Path, algorithm, t0: float, *, n_jobs, backend,
               scheduler, resume, stop_after, progress) -> TuneResult:
    """Every run of ``exp``, each committed to ``out_dir``'s table set in the batch's order
    (the caller holds the folder's lock). With more than one run and ``n_jobs`` > 1 the runs
    go side by side on the backend's workers (:mod:`pipeline.runpool`); only this process
    commits, each run's parts as its worker encoded them."""
    key = run_key(exp)
    shared = Shared()  # what every run computes alike, once in this process
    held_out = shared.get("validation", lambda: validation_scenarios(exp))
    result = TuneResult(exp, out_dir)
    tables = experiment_tables(get_algorithm(exp.ga.algorithm).pareto,
                               exp.fitness.objective_names, bool(held_out), exp.final_pick.active)
    writer = TableWriter(out_dir, tuple(tables))
    parts = []
    runs_parts = {}  # run_id -> its runs row encoded with each value of chosen
    meta = provenance(exp.to_dict(), experiment=exp.name, config_hash=exp.config_hash(),
                      run_key=key, operators=exp.ga.as_dict(),
                      execution={"n_jobs": n_jobs, "backend": backend},
                      seed_plan=seed_plan(exp).as_dict())
    ref_points = {}  # NSGA-II: each run's fixed hypervolume reference point
    batch = [(c, s) for c in exp.controllers for s in exp.seeds]
    side, inner = split_jobs(n_jobs, len(batch))
    side = _runs_that_fit(exp, side)
    lines = progress and not sys.stderr.isatty()
    if lines:  # the start of the work; then a line per finished run
        print(f"twmr tune: {len(batch)} runs "
              f"({', '.join(exp.controllers)} x {len(exp.seeds)} seeds) of "
              f"{exp.ga.generations} generations into {out_dir}", file=sys.stderr, flush=True)
    tenths = _TenthLines(len(batch) * exp.ga.generations, t0)
    ship = side > 1 and backend == "dask"
    staging = None if ship else writer.staging()

    def job(c, s, i, in_process):
        n, how = (n_jobs, backend) if side == 1 else (inner, "threading")
        shares = side > 1 and in_process  # the last runs take the threads the others left
        path = out_dir / "checkpoints" / f"{run_id(c, s)}.pkl"
        return _RunJob(exp, algorithm, c, s, out_dir, resume, stop_after,
                       max(n, n_jobs) if shares else n, how, scheduler if how == "dask" else None,
                       bar=progress and in_process, position=None if side == 1 else i % side,
                       ship=ship, shipped=(load_checkpoint(path) if ship and resume
                                           and path.exists() else None),
                       meta=meta, staging=staging, shared=shared,
                       threads=partial(pool.share, inner) if shares else None)

    def commit(out: _RunOutcome):
        rid, res = out.rid, out.state
        if out.checkpoint is not None:
            write_checkpoint(out.checkpoint, out_dir / "checkpoints" / f"{rid}.pkl")
        result.reference_fitness.setdefault(res.controller, out.reference[0])
        result.reference_diverged.setdefault(res.controller, out.reference[1])
        result.runs[rid] = res
        parts.append(out.parts)
        runs_parts[rid] = out.runs_parts
        rewrite = {r: {"runs": runs_parts[r][flag]}
                   for r, flag in _mark_chosen(exp, parts, res.controller).items() if r != rid}
        encoded = {**out.encoded,
                   "runs": out.runs_parts[bool(out.parts["runs"].chosen.iloc[0])]}
        result.wall_s = time.perf_counter() - t0
        if "ref_point" in res.algo_state:
            ref_points[rid] = list(res.algo_state["ref_point"])
        writer.commit(rid, encoded, {**meta, "reference_fitness": result.reference_fitness,
                                   "batch_wall_s": result.wall_s,
                                   **({"ref_points": ref_points} if ref_points else {})},
                      rewrite)
        if lines:
            print(_finished_line(rid, res, out.t_run), file=sys.stderr, flush=True)

    try:
        if side == 1:
            for i, (c, s) in enumerate(batch):
                commit(_tune_one(job(c, s, i, True), [Progress(tenths)] if lines else []))
        else:
            with RunPool(side, backend, scheduler) as pool:
                here = pool.in_process
                extra = [StopWhenSet(pool.cancel), *([Progress(tenths)] if lines else [])]
                futures = [pool.submit(_tune_one, job(c, s, i, here), *([extra] if here else []))
                           for i, (c, s) in enumerate(batch)]
                for out in pool.in_order(futures):
                    if lines and not here:  # a process's generations, counted at its end
                        tenths.update(out.state.gen + 1)
                    commit(out)
    finally:  # every worker is done with the staging folder
        writer.close()
    result.tables = _assemble(parts, tables)
    return result


def _runs_that_fit(exp: Experiment, side: int) -> int:
    """``side`` runs at once when they fit in memory together, else one at a time (whose own
    check, :func:`pipeline.resources.check_run_memory`, has passed)."""
    if side == 1:
        return 1
    try:
        check_run_memory(exp, at_once=side)
    except UserError:
        return 1
    return side


# --------------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------------


def _fmt_fitness(f: float, diverged: bool) -> str:
    """A fitness for the summary; one of a run in which some scenario diverged is marked as such
    (its multiple of the penalty is only a hint of how many, so it is not claimed)."""
    if diverged or not np.isfinite(f):
        return f"{f:.3g} (>= penalty: diverged)"
    return f"{f:.4f}" if abs(f) < 1e6 else f"{f:.4g}"


def _median_diverged(fitness: np.ndarray, diverged: np.ndarray) -> bool:
    """Whether a run that makes the median of ``fitness`` (the middle one, or either of the
    two middle ones) diverged."""
    order = np.argsort(fitness, kind="stable")
    n = len(order)
    return bool(diverged[order[(n - 1) // 2]] or diverged[order[n // 2]])


def summary(result: TuneResult) -> str:
    """The closing table: best fitness per controller over the seeds, the thesis gains' fitness
    on the same scenarios (for the thesis's robot only), and the gains of each controller's
    chosen run (the runs table's ``chosen``, :mod:`pipeline.study.selection`: with
    ``[final_pick]`` the run the final pick chooses)."""
    exp = result.experiment
    runs = result.tables["runs"]
    picks = result.tables.get("final_pick") if exp.final_pick.active else None
    word = "chosen" if picks is not None and picks.chosen.any() else "best"
    thesis = thesis_robot(exp.plant, exp.nominal)
    rows, lines = [], []
    for c in exp.controllers:
        r = runs[runs["controller"] == c]
        div = r["chosen_diverged"].to_numpy(bool)
        fit = r["best_fitness"].to_numpy(float)
        i = int(np.flatnonzero(r["chosen"].to_numpy(bool))[0])  # pipeline.study.selection
        best = r.iloc[i]
        rows.append({"controller": c, "runs": len(r), "finished": int(r["finished"].sum()),
                     "median_best": _fmt_fitness(float(np.median(fit)),
                                                 _median_diverged(fit, div)),
                     word: _fmt_fitness(float(best["best_fitness"]), bool(div[i])),
                     f"{word}_seed": int(best["seed"])})
        if thesis:  # the thesis's gains are for the thesis's robot
            rows[-1]["thesis_gains"] = (_fmt_fitness(result.reference_fitness[c],
                                                     result.reference_diverged[c])
                                        + ("" if c in ("afsmc", "smc") else " (textbook)"))
        genes = ", ".join(f"{g}={float(best[g])!r}" for g in GENE_NAMES[c])  # round-trips
        lines.append(f"  {c} (seed {int(best['seed'])}): {genes}")
    table = pd.DataFrame(rows).to_string(index=False)
    return (f"experiment {exp.name} ({exp.fitness.metric}, config {exp.config_hash()}), "
            f"wall {result.wall_s:.1f} s\n{table}\n{word} gains:\n" + "\n".join(lines))


def tables_line(result: TuneResult) -> str:
    """Where the tables went, as one line."""
    return f"tables: {result.out_dir}/{{{','.join(result.tables or TABLES)}}}.parquet"
