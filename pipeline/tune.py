"""Tune controller gains with the genetic algorithm over an experiment file.

Runs one GA per controller and seed of the experiment (SPEC §9: by default population 30,
30 generations, fitness = ITAE summed over the four thesis scenarios, T = 5 s), with a progress
bar, and writes under OUT/<experiment>/:

  runs.parquet          one row per GA run: run_id, experiment, controller, seed, config_hash,
                        the GA operator settings, best_fitness, the best genes (lambda1 ... kd2),
                        n_evaluations, wall_s [s], finished
  generations.parquet   run_id, gen, nevals, min/median/mean/std/max of the fitness, best
  evaluations.parquet   every evaluated individual: run_id, gen, genes, fitness, diverged
  metrics.parquet       SPEC §8 metrics of each run's best individual on each scenario
  trajectories.parquet  the time series of each run's best individual on each scenario (the
                        columns of `twmr simulate`) with run_id, controller, scenario
  checkpoints/          one pickle per run, rewritten after every generation

Each table's schema metadata (key "twmr", JSON) holds the fully defaulted config, its hash, the
operator settings, the project version, the git commit and the package versions. Files are
written atomically. At the end a summary prints the best fitness per controller (median and best
over the seeds), the fitness of the thesis's own gains on the same scenarios, and the best gains.

Identical config and seed give identical results for any --n-jobs and backend. After an
interruption (Ctrl-C, a killed job), --resume continues from the checkpoints and ends with exactly
the result of an uninterrupted run.

examples:
  twmr tune --config experiments/thesis.toml --out results --n-jobs 2
  twmr tune --config experiments/thesis.toml --seeds 1 2 --resume
  twmr tune --config experiments/thesis.toml --backend dask --scheduler tcp://10.0.0.5:8786
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from twmr_core import PUBLIC_COLUMNS, pack_scenarios, simulate
from twmr_core.metrics import METRIC_NAMES
from twmr_core.params import DEFAULT_GAINS, GENE_NAMES

from .config import Experiment, load_experiment
from .errors import UserError
from .ga import ExperimentFitness, GAResult, run_ga
from .parallel import BACKENDS, BatchEvaluator
from .storage import provenance, read_meta, remove_stale_temporaries, write_table

# Every gene column any controller can have, in one fixed order, so that the tables have the same
# schema whatever the experiment's controllers (a gene a controller lacks is NaN).
ALL_GENES = ("lambda1", "lambda2", "lambda3", "k1", "k2", "q1", "q2", "kx", "ky", "ktheta",
             "kp1", "ki1", "kd1", "kp2", "ki2", "kd2")

GA_COLUMNS = ("population", "generations", "selection", "tournsize", "crossover", "cx_prob",
              "cx_eta", "cx_alpha", "mutation", "mut_prob", "mut_indpb", "mut_eta", "mut_sigma",
              "elite")
RUNS_COLUMNS = (("run_id", "experiment", "controller", "seed", "config_hash") + GA_COLUMNS
                + ("best_fitness",) + ALL_GENES
                + ("n_evaluations", "generations_done", "wall_s", "finished"))
GENERATIONS_COLUMNS = ("run_id", "gen", "nevals", "min", "median", "mean", "std", "max", "best",
                       "n_penalized")
EVALUATIONS_COLUMNS = ("run_id", "gen") + ALL_GENES + ("fitness", "diverged")
METRICS_COLUMNS = ("run_id", "controller", "seed", "scenario", "trajectory", "q0_x", "q0_y",
                   "q0_theta", "T", "dt") + METRIC_NAMES
TRAJECTORY_COLUMNS = ("run_id", "controller", "scenario") + PUBLIC_COLUMNS
TABLES = ("runs", "generations", "evaluations", "metrics", "trajectories")


def add_arguments(p):
    p.add_argument("--config", required=True, help="experiment TOML file (see experiments/)")
    p.add_argument("--out", default="results",
                   help="results root; tables go to OUT/<experiment>/ (default: results)")
    p.add_argument("--seeds", nargs="+", type=int, metavar="SEED",
                   help="override the experiment's seeds")
    p.add_argument("--controllers", nargs="+", metavar="NAME",
                   help="override the experiment's controllers (afsmc, smc, kanayama)")
    p.add_argument("--n-jobs", type=int, default=2,
                   help="parallel workers per generation (default: 2)")
    p.add_argument("--backend", default="threading", choices=BACKENDS,
                   help="how each generation is split over --n-jobs workers: threading "
                        "(default, fastest on one machine: the kernels release the GIL), loky "
                        "(processes) or dask (a dask.distributed cluster, needs --scheduler)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="dask.distributed scheduler address, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue interrupted runs from OUT/<experiment>/checkpoints/")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is off anyway when stderr is not a terminal)")
    p.add_argument("--force", action="store_true",
                   help="replace results that another configuration of this experiment wrote "
                        "in --out (refused by default)")
    p.add_argument("--stop-after", type=int, default=None, metavar="GEN",
                   help="stop each run after generation GEN, as an interruption would "
                        "(for testing --resume)")


# --------------------------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------------------------


def run_id(controller: str, seed: int) -> str:
    return f"{controller}-s{seed}"


def run_key(exp: Experiment) -> str:
    """Hash of everything one run depends on (not the list of seeds or controllers)."""
    return exp.config_hash(exclude=("seeds", "controllers", "description"))


@dataclass
class TuneResult:
    """What :func:`tune_experiment` produced: the run states, the tables and where they are."""

    experiment: Experiment
    out_dir: Path
    runs: dict = field(default_factory=dict)          # run_id -> GAResult
    tables: dict = field(default_factory=dict)        # name -> DataFrame
    reference_fitness: dict = field(default_factory=dict)   # controller -> fitness
    wall_s: float = 0.0


def _gene_row(controller: str, genes) -> dict:
    row = dict.fromkeys(ALL_GENES, np.nan)
    row.update(zip(GENE_NAMES[controller], (float(g) for g in genes), strict=True))
    return row


def _run_tables(exp: Experiment, rid: str, res: GAResult, scenarios: list) -> dict:
    """The rows one run contributes to each table."""
    ga = exp.ga.as_dict()
    run = {"run_id": rid, "experiment": exp.name, "controller": res.controller,
           "seed": res.seed, "config_hash": exp.config_hash(),
           **{k: ga[k] for k in GA_COLUMNS}, "best_fitness": res.best_fitness,
           **_gene_row(res.controller, res.best_genes), "n_evaluations": res.n_evaluations,
           "generations_done": res.gen, "wall_s": res.wall_s, "finished": res.finished}
    gens = pd.DataFrame(list(res.logbook))
    gens.insert(0, "run_id", rid)
    gen, genes, fit, div = res.evaluations()
    names = GENE_NAMES[res.controller]
    ev = pd.DataFrame({"run_id": rid, "gen": gen.astype(np.int64)})
    for g in ALL_GENES:
        ev[g] = genes[:, names.index(g)] if g in names else np.nan
    ev["fitness"], ev["diverged"] = fit, div.astype(bool)

    met_rows, trajs = [], []
    for sc in scenarios:
        sim = simulate(res.controller, res.best_genes, sc, nominal=exp.nominal,
                       options=exp.options)
        met_rows.append({"run_id": rid, "controller": res.controller, "seed": res.seed,
                         "scenario": sc.name, "trajectory": str(sc.trajectory),
                         "q0_x": sc.q0[0], "q0_y": sc.q0[1], "q0_theta": sc.q0[2],
                         "T": sc.T, "dt": sc.dt, **sim.metrics})
        tr = sim.to_pandas(PUBLIC_COLUMNS)
        tr.insert(0, "scenario", sc.name)
        tr.insert(0, "controller", res.controller)
        tr.insert(0, "run_id", rid)
        trajs.append(tr)
    return {"runs": pd.DataFrame([run]), "generations": gens[list(GENERATIONS_COLUMNS)],
            "evaluations": ev[list(EVALUATIONS_COLUMNS)], "metrics": pd.DataFrame(met_rows),
            "trajectories": pd.concat(trajs, ignore_index=True)}


def _assemble(parts: list) -> dict:
    cols = {"runs": RUNS_COLUMNS, "generations": GENERATIONS_COLUMNS,
            "evaluations": EVALUATIONS_COLUMNS, "metrics": METRICS_COLUMNS,
            "trajectories": TRAJECTORY_COLUMNS}
    out = {}
    for name in TABLES:
        df = pd.concat([p[name] for p in parts], ignore_index=True)
        out[name] = df[list(cols[name])]
    out["runs"] = out["runs"].astype({"seed": np.int64, "finished": bool,
                                      "n_evaluations": np.int64, "generations_done": np.int64})
    out["metrics"] = out["metrics"].astype({"seed": np.int64})
    return out


def _write_tables(tables: dict, out_dir: Path, meta: dict):
    for name in TABLES:
        write_table(tables[name], out_dir / f"{name}.parquet", {**meta, "table": name})


def reference_fitness(exp: Experiment, controller: str, evaluator) -> float:
    """Fitness of the thesis's own gains (Table 5.2 AFSMC, 5.1 SMC; Kanayama: the textbook
    start of DEFAULT_GAINS) on the experiment's fitness scenarios."""
    genes = np.asarray(DEFAULT_GAINS[controller], dtype=float)[None, :]
    return float(ExperimentFitness(exp, evaluator)(genes)[0][0])


