"""Tune controller gains over an experiment file (the thesis GA, or NSGA-II, CMA-ES or JADE).

Runs one GA (or the experiment's ga.algorithm, or --algorithm) per controller and seed of the
experiment (SPEC §9: by default population 30, 30 generations, fitness = ITAE summed over the
four thesis scenarios, T = 5 s), with a progress bar, and writes under OUT/<experiment>/:

  runs.parquet          one row per run: run_id, experiment, controller, seed, config_hash,
                        algorithm, the GA operator settings, best_fitness, the best genes
                        (lambda1 ... kd2), n_evaluations, wall_s [s], finished
  generations.parquet   run_id, controller, gen, nevals, min/median/mean/std/max of the
                        fitness, best, n_penalized (individuals with a diverged scenario),
                        hypervolume (NSGA-II; NaN otherwise)
  evaluations.parquet   every evaluated individual: run_id, gen, genes, fitness, diverged,
                        violation (Deb's constraint violation, 0 when feasible)
  metrics.parquet       SPEC §8 metrics of each run's best individual on each scenario
  trajectories.parquet  the time series of each run's best individual on each scenario (the
                        columns of `twmr simulate`) with run_id, controller, scenario
  validation.parquet    with [[validation]]: the metrics of each run's chosen gains on the
                        held-out scenarios, and success (final e_pos < 0.05 m, not diverged)
  pareto.parquet        with ga.algorithm = "nsga2": each run's final population: rank,
                        objectives obj_<metric>, violation, crowding, genes
  final_pick.parquet    with [final_pick]: each run's best candidates re-scored on fresh
                        perturbed plants (pick_success, pick_objective) and the one chosen;
                        the other tables then hold the chosen gains
  checkpoints/          one pickle per run, rewritten after every generation

Each table is a Parquet dataset folder, one part per run (pandas.read_parquet reads it whole);
manifest.json lists every part with its rows and sha256. The set is committed after each run by
one atomic rename, so a reader sees all the tables of the same runs, never a mix
(docs/guide/results.md, "What the folder promises"). Each part's schema metadata (key "twmr",
JSON) holds the fully defaulted config, its hash, the operator settings, the project version,
the git commit and the package versions.
One process at a time may write OUT/<experiment>/: another one is refused, naming it (--wait:
wait for it). Results already in OUT/<experiment>/ are never replaced unasked: those of another
configuration, or this one's (tuning them again would gain nothing: --resume continues them,
--force tunes from the start). A damaged table set is refused; --resume rebuilds it from the
checkpoints. At the
end a summary prints the best fitness per controller (median and best over the seeds), the
fitness of the thesis's own gains on the same scenarios, and the best gains (with
[final_pick]: each controller's chosen run and its gains).

--n-jobs workers run the batch's runs side by side (a generation of 30 is too small to split
over cores), then split each run's generations over what is left; only this process writes the
tables, one run at a time in the batch's order. On Dask each run is one task, and its
checkpoint comes back with its results to be written here.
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

from ..backends import BACKENDS, check_execution
from ..study.algorithms import ALGORITHMS
from .compare_tuners import parse_seeds


def add_arguments(p):
    p.add_argument("--config", required=True, help="experiment TOML file (see experiments/)")
    p.add_argument("--out", default="results",
                   help="results root; tables go to OUT/<experiment>/ (default: results)")
    p.add_argument("--seeds", nargs="+", metavar="SEED",
                   help="override the experiment's seeds: integers and ranges A..B, e.g. "
                        "1..10, 1 2 3 or 1..5,11")
    p.add_argument("--controllers", nargs="+", metavar="NAME",
                   help="override the experiment's controllers (afsmc, smc, kanayama)")
    p.add_argument("--algorithm", default=None, choices=tuple(ALGORITHMS),
                   help="override the experiment's ga.algorithm (default: the experiment's, "
                        "'ga' when it names none)")
    p.add_argument("--n-jobs", type=int, default=2,
                   help="parallel workers (default: 2): the batch's runs side by side, and "
                        "each generation split over what is left (one run: all of them)")
    p.add_argument("--backend", default="threading", choices=BACKENDS,
                   help="where the --n-jobs workers run: threading (default, fastest on one "
                        "machine: the kernels release the GIL), loky (processes) or dask (a "
                        "dask.distributed cluster, needs --scheduler; one task per run)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="dask.distributed scheduler address, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue interrupted runs from OUT/<experiment>/checkpoints/")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is off anyway when stderr is not a terminal)")
    p.add_argument("--force", action="store_true",
                   help="tune from the start over the results already in --out, this "
                        "configuration's or another's (refused by default)")
    p.add_argument("--wait", action="store_true",
                   help="when another twmr process is writing OUT/<experiment>/, wait for it "
                        "to end (default: fail at once, naming it)")
    p.add_argument("--stop-after", type=int, default=None, metavar="GEN",
                   help="stop each run after generation GEN, as an interruption would "
                        "(for testing --resume)")


def run(args) -> int:
    from ..config.source import precheck

    # the errors found without NumPy or Numba come back before they are imported
    check_execution(args.n_jobs, args.backend, args.scheduler)
    seeds = None if args.seeds is None else parse_seeds(args.seeds)
    precheck(args.config)

    from ..config import load_experiment
    from ..tune import summary, tables_line, tune_experiment
    from .overrides import with_flags

    exp = load_experiment(args.config)
    flags = {}
    if seeds is not None:
        flags["--seeds"] = ("seeds", seeds)
    if args.controllers is not None:
        flags["--controllers"] = ("controllers", args.controllers)
    if args.algorithm is not None:
        flags["--algorithm"] = ("ga", {**exp.to_dict()["ga"], "algorithm": args.algorithm})
    exp = with_flags(exp, flags)
    try:
        result = tune_experiment(exp, args.out, n_jobs=args.n_jobs, backend=args.backend,
                                 scheduler=args.scheduler, resume=args.resume,
                                 stop_after=args.stop_after, progress=not args.no_progress,
                                 force=args.force, wait=args.wait)
    except KeyboardInterrupt:
        print(f"twmr tune: every run is checkpointed after each generation: the same command "
              f"with --resume continues where this one stopped (in {args.out}/{exp.name}/)",
              file=sys.stderr)
        raise
    print(summary(result))
    print(tables_line(result))
    return 0