def tune_experiment(exp: Experiment, out: str | Path = "results", *, n_jobs: int = 2,
                    backend: str = "threading", scheduler: str | None = None, resume: bool = False,
                    stop_after: int | None = None, progress: bool = True,
                    force: bool = False) -> TuneResult:
    """Run every (controller, seed) GA of ``exp`` and write the tables to ``out/<name>/``.

    Parameters
    ----------
    exp : Experiment
    out : path — results root
    n_jobs, backend, scheduler : how each generation's batch is split (see pipeline.parallel)
    resume : bool — continue from the checkpoints in ``out/<name>/checkpoints``
    stop_after : int, optional — stop each run after this generation
    progress : bool — show a tqdm bar per run (only when stderr is a terminal)
    force : bool — replace tables in ``out/<name>/`` that another configuration wrote (by
        default that is refused, so that e.g. a ``--seeds 1`` run cannot silently replace a
        five-seed batch)

    Returns
    -------
    TuneResult
    """
    from tqdm.auto import tqdm

    if not isinstance(n_jobs, int) or n_jobs < 1:
        raise UserError(f"--n-jobs must be an integer >= 1, got {n_jobs}")
    if backend not in BACKENDS:
        raise UserError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "dask" and not scheduler:
        raise UserError("--backend dask needs --scheduler ADDRESS (a dask.distributed scheduler)")
    if scheduler and backend != "dask":
        raise UserError("--scheduler is only used with --backend dask")
    if stop_after is not None and stop_after < 0:
        raise UserError(f"--stop-after must be >= 0, got {stop_after}")

    t0 = time.perf_counter()
    out_dir = Path(out) / exp.name
    if out_dir.is_dir():
        remove_stale_temporaries(out_dir)
        if (out_dir / "checkpoints").is_dir():
            remove_stale_temporaries(out_dir / "checkpoints")
    old_runs = out_dir / "runs.parquet"
    if old_runs.exists() and not force:
        old = read_meta(old_runs)
        if old.get("config_hash") != exp.config_hash():
            cfg = old.get("config") or {}
            raise UserError(
                f"{out_dir} holds the results of another configuration of '{exp.name}' "
                f"(config {old.get('config_hash')}: controllers {cfg.get('controllers')}, "
                f"seeds {cfg.get('seeds')}); this one (config {exp.config_hash()}) would "
                "replace them: give another --out, or --force to replace them")
    key = run_key(exp)
    packed = pack_scenarios(exp.fitness_scenarios(), exp.nominal)
    table_scenarios = exp.nominal_scenarios()
    result = TuneResult(exp, out_dir)
    parts = []
    meta = provenance(exp.to_dict(), experiment=exp.name, config_hash=exp.config_hash(),
                      run_key=key, operators=exp.ga.as_dict(),
                      execution={"n_jobs": n_jobs, "backend": backend})
    for controller in exp.controllers:
        with BatchEvaluator(controller, packed, exp.nominal, exp.options, n_jobs=n_jobs,
                            backend=backend, scheduler=scheduler) as evaluator:
            result.reference_fitness[controller] = reference_fitness(exp, controller, evaluator)
            fitness = ExperimentFitness(exp, evaluator)
            for seed in exp.seeds:
                rid = run_id(controller, seed)
                with tqdm(total=exp.ga.generations, desc=rid, unit="gen",
                          disable=None if progress else True, file=sys.stderr,
                          dynamic_ncols=True, leave=True) as bar:
                    res = run_ga(exp, controller, seed, fitness, run_key=key,
                                 checkpoint=out_dir / "checkpoints" / f"{rid}.pkl",
                                 resume=resume, stop_after=stop_after, progress=bar)
                result.runs[rid] = res
                parts.append(_run_tables(exp, rid, res, table_scenarios))
                result.wall_s = time.perf_counter() - t0
                result.tables = _assemble(parts)
                _write_tables(result.tables, out_dir,
                              {**meta, "reference_fitness": result.reference_fitness,
                               "batch_wall_s": result.wall_s})
    return result


# --------------------------------------------------------------------------------------------
# Summary and CLI
# --------------------------------------------------------------------------------------------


def _fmt_fitness(f: float, penalty: float) -> str:
    """A fitness for the summary; one at or above the divergence penalty is marked as such (its
    multiple of the penalty is only a hint of how many scenarios diverged, so it is not claimed)."""
    if not np.isfinite(f) or f >= penalty:
        return f"{f:.3g} (>= penalty: diverged)"
    return f"{f:.4f}" if abs(f) < 1e6 else f"{f:.4g}"


def summary(result: TuneResult) -> str:
    """The closing table: best fitness per controller over the seeds, the thesis gains' fitness
    on the same scenarios, and the best gains."""
    exp = result.experiment
    runs = result.tables["runs"]
    pen = exp.options.penalty
    rows, lines = [], []
    for c in exp.controllers:
        r = runs[runs["controller"] == c]
        best = r.loc[r["best_fitness"].idxmin()]
        rows.append({"controller": c, "runs": len(r), "finished": int(r["finished"].sum()),
                     "median_best": _fmt_fitness(float(r["best_fitness"].median()), pen),
                     "best": _fmt_fitness(float(best["best_fitness"]), pen),
                     "best_seed": int(best["seed"]),
                     "thesis_gains": _fmt_fitness(result.reference_fitness[c], pen)
                     + ("" if c in ("afsmc", "smc") else " (textbook)")})
        genes = ", ".join(f"{g}={best[g]:.4g}" for g in GENE_NAMES[c])
        lines.append(f"  {c} (seed {int(best['seed'])}): {genes}")
    table = pd.DataFrame(rows).to_string(index=False)
    return (f"experiment {exp.name} ({exp.fitness.metric}, config {exp.config_hash()}), "
            f"wall {result.wall_s:.1f} s\n{table}\nbest gains:\n" + "\n".join(lines))


def run(args) -> int:
    exp = load_experiment(args.config)
    overrides = {}
    if args.seeds is not None:
        overrides["seeds"] = args.seeds
    if args.controllers is not None:
        overrides["controllers"] = args.controllers
    if overrides:
        exp = exp.with_overrides(**overrides)
    result = tune_experiment(exp, args.out, n_jobs=args.n_jobs, backend=args.backend,
                             scheduler=args.scheduler, resume=args.resume,
                             stop_after=args.stop_after, progress=not args.no_progress,
                             force=args.force)
    print(summary(result))
    print(f"tables: {result.out_dir}/{{{','.join(TABLES)}}}.parquet")
    return 0
